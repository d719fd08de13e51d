//! FPV fidelity (`gsnav eval --fpv-fidelity`): every frontier FPV the planner was shown,
//! rendered again from the map at its virtual viewpoint, against the simulator's own render from
//! the same pose and intrinsics. It says how much of what the planner sees is the house: with
//! the backend off the map only inserts, with it on (`[navigator.mapping] iterations`) it is
//! optimised under L_g.

use anyhow::Result;
use gsnav_core::navigator::{EventSink, NavEvent, Navigator};
use gsnav_renderer::{Camera, Image, Intrinsics, PinholeCamera, RenderOptions, render};
use gsnav_sim::SensorConfig;
use gsnav_sim::raster::Rasteriser;
use gsnav_sim::scene::Scene;
use nalgebra::Isometry3;
use std::cell::RefCell;
use std::sync::Arc;

/// Opacity above which a pixel counts as covered by the map.
pub const COVERED_OPACITY: f32 = 0.9;

/// PSNR of one FPV against the simulator (dB; colours in [0, 1]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewFidelity {
    pub step: u32,
    /// Over every pixel (an unobserved pixel renders black and counts as an error).
    pub psnr_db: f64,
    /// Over the pixels the map covers (opacity > [`COVERED_OPACITY`]), colour divided by
    /// opacity; `None` when it covers none.
    pub covered_psnr_db: Option<f64>,
    /// The share of pixels covered.
    pub covered_share: f64,
}

/// An episode's FPV fidelity: means over its views and the mean PSNR per planning step.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FidelitySummary {
    pub views: usize,
    pub psnr_db_mean: f64,
    pub covered_psnr_db_mean: Option<f64>,
    pub covered_share_mean: f64,
    /// (planning step, mean PSNR over its views in dB).
    pub psnr_db_by_step: Vec<(u32, f64)>,
}

/// PSNR (dB) of a mean squared error over colours in [0, 1] (100 dB for a perfect match).
#[must_use]
pub fn psnr_db(mse: f64) -> f64 {
    if mse <= 1e-10 { 100.0 } else { -10.0 * mse.log10() }
}

/// Compares a map render (`colour`, `opacity`) with the simulator's frame `truth`.
#[must_use]
pub fn compare(step: u32, colour: &[[f32; 3]], opacity: &[f32], truth: &Image<[u8; 3]>) -> ViewFidelity {
    let (mut all, mut covered, mut n_covered) = (0.0f64, 0.0f64, 0usize);
    for ((c, a), t) in colour.iter().zip(opacity).zip(&truth.data) {
        let t = t.map(|v| f64::from(v) / 255.0);
        all += (0..3).map(|k| (f64::from(c[k]).clamp(0.0, 1.0) - t[k]).powi(2)).sum::<f64>();
        if *a > COVERED_OPACITY {
            n_covered += 1;
            covered += (0..3).map(|k| (f64::from(c[k] / a).clamp(0.0, 1.0) - t[k]).powi(2)).sum::<f64>();
        }
    }
    let n = truth.data.len().max(1);
    ViewFidelity {
        step,
        psnr_db: psnr_db(all / (3 * n) as f64),
        covered_psnr_db: (n_covered > 0).then(|| psnr_db(covered / (3 * n_covered) as f64)),
        covered_share: n_covered as f64 / n as f64,
    }
}

/// The viewpoints of the FPVs offered at each planning step, as the events give them.
#[derive(Debug, Default)]
pub struct PendingViews(RefCell<Vec<(u32, Isometry3<f32>)>>);

impl EventSink for &PendingViews {
    fn emit(&mut self, e: &NavEvent) {
        if let NavEvent::FrontierViews { step, views } = e {
            self.0.borrow_mut().extend(views.iter().filter_map(|v| v.viewpoint.as_ref().map(|vp| (*step, vp.world_from_camera))));
        }
    }
}

