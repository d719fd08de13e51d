//! `gsnav eval-compare`: two `gsnav eval` result files on the same episodes, compared episode by
//! episode. Two setups run on the same episodes are paired samples, so the question "is B
//! better than A, or is that chance?" is answered by the paired difference: its mean, its
//! standard error and a 95 % interval (normal approximation), the episodes B gains and loses,
//! and McNemar's exact test on those (a two-sided binomial test of gains against losses, as
//! `scipy.stats.binomtest(gains, gains + losses)`). Per category and overall, for SR and SPL.

use crate::eval_cmd::{EvalRow, read_rows};
use anyhow::Result;
use gsnav_core::annotate::{BLACK, BLUE, draw_text, text_size};
use gsnav_renderer::image::{Image, Rgb8};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// The baseline's results (JSON lines of `gsnav eval --out`, or `gsnav eval-merge --out`).
    pub baseline: PathBuf,
    /// The results compared with it (the same episodes, another planner, ablation or commit).
    pub candidate: PathBuf,
    /// Print the figures as JSON instead of a markdown table.
    #[arg(long)]
    pub json: bool,
    /// Also draw SR per category as a bar chart (PNG): A grey, B blue, and on B's bar the 95 %
    /// interval of the paired difference, placed at A's SR plus the interval.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

/// One row of the comparison: a category, or "all".
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CompareRow {
    pub category: String,
    /// Episodes in both files.
    pub episodes: usize,
    pub sr_baseline_pct: f64,
    pub sr_candidate_pct: f64,
    /// Candidate minus baseline, percentage points.
    pub sr_diff_pct: f64,
    /// Standard error of the paired SR difference (sample standard deviation / sqrt(n)).
    pub sr_diff_se_pct: f64,
    /// 95 % interval of the SR difference (difference -/+ 1.96 SE).
    pub sr_diff_ci95_pct: [f64; 2],
    /// Episodes the candidate succeeds on and the baseline fails (gains), and the reverse.
    pub gains: usize,
    pub losses: usize,
    /// McNemar's exact two-sided p-value for gains against losses (1 when there are none).
    pub mcnemar_p: f64,
    pub spl_baseline_pct: f64,
    pub spl_candidate_pct: f64,
    pub spl_diff_pct: f64,
    pub spl_diff_se_pct: f64,
}

/// The whole comparison.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub baseline: String,
    pub candidate: String,
    /// Episodes (scene id, episode id) in one file only: not compared.
    pub only_in_baseline: usize,
    pub only_in_candidate: usize,
    /// Per category (sorted), then "all".
    pub rows: Vec<CompareRow>,
}

/// Mean and standard error of the mean (sample standard deviation / sqrt(n); 0 below 2 values).
fn mean_and_se(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, (var / n as f64).sqrt())
}

