//! ObjectNav metrics exactly as habitat-lab defines them:
//!
//! - Success = STOP was called and the distance to goal (geodesic to the nearest view point)
//!   is below `success_distance_m` (0.1 m).
//! - SPL = S * l / max(l, p), l = geodesic start-to-goal distance, p = length walked.
//! - SoftSPL = max(0, 1 - d_T / d_0) * l / max(l, p).
//! - DTG = distance to goal at the end.
//!
//! Results are written one JSON object per line; [`Summary`] averages them overall and per category.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Success radius around view points (Habitat ObjectNav: 0.1 m).
pub const SUCCESS_DISTANCE_M: f32 = 0.1;

/// One finished episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub episode_id: String,
    pub scene_id: String,
    pub object_category: String,
    pub called_stop: bool,
    pub steps: u32,
    /// l: geodesic distance from the start to the nearest view point.
    pub start_distance_m: f32,
    /// p: length of the path walked.
    pub path_length_m: f32,
    /// d_T: geodesic distance to the nearest view point at the end.
    pub distance_to_goal_m: f32,
    pub success: bool,
    pub spl: f32,
    pub soft_spl: f32,
}

/// Success, SPL and SoftSPL for one episode.
#[must_use]
pub fn score(called_stop: bool, start_distance_m: f32, path_length_m: f32, distance_to_goal_m: f32, success_distance_m: f32) -> (bool, f32, f32) {
    let success = called_stop && distance_to_goal_m < success_distance_m;
    let l = start_distance_m;
    let path_ratio = if l <= 0.0 { 1.0 } else { l / l.max(path_length_m) };
    let spl = if success { path_ratio } else { 0.0 };
    let soft = if l <= 0.0 { if distance_to_goal_m <= 0.0 { 1.0 } else { 0.0 } } else { (1.0 - distance_to_goal_m / l).max(0.0) };
    (success, spl, soft * path_ratio)
}

impl EpisodeResult {
    /// Scores an episode with Habitat's rules.
    #[must_use]
    pub fn new(
        episode_id: &str,
        scene_id: &str,
        category: &str,
        called_stop: bool,
        steps: u32,
        start_distance_m: f32,
        path_length_m: f32,
        distance_to_goal_m: f32,
    ) -> Self {
        let (success, spl, soft_spl) = score(called_stop, start_distance_m, path_length_m, distance_to_goal_m, SUCCESS_DISTANCE_M);
        Self {
            episode_id: episode_id.into(),
            scene_id: scene_id.into(),
            object_category: category.into(),
            called_stop,
            steps,
            start_distance_m,
            path_length_m,
            distance_to_goal_m,
            success,
            spl,
            soft_spl,
        }
    }
}

/// Means over a set of results.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Means {
    pub episodes: usize,
    pub success: f64,
    pub spl: f64,
    pub soft_spl: f64,
    pub distance_to_goal_m: f64,
}

impl Means {
    fn of<'a>(it: impl Iterator<Item = &'a EpisodeResult>) -> Self {
        let mut m = Self::default();
        for r in it {
            m.episodes += 1;
            m.success += f64::from(u8::from(r.success));
            m.spl += f64::from(r.spl);
            m.soft_spl += f64::from(r.soft_spl);
            m.distance_to_goal_m += f64::from(r.distance_to_goal_m);
        }
        if m.episodes > 0 {
            let n = m.episodes as f64;
            m.success /= n;
            m.spl /= n;
            m.soft_spl /= n;
            m.distance_to_goal_m /= n;
        }
        m
    }
}

/// Overall and per-category means.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub overall: Means,
    pub per_category: BTreeMap<String, Means>,
}

impl Summary {
    /// A markdown table: per category and overall, episodes, SR, SPL and SoftSPL in percent,
    /// DTG in metres.
    #[must_use]
    pub fn markdown_table(&self) -> String {
        let mut out = String::from("| category | episodes | SR (%) | SPL (%) | SoftSPL (%) | DTG (m) |\n|---|---:|---:|---:|---:|---:|\n");
        for (c, m) in self.per_category.iter().chain(std::iter::once((&"**all**".to_owned(), &self.overall))) {
            out.push_str(&format!(
                "| {c} | {} | {:.1} | {:.1} | {:.1} | {:.2} |\n",
                m.episodes,
                100.0 * m.success,
                100.0 * m.spl,
                100.0 * m.soft_spl,
                m.distance_to_goal_m
            ));
        }
        out
    }
}