/// Renders the simulator's ground truth for the pending views after each navigator step.
pub struct FidelityMeter {
    scene: Arc<Scene>,
    rasteriser: Rasteriser,
    sensor: SensorConfig,
    pub views: Vec<ViewFidelity>,
}

impl std::fmt::Debug for FidelityMeter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FidelityMeter").field("scene", &self.scene.name).field("views", &self.views.len()).finish_non_exhaustive()
    }
}

impl FidelityMeter {
    #[must_use]
    pub fn new(scene: Arc<Scene>, sensor: SensorConfig) -> Self {
        let rasteriser = Rasteriser::new(&scene);
        Self { scene, rasteriser, sensor, views: Vec::new() }
    }

    /// Measures the views `pending` holds on the navigator's map as it is after the step that
    /// offered them (the map they were rendered from).
    pub fn measure(&mut self, nav: &Navigator, pending: &PendingViews) -> Result<()> {
        let c = &nav.config;
        let k = Intrinsics::from_hfov(c.fpv_width, c.fpv_height, c.fpv_hfov_deg.to_radians());
        for (step, pose) in pending.0.borrow_mut().drain(..) {
            let camera = PinholeCamera { world_from_camera: pose, intrinsics: k };
            let map = render(&nav.map.gaussians, &Camera::Pinhole(camera), &RenderOptions::default())?;
            let truth = self.rasteriser.render(&self.scene, &camera, &self.sensor)?;
            self.views.push(compare(step, &map.colour, &map.opacity, &truth.rgb));
        }
        Ok(())
    }