/// McNemar's exact test: the two-sided binomial p-value of `gains` out of `gains + losses`
/// discordant pairs at 1/2 (twice the smaller tail, at most 1).
#[must_use]
pub fn mcnemar_exact_p(gains: usize, losses: usize) -> f64 {
    let n = gains + losses;
    if n == 0 {
        return 1.0;
    }
    let k = gains.min(losses);
    // P(X <= k) for X ~ Bin(n, 1/2), summed in log space (n may be in the thousands).
    let ln_half_n = n as f64 * 0.5f64.ln();
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

fn row(category: &str, pairs: &[(&EvalRow, &EvalRow)]) -> CompareRow {
    let n = pairs.len();
    let pct = |v: f64| 100.0 * v;
    // Per pair: (baseline, candidate, candidate - baseline) of a per-episode value.
    let paired = |f: fn(&EvalRow) -> f64| -> [(f64, f64); 3] {
        let (a, b): (Vec<f64>, Vec<f64>) = pairs.iter().map(|(x, y)| (f(x), f(y))).unzip();
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        [mean_and_se(&a), mean_and_se(&b), mean_and_se(&d)]
    };
    let [(sr_a, _), (sr_b, _), (sr_diff, sr_se)] = paired(|r| if r.success { 1.0 } else { 0.0 });
    let [(spl_a, _), (spl_b, _), (spl_diff, spl_se)] = paired(|r| f64::from(r.spl));
    let gains = pairs.iter().filter(|(a, b)| b.success && !a.success).count();
    let losses = pairs.iter().filter(|(a, b)| a.success && !b.success).count();
    CompareRow {
        category: category.to_owned(),
        episodes: n,
        sr_baseline_pct: pct(sr_a),
        sr_candidate_pct: pct(sr_b),
        sr_diff_pct: pct(sr_diff),
        sr_diff_se_pct: pct(sr_se),
        sr_diff_ci95_pct: [pct(sr_diff - 1.96 * sr_se), pct(sr_diff + 1.96 * sr_se)],
        gains,
        losses,
        mcnemar_p: mcnemar_exact_p(gains, losses),
        spl_baseline_pct: pct(spl_a),
        spl_candidate_pct: pct(spl_b),
        spl_diff_pct: pct(spl_diff),
        spl_diff_se_pct: pct(spl_se),
    }
}

/// The setups' names as the rows give them ("prior, ablation none, forward 0.25 m / turn 30
/// deg / look 30 deg, 150 steps"; the agent where the rows record it; several when mixed).
fn setup_name(rows: &[EvalRow]) -> String {
    let mut names: Vec<String> =
        rows.iter().map(|r| format!("{}, ablation {}{}", r.planner, r.ablation, r.agent.map_or(String::new(), |a| format!(", {a}")))).collect();
    names.sort();
    names.dedup();
    names.join(" + ")
}

/// Pairs the episodes of two result sets by (scene id, episode id) and compares them. An
/// episode twice in one set is an error.
pub fn compare(baseline: &[EvalRow], candidate: &[EvalRow]) -> Result<Comparison> {
    let index = |rows: &[EvalRow], what: &str| -> Result<BTreeMap<(String, String), usize>> {
        let mut m = BTreeMap::new();
        for (i, r) in rows.iter().enumerate() {
            anyhow::ensure!(
                m.insert((r.scene_id.clone(), r.episode_id.clone()), i).is_none(),
                "the {what} has episode {} of {} twice",
                r.episode_id,
                r.scene_id
            );
        }
        Ok(m)
    };
    let a = index(baseline, "baseline")?;
    let b = index(candidate, "candidate")?;
    let pairs: Vec<(&EvalRow, &EvalRow)> = a.iter().filter_map(|(k, &i)| b.get(k).map(|&j| (&baseline[i], &candidate[j]))).collect();
    anyhow::ensure!(!pairs.is_empty(), "the two files have no episode (scene id and episode id) in common");
    // The same id in the same scene can still be another episode (gsnav datasets number from 0,
    // so two datasets of one house share ids): the target and the start distance must agree.
    for (x, y) in &pairs {
        anyhow::ensure!(
            x.category == y.category && (x.start_distance_m - y.start_distance_m).abs() <= 1e-3,
            "episode {} of {} differs between the files ({} from {:.3} m against {} from {:.3} m): results of different datasets?",
            x.episode_id,
            x.scene_id,
            x.category,
            x.start_distance_m,
            y.category,
            y.start_distance_m
        );
    }
    let mut by_category: BTreeMap<&str, Vec<(&EvalRow, &EvalRow)>> = BTreeMap::new();
    for p in &pairs {
        by_category.entry(p.0.category.as_str()).or_default().push(*p);
    }
    let mut rows: Vec<CompareRow> = by_category.iter().map(|(c, ps)| row(c, ps)).collect();
    rows.push(row("all", &pairs));
    Ok(Comparison {
        baseline: setup_name(baseline),
        candidate: setup_name(candidate),
        only_in_baseline: a.keys().filter(|k| !b.contains_key(*k)).count(),
        only_in_candidate: b.keys().filter(|k| !a.contains_key(*k)).count(),
        rows,
    })
}

impl Comparison {
    /// The markdown table (with a header line naming the setups).
    #[must_use]
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "A (baseline): {}; B (candidate): {}; {} paired episodes ({} only in A, {} only in B)\n\n",
            self.baseline,
            self.candidate,
            self.rows.last().map_or(0, |r| r.episodes),
            self.only_in_baseline,
            self.only_in_candidate
        );
        s += "| category | episodes | SR A (%) | SR B (%) | B - A (SR points) | 95 % interval | B gains / loses | McNemar p | SPL A (%) | SPL B (%) | B - A (SPL points) |\n";
        s += "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for r in &self.rows {
            let name = if r.category == "all" { "**all**".to_owned() } else { r.category.clone() };
            s += &format!(
                "| {name} | {} | {:.1} | {:.1} | {:+.1} ± {:.1} | {:+.1} to {:+.1} | {} / {} | {} | {:.1} | {:.1} | {:+.1} ± {:.1} |\n",
                r.episodes,
                r.sr_baseline_pct,
                r.sr_candidate_pct,
                r.sr_diff_pct,
                r.sr_diff_se_pct,
                r.sr_diff_ci95_pct[0],
                r.sr_diff_ci95_pct[1],
                r.gains,
                r.losses,
                if r.mcnemar_p < 0.001 { "< 0.001".to_owned() } else { format!("{:.3}", r.mcnemar_p) },
                r.spl_baseline_pct,
                r.spl_candidate_pct,
                r.spl_diff_pct,
                r.spl_diff_se_pct
            );
        }
        s += "\n± is one standard error of the paired difference; the interval is ± 1.96 of them (a normal approximation: with few episodes or discordant pairs, read McNemar's p).\n";
        s
    }
}

