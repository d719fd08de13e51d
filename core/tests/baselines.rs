//! The offline planners: same trait and answer type as the VLM, sensible choices on
//! constructed queries, reproducible randomness, clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::policy::baselines::{
    GSNAV_HOUSES_ROOM_SHARES, GSNAV_HOUSES_SHARES, NearestPlanner, PriorPlanner, PriorWeights, ROOM_KINDS, RandomPlanner, RoomModel, room_posterior,
    target_probability,
};
use gsnav_core::policy::{FrontierFacts, Planner, PlanningQuery};

fn query(target: &str, frontiers: Vec<FrontierFacts>) -> PlanningQuery {
    PlanningQuery {
        target_category: target.into(),
        frontier_ids: frontiers.iter().map(|f| f.frontier_id).collect(),
        images: Vec::new(),
        prompt: String::new(),
        frontiers,
    }
}

fn facts(id: usize, dist: f32, unobserved: f32, seen: &[(&str, f32)]) -> FrontierFacts {
    FrontierFacts {
        frontier_id: id,
        path_length_m: dist,
        unobserved_share: unobserved,
        categories_seen: seen.iter().map(|(c, s)| ((*c).to_string(), *s)).collect(),
        ..FrontierFacts::default()
    }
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
}

fn ev(items: &[(&str, f32)]) -> Vec<(String, f32)> {
    items.iter().map(|(c, w)| ((*c).to_string(), *w)).collect()
}