    /// The episode's summary (`None` without views).
    #[must_use]
    pub fn summary(&self) -> Option<FidelitySummary> {
        let v = &self.views;
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let covered: Vec<f64> = v.iter().filter_map(|x| x.covered_psnr_db).collect();
        let mut by_step: Vec<(u32, f64)> = Vec::new();
        for x in v {
            match by_step.last_mut() {
                Some((s, _)) if *s == x.step => {}
                _ => by_step.push((x.step, 0.0)),
            }
        }
        for (s, mean) in &mut by_step {
            let of_step: Vec<f64> = v.iter().filter(|x| x.step == *s).map(|x| x.psnr_db).collect();
            *mean = of_step.iter().sum::<f64>() / of_step.len() as f64;
        }
        Some(FidelitySummary {
            views: v.len(),
            psnr_db_mean: v.iter().map(|x| x.psnr_db).sum::<f64>() / n,
            covered_psnr_db_mean: (!covered.is_empty()).then(|| covered.iter().sum::<f64>() / covered.len() as f64),
            covered_share_mean: v.iter().map(|x| x.covered_share).sum::<f64>() / n,
            psnr_db_by_step: by_step,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        nav: crate::episode::NavArgs,
    }

    /// On house 1's chair episode: the simulator's render from the agent's own camera is its
    /// observation pixel for pixel (the pose and intrinsics convention the meter relies on), and
    /// the map's FPVs match the simulator's from the same viewpoints far better where the map
    /// covers them than over the whole view.
    #[test]
    fn fpvs_are_measured_against_the_simulator_from_their_viewpoints() {
        let cli = Cli::parse_from(["t"]);
        let (config, agent) = cli.nav.navigator_config().unwrap();
        let (mut env, goals, episode, categories) = crate::episode::house_1_chair(agent);
        let obs = env.reset_to(episode.start_state()).unwrap();
        let meter_sensor = env.sensor_cfg;
        let own = Rasteriser::new(&env.scene)
            .render(&env.scene, &PinholeCamera { world_from_camera: obs.world_from_camera, intrinsics: obs.intrinsics }, &meter_sensor)
            .unwrap();
        assert_eq!(own.rgb.data, obs.rgb.data);
        let nav = cli.nav.navigator(config, "chair", 0, &categories, None).unwrap();
        let pending = PendingViews::default();
        let mut sink = &pending;
        let mut meter = FidelityMeter::new(env.scene.clone(), meter_sensor);
        crate::episode::run_episode(&mut env, &goals, &episode, nav, 80, false, &mut sink, |nav, _| meter.measure(nav, &pending).unwrap()).unwrap();
        let s = meter.summary().expect("FPVs were offered");
        assert!(s.views >= 2 && !s.psnr_db_by_step.is_empty(), "{s:?}");
        let covered = s.covered_psnr_db_mean.unwrap();
        assert!(covered > s.psnr_db_mean + 3.0 && covered > 15.0, "{s:?}");
        assert!(s.covered_share_mean > 0.1 && s.covered_share_mean < 1.0, "{s:?}");
    }

    /// Active perception executes its pitch steps (the paper's look up / look down): looks
    /// come in pairs that bring the camera back level.
    #[test]
    fn active_perception_looks_up_or_down_and_back_to_level() {
        let cli = Cli::parse_from(["t"]);
        let (config, agent) = cli.nav.navigator_config().unwrap();
        assert!(config.active.execute_pitch, "the paper's default");
        let scene = Arc::new(gsnav_sim::house::generate_sized_house(1, gsnav_sim::house::HouseSize::Hm3d).unwrap());
        let ecfg = gsnav_sim::episodes::EpisodeConfig { categories: vec!["tv_monitor".into()], ..gsnav_sim::episodes::EpisodeConfig::hm3d() };
        let categories: std::collections::HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
        let looks = |execute_pitch: bool| {
            let mut env = gsnav_sim::Env::new(scene.clone(), agent, SensorConfig::default()).unwrap();
            let goals = gsnav_sim::episodes::SceneGoals::compute(&env, &ecfg);
            let episode = gsnav_sim::episodes::sample_episodes(&env, &goals, 1, 0, &ecfg).remove(0);
            let mut c = config.clone();
            c.active.execute_pitch = execute_pitch;
            c.map_size_m = 48.0;
            let nav = cli.nav.navigator(c, "tv_monitor", 0, &categories, None).unwrap();
            let run = crate::episode::run_episode(&mut env, &goals, &episode, nav, 200, false, &mut gsnav_core::navigator::NullSink, |_, _| {}).unwrap();
            let a = &run.log.actions;
            (a.matches('U').count(), a.matches('D').count(), run.final_observation.agent.tilt_rad)
        };
        let (up, down, tilt) = looks(true);
        assert!(up + down > 0, "no look up or down in 200 steps");
        assert_eq!(up, down, "every look is undone");
        assert!(tilt.abs() < 1e-4, "the episode ends level, not at {tilt} rad");
    }

    #[test]
    fn psnr_follows_its_definition() {
        // One pixel off by 0.1 in every channel of four: MSE 0.0025, PSNR 26.02 dB.
        let truth = Image { width: 2, height: 2, data: vec![[0, 0, 0], [255, 255, 255], [51, 51, 51], [102, 102, 102]] };
        let colour = vec![[0.1, 0.1, 0.1], [1.0, 1.0, 1.0], [0.2, 0.2, 0.2], [0.4, 0.4, 0.4]];
        let v = compare(3, &colour, &[1.0; 4], &truth);
        assert!((v.psnr_db - 10.0 * (1.0 / 0.0025f64).log10()).abs() < 1e-3, "{v:?}");
        assert_eq!(v.covered_share, 1.0);
        // Uncovered pixels count in the full PSNR only.
        let v = compare(3, &[[0.0; 3], [1.0; 3], [0.2; 3], [0.4; 3]], &[0.0, 1.0, 1.0, 1.0], &truth);
        assert_eq!(v.psnr_db, 100.0);
        assert_eq!(v.covered_share, 0.75);
        assert!(compare(0, &[[0.0; 3]], &[0.0], &Image { width: 1, height: 1, data: vec![[0, 0, 0]] }).covered_psnr_db.is_none());
    }
}