/// Geometry of [`Comparison::plot`] (pixels).
const PLOT_TOP: usize = 70;
const PLOT_HEIGHT: usize = 300;
const PLOT_LEFT: usize = 44;
const BAR_WIDTH: usize = 30;
const BAR_GAP: usize = 4;
const GROUP_WIDTH: usize = 2 * BAR_WIDTH + BAR_GAP + 36;
const GREY: Rgb8 = [150, 150, 150];
const GRID: Rgb8 = [225, 225, 225];

fn fill_rect(img: &mut Image<Rgb8>, x0: usize, y0: usize, x1: usize, y1: usize, c: Rgb8) {
    let (w, h) = (img.width as usize, img.height as usize);
    for y in y0.min(h)..y1.min(h) {
        for x in x0.min(w)..x1.min(w) {
            img.data[y * w + x] = c;
        }
    }
}

impl Comparison {
    /// The image row of an SR value in percent (0 at the bottom of the plot, 100 at its top).
    fn plot_y(sr_pct: f64) -> usize {
        PLOT_TOP + PLOT_HEIGHT - (sr_pct.clamp(0.0, 100.0) / 100.0 * PLOT_HEIGHT as f64).round() as usize
    }

    /// The left edge of group `i`'s A bar (B's is `BAR_WIDTH + BAR_GAP` to its right).
    fn plot_bar_x(i: usize) -> usize {
        PLOT_LEFT + 18 + i * GROUP_WIDTH
    }

