//! The offline planners: same trait and answer type as the VLM, sensible choices on
//! constructed queries, reproducible randomness, clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::policy::baselines::{NearestPlanner, PriorPlanner, RandomPlanner, co_occurrence};
use gsnav_core::policy::{FrontierFacts, Planner, PlanningQuery};

fn query(target: &str, frontiers: Vec<FrontierFacts>) -> PlanningQuery {
    PlanningQuery { target_category: target.into(), frontier_ids: frontiers.iter().map(|f| f.frontier_id).collect(), images: Vec::new(), prompt: String::new(), frontiers }
}

fn facts(id: usize, dist: f32, unobserved: f32, seen: &[(&str, f32)]) -> FrontierFacts {
    FrontierFacts { frontier_id: id, path_length_m: dist, unobserved_share: unobserved, categories_seen: seen.iter().map(|(c, s)| ((*c).to_string(), *s)).collect() }
}

#[test]
fn prior_goes_where_the_target_or_its_context_is_seen() {
    let mut p = PriorPlanner::default();
    // The target itself, farther away, beats nearer empty frontiers.
    let q = query("chair", vec![facts(0, 1.0, 0.3, &[]), facts(1, 6.0, 0.2, &[("chair", 0.05)]), facts(2, 2.0, 0.4, &[("toilet", 0.2)])]);
    let a = p.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(1), "{a:?}");
    assert!(a.reasoning.contains("not a VLM"));
    assert_eq!(a.per_frontier.len(), 3);
    // Context: a TV is likelier beside a sofa than beside a toilet.
    let q = query("tv_monitor", vec![facts(4, 3.0, 0.3, &[("toilet", 0.2), ("sink", 0.1)]), facts(7, 3.0, 0.3, &[("sofa", 0.2)])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(7));
    // Nothing seen anywhere: unexplored space and distance decide.
    let q = query("bed", vec![facts(0, 2.0, 0.1, &[]), facts(1, 2.0, 0.8, &[])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
    assert!(co_occurrence("sofa", "couch") == 1.0 && co_occurrence("bed", "pillow") > 0.5 && co_occurrence("bed", "toilet") == 0.0);
}

#[test]
fn nearest_and_random_baselines() {
    let q = query("plant", vec![facts(3, 4.0, 0.5, &[]), facts(5, 1.5, 0.1, &[]), facts(8, 2.5, 0.9, &[])]);
    assert_eq!(NearestPlanner.choose(&q).unwrap().chosen_frontier, Some(5));
    let picks = |seed| {
        let mut r = RandomPlanner::new(seed);
        (0..40).map(|_| r.choose(&q).unwrap().chosen_frontier.unwrap()).collect::<Vec<_>>()
    };
    let a = picks(1);
    assert_eq!(a, picks(1), "same seed, same choices");
    assert_ne!(a, picks(2));
    assert!(a.iter().all(|id| [3, 5, 8].contains(id)));
    for id in [3, 5, 8] {
        assert!(a.contains(&id), "all frontiers get chosen sometimes");
    }
}

#[test]
fn no_frontiers_is_an_error_for_every_planner() {
    let q = query("bed", Vec::new());
    assert!(PriorPlanner::default().choose(&q).is_err());
    assert!(NearestPlanner.choose(&q).is_err());
    assert!(RandomPlanner::new(0).choose(&q).is_err());
}
