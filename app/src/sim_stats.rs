//! `gsnav sim stats`: the statistics `docs/hm3d.md` measures for HM3D ObjectNav, for a dataset
//! of gsnav houses, so a house preset can be set side by side with HM3D: start-to-goal geodesic
//! distances and geodesic / Euclidean ratios, target instances and view points, rooms, hallways,
//! navigable area and objects per scene, and how often every instance of the target can be seen
//! only from inside its own room.

use anyhow::{Context, Result};
use gsnav_sim::dataset::read_dataset;
use gsnav_sim::house::house_of_scene_id;
use gsnav_sim::scene::RoomKind;
use gsnav_sim::{AgentConfig, Env, SensorConfig};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, clap::Args)]
pub struct StatsArgs {
    /// A dataset of gsnav houses (`gsnav sim episodes`); houses are rebuilt from their scene ids.
    #[arg(long)]
    pub episodes: PathBuf,
    /// Print JSON (per statistic: min, q1, median, q3, max, mean; shares) instead of markdown.
    #[arg(long)]
    pub json: bool,
}

/// min, q1, median, q3, max, mean; quartiles interpolated as Python's
/// `statistics.quantiles(method="inclusive")`, the method of docs/hm3d.md.
#[must_use]
pub fn summary(values: &[f64]) -> Option<[f64; 6]> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let (&first, &last) = (v.first()?, v.last()?);
    let q = |p: f64| {
        let x = p * (n - 1) as f64;
        let i = (x.floor() as usize).min(n.saturating_sub(2));
        if n == 1 { v[0] } else { v[i] + (x - i as f64) * (v[i + 1] - v[i]) }
    };
    Some([first, q(0.25), q(0.5), q(0.75), last, v.iter().sum::<f64>() / n as f64])
}

struct Collected {
    stats: BTreeMap<&'static str, Vec<f64>>,
    shares: BTreeMap<&'static str, (usize, usize)>,
    scenes: usize,
    episodes: usize,
}

fn collect(a: &StatsArgs) -> Result<Collected> {
    let d = read_dataset(&a.episodes)?;
    let mut by_scene: BTreeMap<&str, Vec<&gsnav_sim::dataset::EpisodeRecord>> = BTreeMap::new();
    for e in &d.episodes {
        by_scene.entry(e.scene_id.as_str()).or_default().push(e);
    }
    let mut c = Collected { stats: BTreeMap::new(), shares: BTreeMap::new(), scenes: by_scene.len(), episodes: d.episodes.len() };
    let mut push = |k: &'static str, v: f64| c.stats.entry(k).or_default().push(v);
    let mut share = BTreeMap::<&'static str, (usize, usize)>::new();
    let mut count = |k: &'static str, yes: bool| {
        let s = share.entry(k).or_default();
        s.0 += usize::from(yes);
        s.1 += 1;
    };
    for (scene_id, eps) in &by_scene {
        let scene = house_of_scene_id(scene_id).with_context(|| format!("scene '{scene_id}' is not a gsnav house"))??;
        let env = Env::new(Arc::new(scene), AgentConfig::default(), SensorConfig::default())?;
        let s = &env.scene;
        let g = &env.grid;
        push("rooms per scene (hallways not counted)", s.rooms.iter().filter(|r| r.kind != RoomKind::Hallway).count() as f64);
        push("hallways per scene", s.rooms.iter().filter(|r| r.kind == RoomKind::Hallway).count() as f64);
        push("navigable area per scene (m^2)", g.navigable.iter().filter(|n| **n).count() as f64 * f64::from(g.cell_m).powi(2));
        push("objects per scene", s.instances.iter().filter(|i| i.is_object).count() as f64);
        for cat in gsnav_sim::episodes::HM3D_CATEGORIES {
            let n = s.instances.iter().filter(|i| i.is_object && i.category == cat).count() as f64;
            push(per_scene_key(cat), n);
        }
        for e in eps {
            let goals = d.goals_of(e).map_or(&[][..], Vec::as_slice);
            push("geodesic start-to-goal (m)", f64::from(e.info.geodesic_distance));
            if let Some(euc) = e.info.euclidean_distance.filter(|v| *v > 0.0) {
                let ratio = f64::from(e.info.geodesic_distance / euc);
                push("geodesic / Euclidean to the nearest view point", ratio);
                for (k, t) in [("ratio > 1.1", 1.1), ("ratio > 1.5", 1.5), ("ratio > 2", 2.0)] {
                    count(k, ratio > t);
                }
            }
            count("geodesic > 10 m", e.info.geodesic_distance > 10.0);
            push("target instances per episode", goals.len() as f64);
            count("single target instance", goals.len() == 1);
            // Seen only from inside its room: every view point of the instance lies in the room
            // the instance stands in.
            let inside_only = goals.iter().all(|gr| {
                let Some(inst) = gr.object_id.as_u64().and_then(|id| s.instances.iter().find(|i| u64::from(i.id) == id)) else { return false };
                let Some(room) = inst.room.and_then(|r| s.rooms.get(r)) else { return false };
                gr.view_points.iter().all(|v| room.rect.contains([v.agent_state.position[0], v.agent_state.position[2]]))
            });
            count("every target instance seen only from inside its room", inside_only);
        }
        let mut seen = std::collections::BTreeSet::new();
        for e in eps {
            for gr in d.goals_of(e).map_or(&[][..], Vec::as_slice) {
                if seen.insert(gr.object_id.to_string()) {
                    push("view points per goal instance", gr.view_points.len() as f64);
                }
            }
        }
    }
    c.shares = share;
    Ok(c)
}