/// The room model: a sink makes a bathroom (or kitchen) the likely room and a toilet likely; a
/// bed makes a bedroom likely and a toilet unlikely; structure says nothing; a weak sighting
/// moves the posterior less than a sure one; names are normalised ("couch" is a sofa).
#[test]
fn room_posterior_follows_the_objects_seen() {
    let argmax = |p: [f32; 7]| ROOM_KINDS[p.iter().enumerate().fold(0, |b, (i, v)| if *v > p[b] { i } else { b })];
    let prior = room_posterior(&[]);
    assert!((prior.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    assert_eq!(room_posterior(&ev(&[("wall", 1.0), ("floor", 1.0)])), prior);
    assert_eq!(argmax(room_posterior(&ev(&[("sink", 1.0)]))), "bathroom");
    assert_eq!(argmax(room_posterior(&ev(&[("sink", 1.0), ("counter", 1.0)]))), "kitchen");
    assert_eq!(argmax(room_posterior(&ev(&[("couch", 1.0)]))), "living_room");
    let base = target_probability("toilet", &[]);
    let sink = target_probability("toilet", &ev(&[("sink", 1.0)]));
    let weak_sink = target_probability("toilet", &ev(&[("sink", 0.3)]));
    let bed = target_probability("toilet", &ev(&[("bed", 1.0)]));
    assert!(sink > 0.4 && sink > weak_sink && weak_sink > base && bed < 0.3 * base, "{base} {weak_sink} {sink} {bed}");
    assert!(target_probability("bed", &ev(&[("nightstand", 1.0)])) > 2.0 * target_probability("bed", &ev(&[("counter", 1.0)])));
}

/// The counted room model is what gsnav's house generator gives: recounting houses 0-999 with
/// `gsnav_sim` reproduces every share of the table (to its 3 decimals), the room kinds line up
/// with the simulator's, and no category the generator places is missing from it.
#[test]
fn counted_room_model_is_the_generators_statistics() {
    let kinds: Vec<&str> = gsnav_sim::scene::RoomKind::ALL.iter().map(|k| k.name()).collect();
    assert_eq!(kinds, ROOM_KINDS);
    let counted = gsnav_sim::house::room_object_shares(0..1000, gsnav_sim::house::HouseSize::Standard).unwrap();
    for (k, (got, want)) in counted.kind_shares().iter().zip(GSNAV_HOUSES_ROOM_SHARES).enumerate() {
        assert!((got - want).abs() < 6e-4, "{}: counted {got}, table {want}", ROOM_KINDS[k]);
    }
    assert_eq!(counted.shares.keys().map(String::as_str).collect::<Vec<_>>(), GSNAV_HOUSES_SHARES.iter().map(|(c, _)| *c).collect::<Vec<_>>());
    for (category, row) in GSNAV_HOUSES_SHARES {
        for (k, (got, want)) in counted.shares[category].iter().zip(row).enumerate() {
            assert!((got - want).abs() < 6e-4, "{category} in {}: counted {got}, table {want}", ROOM_KINDS[k]);
        }
    }
}

/// The two room models differ where the generator's homes differ from common sense: an office
/// (desk, chair, shelf) makes a TV likely by common sense (monitors) and not in gsnav's houses,
/// which put TVs in living rooms and a fifth of bedrooms; both agree that a sink and no counter
/// means a toilet, and the counted model never gives a category zero.
#[test]
fn counted_room_model_reads_gsnav_houses() {
    let office = ev(&[("table", 1.0), ("chair", 1.0), ("shelf", 1.0)]);
    let sense = RoomModel::CommonSense.target_probability("tv_monitor", &office);
    let counted = RoomModel::GsnavHouses.target_probability("tv_monitor", &office);
    assert!(sense > 0.4 && counted < 0.65 * sense, "common sense {sense}, counted {counted}");
    // A desk's chair and table alone (kitchens, dining rooms, offices) say little for a TV in
    // gsnav's houses; a bed says a fifth of bedrooms have one.
    let desk = RoomModel::GsnavHouses.target_probability("tv_monitor", &ev(&[("table", 1.0), ("chair", 1.0), ("counter", 1.0)]));
    assert!(desk < 0.1, "{desk}");
    assert!(RoomModel::GsnavHouses.target_probability("tv_monitor", &ev(&[("sofa", 1.0)])) > 0.7);
    for model in [RoomModel::CommonSense, RoomModel::GsnavHouses] {
        let sink = model.target_probability("toilet", &ev(&[("sink", 1.0)]));
        let kitchen = model.target_probability("toilet", &ev(&[("sink", 1.0), ("counter", 1.0)]));
        assert!(sink > 0.4 && kitchen < 0.5 * sink, "{model:?}: sink {sink}, sink and counter {kitchen}");
        assert!((model.posterior(&[]).iter().sum::<f32>() - 1.0).abs() < 1e-3, "{model:?}");
    }
    for r in 0..ROOM_KINDS.len() {
        for (c, _) in GSNAV_HOUSES_SHARES {
            let l = RoomModel::GsnavHouses.likelihood(r, c);
            assert!((0.02..=0.98).contains(&l), "{c} in {}: {l}", ROOM_KINDS[r]);
        }
    }
    // The planner reads the model it is given, and its reasoning names it.
    let f = facts(1, 3.0, 0.3, &[("table", 0.05), ("chair", 0.05), ("shelf", 0.05)]);
    let sense = PriorPlanner::default();
    let mut counted = PriorPlanner { weights: PriorWeights { room_model: RoomModel::GsnavHouses, ..PriorWeights::default() } };
    let (t_sense, t_counted) = (sense.terms("tv_monitor", &f), counted.terms("tv_monitor", &f));
    assert!((t_sense.p_target_from_context - RoomModel::CommonSense.target_probability("tv_monitor", &office)).abs() < 0.01, "{t_sense:?}");
    assert!((t_counted.p_target_from_context - RoomModel::GsnavHouses.target_probability("tv_monitor", &office)).abs() < 0.01, "{t_counted:?}");
    let a = counted.choose(&query("tv_monitor", vec![f])).unwrap();
    assert!(a.reasoning.contains("gsnav-houses-counted"), "{}", a.reasoning);
}

/// The prior planner reads the room model: for a toilet, a frontier beside a mapped sink beats
/// a nearer empty one, and one beside a bed loses to an equal empty one; the description says
/// what it used.
#[test]
fn prior_reads_room_evidence_from_the_fpv_and_the_map_near_the_frontier() {
    let mut p = PriorPlanner::default();
    let near = |mut f: FrontierFacts, items: &[(&str, f32)]| {
        f.categories_near = items.iter().map(|(c, d)| ((*c).to_string(), *d)).collect();
        f
    };
    let q = query("toilet", vec![facts(1, 2.0, 0.5, &[]), near(facts(2, 4.0, 0.5, &[]), &[("sink", 0.5)])]);
    let a = p.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(2), "{a:?}");
    assert!(a.per_frontier[1].description.contains("sink 0.5 m") && a.per_frontier[1].description.contains("bathroom"), "{}", a.per_frontier[1].description);
    let q = query("toilet", vec![facts(1, 3.0, 0.5, &[("bed", 0.05)]), facts(2, 3.0, 0.5, &[])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(2));
    // Far mapped objects weigh little: a sink 6 m away does not outweigh 2 m of path.
    let q = query("toilet", vec![facts(1, 2.0, 0.5, &[]), near(facts(2, 4.0, 0.5, &[]), &[("sink", 6.0)])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
}

/// Objects seen beyond the depth range in a frontier's direction are room evidence like mapped
/// ones: a sink past a frontier draws the search for a toilet there, a bed past it draws the
/// search for a toilet away; `beyond` = 0 ignores them, and a presence above 1 is refused.
#[test]
fn prior_reads_what_was_seen_beyond_the_depth_range() {
    let past = |mut f: FrontierFacts, items: &[(&str, u32)]| {
        f.categories_beyond = items.iter().map(|(c, n)| ((*c).to_string(), *n)).collect();
        f
    };
    let mut p = PriorPlanner::default();
    let q = query("toilet", vec![facts(1, 2.0, 0.5, &[]), past(facts(2, 4.0, 0.5, &[]), &[("sink", 1)])]);
    let a = p.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(2), "{a:?}");
    assert!(a.per_frontier[1].description.contains("beyond [sink]") && a.per_frontier[1].description.contains("bathroom"), "{}", a.per_frontier[1].description);
    let q = query("toilet", vec![past(facts(1, 3.0, 0.5, &[]), &[("bed", 2)]), facts(2, 3.0, 0.5, &[])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(2));
    // A count of 0 is no sighting.
    let q = query("toilet", vec![facts(1, 2.0, 0.5, &[]), past(facts(2, 4.0, 0.5, &[]), &[("sink", 0)])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
    p.weights.beyond = 0.0;
    let q = query("toilet", vec![facts(1, 2.0, 0.5, &[]), past(facts(2, 4.0, 0.5, &[]), &[("sink", 1)])]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
    p.weights.beyond = 1.5;
    let e = p.choose(&q).unwrap_err().to_string();
    assert!(e.contains("prior.beyond"), "{e}");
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

/// The turn onto a frontier's trajectory costs as path does: with `turn_per_deg` a frontier
/// behind the agent loses to an equal one ahead, unless it is the better by more than the
/// turn costs; at 0 the turn is ignored. Its terms and description carry the turn.
#[test]
fn prior_counts_the_turn_to_set_off() {
    use gsnav_core::policy::baselines::PriorWeights;
    let turned = |id: usize, dist: f32, unobserved: f32, turn_deg: f32| FrontierFacts { turn_deg, ..facts(id, dist, unobserved, &[]) };
    let q = query("bed", vec![turned(1, 2.0, 0.5, 180.0), turned(2, 2.0, 0.5, 0.0)]);
    let weights = PriorWeights { turn_per_deg: 0.00125, ..PriorWeights::default() };
    let mut p = PriorPlanner { weights };
    let a = p.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(2), "{a:?}");
    let s: Vec<f32> = a.per_frontier.iter().map(|o| o.score.unwrap()).collect();
    assert!((s[1] - s[0] - 0.225).abs() < 1e-5, "180 deg at 0.00125 / deg is 0.225: {s:?}");
    assert!(a.per_frontier[0].description.contains("a 180 deg turn first"), "{}", a.per_frontier[0].description);
    assert!(a.reasoning.contains("degrees turned"), "{}", a.reasoning);
    assert_eq!(p.terms("bed", &q.frontiers[0]).turn_deg, 180.0);
    // 0.5 more unobserved share (0.25 of score) outweighs the half turn behind (0.225).
    let q = query("bed", vec![turned(1, 2.0, 1.0, 180.0), turned(2, 2.0, 0.5, 0.0)]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
    // Switched off, the turn changes nothing: equal scores, the first of them wins.
    let q = query("bed", vec![turned(1, 2.0, 0.5, 180.0), turned(2, 2.0, 0.5, 0.0)]);
    let mut off = PriorPlanner { weights: PriorWeights { turn_per_deg: 0.0, ..weights } };
    let a = off.choose(&q).unwrap();
    assert_eq!(a.per_frontier[0].score, a.per_frontier[1].score);
    assert!(!a.reasoning.contains("degrees turned"));
    let bad = PriorWeights { turn_per_deg: -1.0, ..weights };
    assert_eq!(bad.first_invalid().map(|(f, _)| f), Some("prior.turn_per_deg"));
}

/// Just after the frontier being walked to was seen explored on the way, what is left of
/// that region (frontiers near it) earns `continuation * exp(-d / continuation_scale_m)`: it
/// beats an equal frontier elsewhere, but not one that is better by more than the bonus; at 0,
/// or with no explored goal, nothing changes. Terms, description and reasoning say so.
#[test]
fn prior_continues_the_region_just_explored() {
    use gsnav_core::policy::baselines::PriorWeights;
    let after = |id: usize, unobserved: f32, d: Option<f32>| FrontierFacts { from_explored_goal_m: d, ..facts(id, 2.0, unobserved, &[]) };
    let weights = PriorWeights { continuation: 0.3, continuation_scale_m: 1.5, ..PriorWeights::default() };
    let mut p = PriorPlanner { weights };
    let q = query("bed", vec![after(1, 0.5, Some(6.0)), after(2, 0.5, Some(0.75))]);
    let a = p.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(2), "{a:?}");
    let s: Vec<f32> = a.per_frontier.iter().map(|o| o.score.unwrap()).collect();
    let by_hand = 0.3 * ((-0.75f32 / 1.5).exp() - (-6.0f32 / 1.5).exp());
    assert!((s[1] - s[0] - by_hand).abs() < 1e-5, "{s:?} differ by {by_hand}");
    assert!((p.terms("bed", &q.frontiers[1]).continuation - (-0.5f32).exp()).abs() < 1e-6);
    assert!(a.per_frontier[1].description.contains("0.8 m from the frontier just explored"), "{}", a.per_frontier[1].description);
    assert!(a.reasoning.contains("just explored"), "{}", a.reasoning);
    // 0.8 more unobserved share (0.4 of score) outweighs the bonus (at most 0.3).
    let q = query("bed", vec![after(1, 1.0, Some(6.0)), after(2, 0.2, Some(0.0))]);
    assert_eq!(p.choose(&q).unwrap().chosen_frontier, Some(1));
    // No explored goal, a NaN distance or the weight at 0: no bonus.
    assert_eq!(p.terms("bed", &after(1, 0.5, None)).continuation, 0.0);
    assert_eq!(p.terms("bed", &after(1, 0.5, Some(f32::NAN))).continuation, 0.0);
    let mut off = PriorPlanner::default();
    let q = query("bed", vec![after(1, 0.5, Some(6.0)), after(2, 0.5, Some(0.75))]);
    let a = off.choose(&q).unwrap();
    assert_eq!(a.per_frontier[0].score, a.per_frontier[1].score);
    assert!(!a.reasoning.contains("just explored"));
    for (bad, field) in [
        (PriorWeights { continuation: -0.1, ..weights }, "prior.continuation"),
        (PriorWeights { continuation_scale_m: 0.0, ..weights }, "prior.continuation_scale_m"),
    ] {
        assert_eq!(bad.first_invalid().map(|(f, _)| f), Some(field));
    }
}

/// Explaining away (`room_full_unknown_m2`): a sink beside a frontier makes a toilet likely in
/// its room, but when only 1 m^2 of that room is left unexplored the promise shrinks to a
/// twelfth at 12 m^2 and the frontier with 12 m^2 unexplored wins; with the whole area left,
/// or the option off (the default), the sink keeps its full weight. Evidence against the
/// target (a bed for a toilet) is not scaled. The reasoning names the option when it is on.
#[test]
fn prior_explains_away_room_evidence_where_little_is_left_unexplored() {
    let with_area = |id: usize, area: f32, seen: &[(&str, f32)]| FrontierFacts { unknown_area_m2: area, ..facts(id, 2.0, 0.3, seen) };
    let q = query("toilet", vec![with_area(1, 1.0, &[("sink", 0.05)]), with_area(2, 12.0, &[])]);
    let mut off = PriorPlanner::default();
    assert_eq!(PriorWeights::default().room_full_unknown_m2, 0.0);
    let a = off.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(1), "{a:?}");
    assert!(!a.reasoning.contains("unexplored m^2 beside the frontier /"), "{}", a.reasoning);
    let weights = PriorWeights { room_full_unknown_m2: 12.0, ..PriorWeights::default() };
    let mut on = PriorPlanner { weights };
    let a = on.choose(&q).unwrap();
    assert_eq!(a.chosen_frontier, Some(2), "{a:?}");
    assert!(a.reasoning.contains("unexplored m^2 beside the frontier / 12"), "{}", a.reasoning);
    let t = on.terms("toilet", &q.frontiers[0]);
    assert!(t.room_gain > 0.3, "a sink makes a toilet likelier: {t:?}");
    let by_hand = PriorWeights::default().room * t.room_gain * (1.0 - 1.0 / 12.0);
    assert!((t.score(&PriorWeights::default()) - t.score(&weights) - by_hand).abs() < 1e-5, "{t:?}");
    // The whole area left (at or above 12 m^2): the full gain.
    let full = on.terms("toilet", &with_area(1, 14.0, &[("sink", 0.05)]));
    assert_eq!(full.score(&weights), full.score(&PriorWeights::default()));
    // Evidence against the target counts in full.
    let against = on.terms("toilet", &with_area(1, 1.0, &[("bed", 0.05)]));
    assert!(against.room_gain < 0.0, "{against:?}");
    assert_eq!(against.score(&weights), against.score(&PriorWeights::default()));
    let bad = PriorWeights { room_full_unknown_m2: -1.0, ..PriorWeights::default() };
    assert_eq!(bad.first_invalid().map(|(f, _)| f), Some("prior.room_full_unknown_m2"));
}

/// Bad weights are a typed error naming the field, never a panic (the cap once went into
/// `f32::clamp`, which panics on a negative or NaN bound); NaN facts are no evidence and do not
/// take the choice.
#[test]
fn prior_rejects_bad_weights_and_survives_nan_facts() {
    use gsnav_core::policy::PlannerError;
    use gsnav_core::policy::baselines::PriorWeights;
    let q = query("toilet", vec![facts(0, 2.0, 0.3, &[]), facts(1, 2.5, 0.3, &[])]);
    for (weights, field) in [
        (PriorWeights { unknown_area_cap_m2: -1.0, ..PriorWeights::default() }, "prior.unknown_area_cap_m2"),
        (PriorWeights { room: f32::NAN, ..PriorWeights::default() }, "prior.room"),
        (PriorWeights { near_scale_m: 0.0, ..PriorWeights::default() }, "prior.near_scale_m"),
        (PriorWeights { beyond: f32::NAN, ..PriorWeights::default() }, "prior.beyond"),
        (PriorWeights { unobserved_cap: 1.5, ..PriorWeights::default() }, "prior.unobserved_cap"),
    ] {
        assert_eq!(weights.first_invalid().map(|(f, _)| f), Some(field));
        let err = PriorPlanner { weights }.choose(&q).unwrap_err();
        assert!(matches!(&err, PlannerError::Config { field: f, .. } if *f == field), "{err}");
        assert!(err.to_string().contains(field), "{err}");
    }
    assert_eq!(PriorWeights::default().first_invalid(), None);
    // A NaN distance to a mapped sink must not count as a sink right at the frontier, a NaN
    // area or path length must not win, and a NaN weight leaves the room posterior a
    // distribution.
    let mut nan_sink = facts(0, 2.0, 0.3, &[]);
    nan_sink.categories_near = vec![("sink".into(), f32::NAN)];
    let mut nan_path = facts(1, f32::NAN, 0.3, &[]);
    nan_path.unknown_area_m2 = f32::NAN;
    let plain = facts(2, 2.0, 0.3, &[]);
    let mut p = PriorPlanner::default();
    let a = p.choose(&query("toilet", vec![nan_sink, nan_path, plain])).unwrap();
    assert_eq!(a.chosen_frontier, Some(0), "{a:?}");
    let scores: Vec<f32> = a.per_frontier.iter().map(|o| o.score.unwrap()).collect();
    assert_eq!(scores[0], scores[2], "the NaN-distance sink must count as nothing: {scores:?}");
    assert!(scores[1].is_nan());
    let posterior = room_posterior(&ev(&[("sink", f32::NAN), ("bed", 1.0)]));
    assert!(posterior.iter().all(|p| p.is_finite()) && (posterior.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{posterior:?}");
    assert_eq!(posterior, room_posterior(&ev(&[("bed", 1.0)])));
}

/// The score's terms (what `gsnav eval --decisions` logs and `scripts/fit_prior.py` fits): the
/// planner's per-frontier score is their dot product with the weights, worked out by hand here
/// for a frontier with the target in view, a mapped sink 1.5 m away and a capped area.
#[test]
fn prior_terms_make_the_planners_score() {
    let weights = PriorWeights {
        room_model: RoomModel::CommonSense,
        target_seen: 2.0,
        room: 3.0,
        room_log_odds: 0.5,
        target_sighted: 1.25,
        unobserved: 0.7,
        unobserved_cap: 1.0,
        unknown_area_per_m2: 0.1,
        unknown_area_cap_m2: 10.0,
        room_full_unknown_m2: 0.0,
        distance_per_m: 0.2,
        turn_per_deg: 0.002,
        continuation: 0.0,
        continuation_scale_m: 1.5,
        share_scale: 0.01,
        near_scale_m: 1.5,
        beyond: 0.7,
    };
    let mut f = facts(4, 3.5, 0.6, &[("toilet", 0.01), ("wall", 0.5)]);
    f.categories_near = vec![("sink".into(), 1.5)];
    f.unknown_area_m2 = 25.0;
    f.turn_deg = 90.0;
    let p = PriorPlanner { weights };
    let t = p.terms("toilet", &f);
    let presence = 1.0 - (-1.0f32).exp();
    assert!((t.target_presence - presence).abs() < 1e-6, "{t:?}");
    let sink = (-1.0f32).exp();
    let p_context = target_probability("toilet", &ev(&[("sink", sink)]));
    assert!((t.p_target_from_context - p_context).abs() < 1e-6);
    assert!((t.room_gain - (p_context - target_probability("toilet", &[]))).abs() < 1e-6);
    assert_eq!((t.unobserved_share, t.unknown_area_m2, t.path_length_m), (0.6, 10.0, 3.5));
    assert!((t.room_log_ratio - (p_context / target_probability("toilet", &[])).ln()).abs() < 1e-5);
    assert!(t.room_log_ratio > 0.0, "a sink makes a toilet likelier");
    let by_hand = 2.0 * presence + 3.0 * t.room_gain + 0.5 * t.room_log_ratio + 0.7 * 0.6 + 0.1 * 10.0 - 0.2 * 3.5 - 0.002 * 90.0;
    assert!((t.score(&weights) - by_hand).abs() < 1e-5);
    // With the unobserved share capped at 0.4 the 0.6 counts as 0.4; a NaN share stays NaN.
    let capped = PriorWeights { unobserved_cap: 0.4, ..weights };
    assert!((t.score(&capped) - (by_hand - 0.7 * 0.2)).abs() < 1e-5, "{} vs {}", t.score(&capped), by_hand - 0.14);
    // Explaining away at 20 m^2: the (capped) 10 m^2 left halves the positive room gain.
    let explained = PriorWeights { room_full_unknown_m2: 20.0, ..weights };
    assert!((t.score(&explained) - (by_hand - 3.0 * t.room_gain * 0.5)).abs() < 1e-5, "{}", t.score(&explained));
    let nan = gsnav_core::policy::baselines::PriorTerms { unobserved_share: f32::NAN, ..t.clone() };
    assert!(nan.score(&capped).is_nan());
    let mut planner = PriorPlanner { weights };
    let a = planner.choose(&query("toilet", vec![f.clone(), facts(5, 1.0, 0.1, &[])])).unwrap();
    assert_eq!(a.per_frontier[0].score, Some(t.score(&weights)));
    assert!(a.per_frontier[0].description.contains("toilet itself 0.63"), "{}", a.per_frontier[0].description);
    // A sighting beyond the depth range through the frontier adds its weight once, however
    // many sightings point there, and the description says so.
    let mut sighted = f.clone();
    sighted.target_sightings = 2;
    let ts = p.terms("toilet", &sighted);
    assert_eq!(ts.target_sighted, 1.0);
    assert!((ts.score(&weights) - (by_hand + 1.25)).abs() < 1e-5);
    let a = planner.choose(&query("toilet", vec![sighted, facts(5, 1.0, 0.1, &[])])).unwrap();
    assert!(a.per_frontier[0].description.contains("sighted beyond the depth range in its direction 2 time(s)"), "{}", a.per_frontier[0].description);
}