#[must_use]
pub fn summarize(results: &[EpisodeResult]) -> Summary {
    let mut cats: Vec<&str> = results.iter().map(|r| r.object_category.as_str()).collect();
    cats.sort_unstable();
    cats.dedup();
    Summary {
        overall: Means::of(results.iter()),
        per_category: cats.into_iter().map(|c| (c.to_owned(), Means::of(results.iter().filter(|r| r.object_category == c)))).collect(),
    }
}

/// Writes results as JSON lines, then flushes `w`: a `BufWriter` passed by value would
/// otherwise flush on drop and lose the error, so a full disk would pass as written.
pub fn write_jsonl<W: std::io::Write>(mut w: W, results: &[EpisodeResult]) -> std::io::Result<()> {
    for r in results {
        serde_json::to_writer(&mut w, r)?;
        w.write_all(b"\n")?;
    }
    w.flush()
}

/// Reads JSON lines written by [`write_jsonl`].
pub fn read_jsonl(text: &str) -> Result<Vec<EpisodeResult>, serde_json::Error> {
    text.lines().filter(|l| !l.trim().is_empty()).map(serde_json::from_str).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_cases() {
        // l = 5, walked 8, stopped 0.05 m from a view point: success, SPL = 5/8, SoftSPL = (1 - 0.01) * 5/8.
        let (s, spl, soft) = score(true, 5.0, 8.0, 0.05, 0.1);
        assert!(s);
        assert!((spl - 0.625).abs() < 1e-6);
        assert!((soft - 0.99 * 0.625).abs() < 1e-6);
        // Walked less than l (impossible path but the formula clamps): SPL = 1.
        assert_eq!(score(true, 5.0, 4.0, 0.0, 0.1).1, 1.0);
        // No STOP: failure even on the goal; SoftSPL still counts progress: (1 - 0/5) * 5/10.
        let (s, spl, soft) = score(false, 5.0, 10.0, 0.0, 0.1);
        assert!(!s && spl == 0.0);
        assert!((soft - 0.5).abs() < 1e-6);
        // Stopped 0.1 m away: not < 0.1, failure; SoftSPL = (1 - 0.1/4) * 4/4 = 0.975.
        let (s, _, soft) = score(true, 4.0, 4.0, 0.1, 0.1);
        assert!(!s);
        assert!((soft - 0.975).abs() < 1e-6);
        // Ended farther than it started: SoftSPL clamps at 0.
        assert_eq!(score(true, 2.0, 3.0, 6.0, 0.1).2, 0.0);
    }

    #[test]
    fn summary_per_category() {
        let r = vec![
            EpisodeResult::new("0", "s", "bed", true, 10, 2.0, 4.0, 0.0),
            EpisodeResult::new("1", "s", "bed", false, 500, 2.0, 4.0, 1.0),
            EpisodeResult::new("2", "s", "chair", true, 10, 3.0, 3.0, 0.05),
        ];
        let s = summarize(&r);
        assert_eq!(s.overall.episodes, 3);
        assert!((s.overall.success - 2.0 / 3.0).abs() < 1e-9);
        assert!((s.per_category["bed"].spl - 0.25).abs() < 1e-9);
        assert!((s.per_category["chair"].spl - 1.0).abs() < 1e-9);
        let mut buf = Vec::new();
        write_jsonl(&mut buf, &r).unwrap();
        assert_eq!(read_jsonl(std::str::from_utf8(&buf).unwrap()).unwrap(), r);
    }

    /// Accepts every write and fails the flush, as a buffered file on a full disk does.
    struct FailingFlush;

    impl std::io::Write for FailingFlush {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Err(std::io::Error::other("no space left on device"))
        }
    }

    #[test]
    fn write_jsonl_flushes_and_returns_the_flush_error() {
        let r = vec![EpisodeResult::new("0", "s", "bed", true, 10, 2.0, 4.0, 0.0)];
        let e = write_jsonl(FailingFlush, &r).unwrap_err();
        assert_eq!(e.to_string(), "no space left on device");
        // A real full disk: the few bytes sit in the BufWriter until the flush, which must fail.
        if cfg!(target_os = "linux")
            && let Ok(f) = std::fs::OpenOptions::new().write(true).open("/dev/full")
        {
            let e = write_jsonl(std::io::BufWriter::new(f), &r).unwrap_err();
            assert_eq!(e.raw_os_error(), Some(28), "ENOSPC, got {e}");
        }
    }
}