    /// SR per category and overall as grouped bars: A grey, B blue, the values above them; on B's
    /// bar a black whisker from A + the lower end of the difference's 95 % interval to A + its
    /// upper end (B's bar top lies inside it; where it clears A's bar top, B differs beyond
    /// chance). Grid lines every 25 %; the legend names the setups.
    #[must_use]
    pub fn plot(&self) -> Image<Rgb8> {
        let short = |name: &str| name.split(',').next().unwrap_or(name).trim().to_owned();
        let (legend_a, legend_b) = (format!("A {}", short(&self.baseline)), format!("B {}", short(&self.candidate)));
        let note = format!("{} episodes - whisker 95 pct interval of B - A", self.rows.last().map_or(0, |r| r.episodes));
        let legend_end = PLOT_LEFT + 48 + text_size(&legend_a, 2).0 + 18 + text_size(&legend_b, 2).0;
        let width = (Self::plot_bar_x(self.rows.len()) + 10).max(legend_end + 10).max(PLOT_LEFT + 10 + text_size(&note, 2).0 + 10);
        let height = PLOT_TOP + PLOT_HEIGHT + 40;
        let mut img = Image { width: width as u32, height: height as u32, data: vec![[255, 255, 255]; width * height] };
        for level in [0.0, 25.0, 50.0, 75.0, 100.0] {
            let y = Self::plot_y(level);
            fill_rect(&mut img, PLOT_LEFT, y, width - 10, y + 1, if level == 0.0 { BLACK } else { GRID });
            draw_text(&mut img, &format!("{level:.0}"), 8.0, y as f32 - 7.0, 2, BLACK);
        }
        let (sx, _) = text_size("SR", 2);
        draw_text(&mut img, "SR", (PLOT_LEFT - sx) as f32 / 2.0, 4.0, 2, BLACK);
        // Legend (the planner of each side; the glyphs have letters, digits, _ and - only), and
        // below it the episode count.
        fill_rect(&mut img, PLOT_LEFT + 10, 10, PLOT_LEFT + 24, 24, GREY);
        draw_text(&mut img, &legend_a, (PLOT_LEFT + 28) as f32, 7.0, 2, BLACK);
        let bx = PLOT_LEFT + 48 + text_size(&legend_a, 2).0;
        fill_rect(&mut img, bx, 10, bx + 14, 24, BLUE);
        draw_text(&mut img, &legend_b, (bx + 18) as f32, 7.0, 2, BLACK);
        draw_text(&mut img, &note, (PLOT_LEFT + 10) as f32, 29.0, 2, BLACK);
        let base = Self::plot_y(0.0);
        for (i, r) in self.rows.iter().enumerate() {
            let xa = Self::plot_bar_x(i);
            let xb = xa + BAR_WIDTH + BAR_GAP;
            fill_rect(&mut img, xa, Self::plot_y(r.sr_baseline_pct), xa + BAR_WIDTH, base, GREY);
            fill_rect(&mut img, xb, Self::plot_y(r.sr_candidate_pct), xb + BAR_WIDTH, base, BLUE);
            let (lo, hi) = (Self::plot_y(r.sr_baseline_pct + r.sr_diff_ci95_pct[0]), Self::plot_y(r.sr_baseline_pct + r.sr_diff_ci95_pct[1]));
            let mid = xb + BAR_WIDTH / 2;
            fill_rect(&mut img, mid - 1, hi, mid + 1, lo + 1, BLACK);
            fill_rect(&mut img, mid - 6, hi, mid + 6, hi + 2, BLACK);
            fill_rect(&mut img, mid - 6, lo, mid + 6, lo + 2, BLACK);
            for (x, v) in [(xa, r.sr_baseline_pct), (xb, r.sr_candidate_pct)] {
                let label = format!("{v:.0}");
                let (tw, th) = text_size(&label, 2);
                let y = Self::plot_y(v).saturating_sub(th + 2).min(if x == xb { hi.saturating_sub(th + 3) } else { usize::MAX });
                draw_text(&mut img, &label, (x + (BAR_WIDTH - tw.min(BAR_WIDTH)) / 2) as f32, y as f32, 2, BLACK);
            }
            // A name wider than its group is cut (it would blank its neighbours' labels).
            let mut name = if r.category == "tv_monitor" { "tv".to_owned() } else { r.category.clone() };
            while text_size(&name, 2).0 > GROUP_WIDTH - 4 && name.pop().is_some() {}
            let (tw, _) = text_size(&name, 2);
            draw_text(&mut img, &name, (xa + BAR_WIDTH + BAR_GAP / 2) as f32 - tw as f32 / 2.0, (base + 8) as f32, 2, BLACK);
        }
        img
    }
}