fn per_scene_key(cat: &str) -> &'static str {
    match cat {
        "chair" => "chairs per scene",
        "bed" => "beds per scene",
        "plant" => "plants per scene",
        "toilet" => "toilets per scene",
        "tv_monitor" => "tv_monitors per scene",
        _ => "sofas per scene",
    }
}

pub fn stats(a: &StatsArgs) -> Result<()> {
    let c = collect(a)?;
    if a.json {
        let stats: serde_json::Map<String, serde_json::Value> = c
            .stats
            .iter()
            .filter_map(|(k, v)| {
                let s = summary(v)?;
                Some(((*k).to_owned(), serde_json::json!({ "min": s[0], "q1": s[1], "median": s[2], "q3": s[3], "max": s[4], "mean": s[5], "n": v.len() })))
            })
            .collect();
        let shares: serde_json::Map<String, serde_json::Value> =
            c.shares.iter().map(|(k, (y, n))| ((*k).to_owned(), serde_json::json!(*y as f64 / (*n).max(1) as f64))).collect();
        println!(
            "{}",
            serde_json::json!({ "dataset": a.episodes.display().to_string(), "scenes": c.scenes, "episodes": c.episodes, "stats": stats, "shares": shares })
        );
        return Ok(());
    }
    println!("{} episodes in {} scenes of {}\n", c.episodes, c.scenes, a.episodes.display());
    println!("| statistic | min | q1 | median | q3 | max | mean |\n|---|---:|---:|---:|---:|---:|---:|");
    for (k, v) in &c.stats {
        if let Some(s) = summary(v) {
            println!("| {k} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |", s[0], s[1], s[2], s[3], s[4], s[5]);
        }
    }
    println!("\n| share of episodes | % |\n|---|---:|");
    for (k, (y, n)) in &c.shares {
        println!("| {k} | {:.1} |", 100.0 * *y as f64 / (*n).max(1) as f64);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::summary;

    #[test]
    fn summary_matches_python_inclusive_quartiles() {
        // statistics.quantiles([1, 2, 4, 8, 16], n=4, method="inclusive") == [2.0, 4.0, 8.0]
        let s = summary(&[16.0, 1.0, 8.0, 2.0, 4.0]).unwrap();
        assert_eq!(s, [1.0, 2.0, 4.0, 8.0, 16.0, 6.2]);
        // [1, 2, 3, 4] -> [1.75, 2.5, 3.25]
        let s = summary(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(&s[1..4], &[1.75, 2.5, 3.25]);
        assert!(summary(&[]).is_none());
    }
}