pub fn run(args: &CompareArgs) -> Result<()> {
    crate::io::check_outputs(&[("--plot", args.plot.as_deref())], args.overwrite)?;
    let baseline = read_rows(&args.baseline)?;
    let candidate = read_rows(&args.candidate)?;
    let c = compare(&baseline, &candidate)?;
    if let Some(p) = &args.plot {
        let img = c.plot();
        let rgb: Vec<u8> = img.data.iter().flatten().copied().collect();
        crate::io::write_rgb_png(p, img.width, img.height, &rgb)?;
        eprintln!("SR chart -> {}", p.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print!("{}", c.markdown());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn rows(planner: &str, outcomes: &[(&str, bool, f32)]) -> Vec<EvalRow> {
        outcomes
            .iter()
            .enumerate()
            .map(|(i, (category, success, spl))| {
                let mut r: EvalRow = serde_json::from_value(serde_json::json!({
                    "episode_id": i.to_string(), "scene_id": format!("gsnav/house_{:08}.house", i / 2), "category": category,
                    "success": success, "spl": spl, "soft_spl": spl, "distance_to_goal": 0.5, "steps": 100, "planner": planner,
                    "ablation": "none", "called_stop": true, "start_distance_m": 5.0, "path_length_m": 6.0, "planning_steps": 3,
                    "verifications": 1, "verifications_confirmed": 1, "planner_failures": 0, "wall_ms": 1.0
                }))
                .unwrap();
                r.planner = planner.to_owned();
                r
            })
            .collect()
    }

    /// McNemar's exact p against values from the binomial distribution worked by hand (and as
    /// `scipy.stats.binomtest(k, n).pvalue` gives them): 2 of 10 discordant pairs,
    /// 2 * (1 + 10 + 45) / 1024 = 0.109375; 7 of 30: 0.0052229; even splits and no pairs: 1.
    #[test]
    fn mcnemar_matches_the_binomial_test() {
        assert!((mcnemar_exact_p(8, 2) - 0.109_375).abs() < 1e-12);
        assert!((mcnemar_exact_p(2, 8) - 0.109_375).abs() < 1e-12);
        assert!((mcnemar_exact_p(7, 23) - 0.005_222_879_350_185).abs() < 1e-12);
        assert_eq!(mcnemar_exact_p(5, 5), 1.0);
        assert_eq!(mcnemar_exact_p(0, 0), 1.0);
        // Large counts (worked with exact fractions): no overflow of C(n, k); 2 / 2^1000 =
        // 1.8665e-301; 480 of 1000: 0.2174483; a p below the smallest f64 reads 0.
        let p = mcnemar_exact_p(0, 1000);
        assert!((p / 1.866_527_237_006_437_8e-301 - 1.0).abs() < 1e-9, "{p}");
        assert!((mcnemar_exact_p(480, 520) - 0.217_448_293_204_140_9).abs() < 1e-9, "{}", mcnemar_exact_p(480, 520));
        assert_eq!(mcnemar_exact_p(0, 5000), 0.0);
    }

    /// 20 paired episodes, B gains 8 and loses 2: +30 SR points; the paired SE is the sample
    /// standard deviation of the 20 differences (eight 1s, two -1s, ten 0s) over sqrt(20),
    /// 0.1468977 (worked separately); the categories split the same pairs.
    #[test]
    fn paired_difference_gains_losses_and_se() {
        let mut a_out = Vec::new();
        let mut b_out = Vec::new();
        for i in 0..20 {
            let category = if i < 10 { "chair" } else { "bed" };
            let (a, b) = match i {
                0..8 => (false, true),
                8..10 => (true, false),
                10..15 => (true, true),
                _ => (false, false),
            };
            a_out.push((category, a, if a { 0.5 } else { 0.0 }));
            b_out.push((category, b, if b { 0.6 } else { 0.0 }));
        }
        let c = compare(&rows("random", &a_out), &rows("prior", &b_out)).unwrap();
        let all = c.rows.last().unwrap();
        assert_eq!((all.category.as_str(), all.episodes, all.gains, all.losses), ("all", 20, 8, 2));
        assert!((all.sr_baseline_pct - 35.0).abs() < 1e-9 && (all.sr_candidate_pct - 65.0).abs() < 1e-9);
        assert!((all.sr_diff_pct - 30.0).abs() < 1e-9);
        assert!((all.sr_diff_se_pct - 14.689_774_459_950_38).abs() < 1e-9, "{}", all.sr_diff_se_pct);
        assert!((all.sr_diff_ci95_pct[0] - (30.0 - 1.96 * 14.689_774_459_950_38)).abs() < 1e-9);
        assert!((all.mcnemar_p - 0.109_375).abs() < 1e-12);
        // SPL: A 7 x 0.5 / 20 = 17.5 %, B 13 x 0.6 / 20 = 39 %.
        assert!((all.spl_baseline_pct - 17.5).abs() < 1e-5 && (all.spl_candidate_pct - 39.0).abs() < 1e-5);
        let chair = c.rows.iter().find(|r| r.category == "chair").unwrap();
        assert_eq!((chair.episodes, chair.gains, chair.losses), (10, 8, 2));
        let bed = c.rows.iter().find(|r| r.category == "bed").unwrap();
        assert_eq!((bed.episodes, bed.gains, bed.losses, bed.sr_diff_pct), (10, 0, 0, 0.0));
        assert_eq!((c.baseline.as_str(), c.candidate.as_str()), ("random, ablation none", "prior, ablation none"));
        let md = c.markdown();
        assert!(md.contains("| **all** | 20 | 35.0 | 65.0 | +30.0 ± 14.7 |"), "{md}");
        // The chart: each bar reaches its SR (bed, chair, all), the whisker spans A + the interval.
        let img = c.plot();
        let px = |x: usize, y: usize| img.data[y * img.width as usize + x];
        for (i, r) in c.rows.iter().enumerate() {
            let (xa, xb) = (Comparison::plot_bar_x(i) + 3, Comparison::plot_bar_x(i) + BAR_WIDTH + BAR_GAP + 3);
            for (x, sr, colour) in [(xa, r.sr_baseline_pct, GREY), (xb, r.sr_candidate_pct, BLUE)] {
                let top = Comparison::plot_y(sr);
                assert_eq!(px(x, top + 1), colour, "{} at {sr}", r.category);
                assert_eq!(px(x, Comparison::plot_y(0.0) - 1), colour, "{}", r.category);
                assert_ne!(px(x, top.saturating_sub(12)), colour, "{} above {sr}", r.category);
            }
        }
        let mid = Comparison::plot_bar_x(2) + BAR_WIDTH + BAR_GAP + BAR_WIDTH / 2;
        let hi = Comparison::plot_y(35.0 + all.sr_diff_ci95_pct[1]);
        let lo = Comparison::plot_y(35.0 + all.sr_diff_ci95_pct[0]);
        assert_eq!((px(mid, hi), px(mid, lo), px(mid, (hi + lo) / 2)), (BLACK, BLACK, BLACK));
        assert_ne!(px(mid, hi - 3), BLACK);
    }

    /// Episodes pair by scene and episode id, not by position; unpaired ones are counted,
    /// duplicates and disjoint files are errors.
    #[test]
    fn setup_names_carry_the_agent_where_rows_record_it() {
        use crate::eval_cmd::AgentSetup;
        let mut a = rows("prior", &[("chair", true, 0.5), ("bed", false, 0.0)]);
        let mut b = rows("prior", &[("chair", true, 0.4), ("bed", true, 0.3)]);
        // Rows written before the agent was recorded keep the old names.
        assert_eq!(compare(&a, &b).unwrap().baseline, "prior, ablation none");
        let habitat = AgentSetup { forward_step_m: 0.25, turn_deg: 30.0, tilt_deg: 30.0, max_steps: 150 };
        let paper = AgentSetup { forward_step_m: 0.2, tilt_deg: 40.0, ..habitat };
        for r in &mut a {
            r.agent = Some(habitat);
        }
        for r in &mut b {
            r.agent = Some(paper);
        }
        let c = compare(&a, &b).unwrap();
        assert_eq!(c.baseline, "prior, ablation none, forward 0.25 m / turn 30 deg / look 30 deg, 150 steps");
        assert_eq!(c.candidate, "prior, ablation none, forward 0.2 m / turn 30 deg / look 40 deg, 150 steps");
        assert!(c.markdown().starts_with("A (baseline): prior, ablation none, forward 0.25 m"));
        // A row goes through its JSON line with the agent.
        let line = serde_json::to_string(&b[0]).unwrap();
        assert!(line.contains(r#""agent":{"forward_step_m":0.2,"turn_deg":30.0,"tilt_deg":40.0,"max_steps":150}"#), "{line}");
        let back: EvalRow = serde_json::from_str(&line).unwrap();
        assert_eq!(back.agent, Some(paper));
        // One file of two agents names both.
        b[1].agent = Some(habitat);
        assert_eq!(compare(&a, &b).unwrap().candidate.matches(" + ").count(), 1);
    }

    #[test]
    fn episodes_pair_by_scene_and_id() {
        let a = rows("prior", &[("chair", true, 0.5), ("chair", false, 0.0), ("bed", true, 0.4)]);
        let mut b = rows("random", &[("chair", false, 0.0), ("chair", true, 0.3)]);
        b.reverse();
        let c = compare(&a, &b).unwrap();
        let all = c.rows.last().unwrap();
        assert_eq!((all.episodes, all.gains, all.losses, c.only_in_baseline, c.only_in_candidate), (2, 1, 1, 1, 0));
        let mut twice = a.clone();
        twice.push(a[0].clone());
        assert!(format!("{:#}", compare(&twice, &b).unwrap_err()).contains("twice"));
        let mut other = b.clone();
        for r in &mut other {
            r.scene_id = "gsnav/house_99999999.house".into();
        }
        assert!(format!("{:#}", compare(&a, &other).unwrap_err()).contains("no episode"));
        // Same scene and id, another target: not the same episode.
        let mut mixed = b.clone();
        mixed[0].category = "toilet".into();
        assert!(format!("{:#}", compare(&a, &mixed).unwrap_err()).contains("differs between the files"));
        // The chart of a small comparison keeps its legend: both swatches are drawn.
        let img = compare(&a, &b).unwrap().plot();
        let px = |x: usize, y: usize| img.data[y * img.width as usize + x];
        assert_eq!(px(PLOT_LEFT + 15, 15), GREY);
        let bx = PLOT_LEFT + 48 + text_size("A prior", 2).0;
        assert_eq!(px(bx + 5, 15), BLUE);
    }
}
