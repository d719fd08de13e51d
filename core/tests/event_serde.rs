//! Every navigator event round-trips through serde (JSON, as the recordings' gsnav channels
//! carry them): property-style over random values for every variant, and over every event of a
//! real episode (images, panoramas, views and memory snapshots included).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::action::Action;
use gsnav_core::active::{ActivePerception, ViewAdjustment};
use gsnav_core::detect::{Detection, ErrorModel, SemanticDetector};
use gsnav_core::mapping::{InsertReport, MapDelta};
use gsnav_core::navigator::seam::{OfferedFrontier, PlanningSettings, PromptText};
use gsnav_core::navigator::{
    ActionCause, FpvRender, FrontierGroup, FrontierGrouping, FrontierView, Goal, NavEvent, NavMemory, Navigator, NavigatorConfig, PlanningInputs, Rejection,
    StepMetrics, VersionedEvent,
};
use gsnav_core::observation::Observation;
use gsnav_core::policy::parse::{ParseMethod, VerifierAction, VerifierAnswer};
use gsnav_core::policy::{FrontierFacts, FrontierObservation, PlannerAnswer};
use gsnav_core::sighting::Sighting;
use gsnav_core::verify::{Verification, VerifyStep, VerifyView};
use gsnav_core::viewpoint::{InitialViewpoint, ViewIteration, ViewLosses, ViewpointResult};
use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::image::Image;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.u64() % n.max(1)
    }
    fn u32(&mut self) -> u32 {
        self.u64() as u32
    }
    fn usize(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }
    fn bool(&mut self) -> bool {
        self.u64() & 1 == 1
    }
    /// Any finite f32 (random bits, exponents of every size), NaN and infinities excluded.
    fn f32(&mut self) -> f32 {
        loop {
            let v = f32::from_bits(self.u32());
            if v.is_finite() {
                return v;
            }
        }
    }
    fn f64(&mut self) -> f64 {
        loop {
            let v = f64::from_bits(self.u64());
            if v.is_finite() {
                return v;
            }
        }
    }
    fn unit(&mut self) -> f32 {
        (self.u32() >> 8) as f32 / (1u32 << 24) as f32
    }
    fn string(&mut self) -> String {
        let alphabet = ["chair", "bed", " ", "é", "\"", "\\", "\n", "{", "🪑", "tv_monitor", "0"];
        (0..self.usize(6)).map(|_| alphabet[self.usize(alphabet.len())]).collect()
    }
    fn opt<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> Option<T> {
        if self.bool() { Some(f(self)) } else { None }
    }
    fn vec<T>(&mut self, max: usize, mut f: impl FnMut(&mut Self) -> T) -> Vec<T> {
        (0..self.usize(max + 1)).map(|_| f(self)).collect()
    }
    fn xz(&mut self) -> [f64; 2] {
        [self.f64(), self.f64()]
    }
    fn pose(&mut self) -> Isometry3<f32> {
        let q = UnitQuaternion::from_euler_angles(self.unit() * 6.0, self.unit() * 6.0, self.unit() * 6.0);
        Isometry3::from_parts(Translation3::new(self.f32(), self.f32(), self.f32()), q)
    }
    fn intrinsics(&mut self) -> Intrinsics {
        Intrinsics { fx: self.f32(), fy: self.f32(), cx: self.f32(), cy: self.f32(), width: self.u32(), height: self.u32() }
    }
    fn image<T>(&mut self, mut f: impl FnMut(&mut Self) -> T) -> Image<T> {
        let (w, h) = (1 + self.below(5) as u32, 1 + self.below(4) as u32);
        Image { width: w, height: h, data: (0..w * h).map(|_| f(self)).collect() }
    }
    fn cells(&mut self) -> Vec<(usize, usize)> {
        self.vec(5, |r| (r.usize(1000), r.usize(1000)))
    }
}

fn detection(r: &mut Rng) -> Detection {
    Detection { category: r.string(), score: r.f32(), bbox: [r.u32(), r.u32(), r.u32(), r.u32()], pixels: r.u32(), instance_id: r.opt(Rng::u32) }
}

fn sighting(r: &mut Rng) -> Sighting {
    Sighting {
        step: r.u32(),
        category: r.string(),
        instance: r.opt(Rng::u32),
        origin_xz_m: r.xz(),
        direction_xz: r.xz(),
        min_range_m: r.f64(),
        pixels: r.u32(),
        followed: r.bool(),
    }
}

fn facts(r: &mut Rng) -> FrontierFacts {
    FrontierFacts {
        frontier_id: r.usize(50),
        xz_m: r.xz(),
        path_length_m: r.f32(),
        unobserved_share: r.f32(),
        categories_seen: r.vec(3, |r| (r.string(), r.f32())),
        categories_near: r.vec(3, |r| (r.string(), r.f32())),
        unknown_area_m2: r.f32(),
        target_sightings: r.u32(),
        categories_beyond: r.vec(3, |r| (r.string(), r.u32())),
        turn_deg: r.f32(),
        from_explored_goal_m: r.opt(Rng::f32),
    }
}

fn losses(r: &mut Rng) -> ViewLosses {
    ViewLosses { opacity: r.f32(), visibility: r.f32(), alignment: r.f32(), trajectory: r.f32(), total: r.f32(), visible_share: r.f32() }
}

fn viewpoint(r: &mut Rng) -> ViewpointResult {
    ViewpointResult {
        initial: r.opt(|r| InitialViewpoint { index: r.usize(100), curvature: r.f32(), closeness: r.f32(), score: r.f32(), world_from_camera: r.pose() }),
        iterations: r.vec(3, |r| ViewIteration { world_from_camera: r.pose(), losses: losses(r), fpv: r.opt(|r| r.vec(4, |r| [r.f32(), r.f32(), r.f32()])) }),
        world_from_camera: r.pose(),
    }
}

fn frontier_view(r: &mut Rng) -> FrontierView {
    FrontierView {
        frontier_id: r.usize(50),
        xz_m: r.xz(),
        trajectory_cells: r.cells(),
        path_length_m: r.f32(),
        viewpoint: r.opt(viewpoint),
        gaze_px: r.opt(|r| (r.f32(), r.f32())),
        fpv: r.opt(|r| r.image(|r| [r.u32() as u8, r.u32() as u8, r.u32() as u8])),
        render: r.opt(|r| FpvRender { width: r.u32(), height: r.u32(), colour: r.vec(4, |r| [r.f32(), r.f32(), r.f32()]), opacity: r.vec(4, Rng::f32) }),
        facts: facts(r),
    }
}

fn answer(r: &mut Rng) -> PlannerAnswer {
    PlannerAnswer {
        per_frontier: r.vec(3, |r| FrontierObservation { frontier_id: r.usize(50), description: r.string(), score: r.opt(Rng::f32) }),
        reasoning: r.string(),
        chosen_frontier: r.opt(|r| r.usize(50)),
        confidence: r.opt(Rng::f32),
        raw_text: r.string(),
        planner: r.string(),
        usage: None,
    }
}

fn verification(r: &mut Rng) -> Verification {
    let actions = [
        VerifierAction::Forward,
        VerifierAction::Backward,
        VerifierAction::TurnLeft,
        VerifierAction::TurnRight,
        VerifierAction::Confirm,
        VerifierAction::Leave,
    ];
    let methods = [ParseMethod::Json, ParseMethod::BalancedObject, ParseMethod::Pattern, ParseMethod::Fallback, ParseMethod::Offline];
    Verification {
        steps: r.vec(3, |r| VerifyStep {
            view: VerifyView {
                world_from_camera: r.pose(),
                width: r.u32(),
                height: r.u32(),
                colour: r.vec(4, |r| [r.f32(), r.f32(), r.f32()]),
                opacity: r.vec(4, Rng::f32),
                semantic: r.opt(|r| r.vec(4, Rng::u32)),
                candidate_px: r.opt(|r| (r.f32(), r.f32())),
            },
            answer: VerifierAnswer {
                action: actions[r.usize(actions.len())],
                reasoning: r.string(),
                confidence: r.opt(Rng::f32),
                method: methods[r.usize(methods.len())],
            },
        }),
        confirmed: r.bool(),
        verifier: r.string(),
    }
}

fn gaussians(r: &mut Rng, labels: bool) -> GaussianSet {
    let n = r.usize(4);
    let mut g = GaussianSet::with_sh_degree(r.below(2) as u32);
    let k = g.coeffs_per_splat();
    g.means = (0..n).map(|_| [r.f32(), r.f32(), r.f32()]).collect();
    g.rotations = (0..n).map(|_| [r.f32(), r.f32(), r.f32(), r.f32()]).collect();
    g.log_scales = (0..n).map(|_| [r.f32(), r.f32(), r.f32()]).collect();
    g.opacity_logits = (0..n).map(|_| r.f32()).collect();
    g.sh = (0..n * k).map(|_| [r.f32(), r.f32(), r.f32()]).collect();
    g.labels = labels.then(|| (0..n).map(|_| r.u32()).collect());
    g
}

fn memory(r: &mut Rng) -> NavMemory {
    let goals = |r: &mut Rng| match r.below(3) {
        0 => Goal::Frontier { id: r.usize(50), xz_m: r.xz() },
        1 => Goal::Target { xz_m: r.xz() },
        _ => Goal::Sighting { xz_m: r.xz() },
    };
    let mut m = NavMemory {
        steps: r.u32(),
        extent: r.opt(|r| gsnav_core::exploration::MapExtent { origin_xz_m: r.xz(), width_cells: r.usize(10_000), height_cells: r.usize(10_000) }),
        history_xz_m: r.vec(4, Rng::xz),
        goal: r.opt(goals),
        pending: r.vec(3, |r| [Action::TurnLeft, Action::TurnRight, Action::Forward][r.usize(3)]).into(),
        planned_at_step: r.u32(),
        need_look_around: r.bool(),
        failed_frontiers: r.vec(3, Rng::xz),
        explored_goal_xz_m: r.opt(Rng::xz),
        failed_targets: r.vec(3, Rng::xz),
        target_centre_xz_m: r.opt(Rng::xz),
        target_instance: r.opt(Rng::u32),
        target_refined_at_xz_m: r.opt(Rng::xz),
        target_retries: r.u32(),
        rejected: r.vec(3, |r| Rejection { instance: r.opt(Rng::u32), centre_xz_m: r.xz(), pixels: r.u32() }),
        stalled_steps: r.u32(),
        // Infinite before the first step toward a goal, which JSON numbers cannot hold.
        best_goal_distance_m: [f64::INFINITY, f64::NEG_INFINITY, r.f64()][r.usize(3)],
        idle_turns: r.u32(),
        detector_failures_in_a_row: r.u32(),
        ..NavMemory::default()
    };
    m.sightings.sightings = r.vec(2, sighting);
    m.context_sightings.sightings = r.vec(2, sighting);
    m
}

fn inputs(r: &mut Rng) -> PlanningInputs {
    let defaults = NavigatorConfig::default();
    let mut settings = PlanningSettings {
        fpv_width: r.u32(),
        fpv_height: r.u32(),
        fpv_hfov_deg: r.f32(),
        viewpoint: defaults.viewpoint,
        annotation: defaults.annotation,
        exploration: defaults.exploration,
        unobserved_tau: r.f32(),
        gaze_sigma_share: r.f32(),
        context_radius_m: r.f32(),
        planner_prompt: r.opt(|r| PromptText { name: r.string(), text: r.string() }),
        detector_notes: r.opt(Rng::string),
    };
    settings.viewpoint.lambda_vis = r.f32();
    settings.annotation.gaze_point = r.bool();
    settings.annotation.unobserved_colour = r.opt(|r| [r.u32() as u8, 0, 255]);
    settings.exploration.cell_size_m = r.f64();
    PlanningInputs {
        step: r.u32(),
        target: r.string(),
        world_from_camera: r.pose(),
        feet_y_m: r.f32(),
        extent: gsnav_core::exploration::MapExtent { origin_xz_m: r.xz(), width_cells: r.usize(10_000), height_cells: r.usize(10_000) },
        history_xz_m: r.vec(4, Rng::xz),
        frontiers: r.vec(3, |r| OfferedFrontier {
            frontier_id: r.usize(50),
            xz_m: r.xz(),
            trajectory_cells: r.cells(),
            fact_points_xz_m: r.vec(3, Rng::xz),
            map_facts: facts(r),
            gaze_xz_m: r.opt(Rng::xz),
            viewpoint: None,
        }),
        open_sightings: r.vec(2, sighting),
        context_sightings: r.vec(2, sighting),
        explored_goal_xz_m: r.opt(Rng::xz),
        instance_categories: (0..r.usize(4)).map(|_| (r.u32(), r.string())).collect(),
        settings,
    }
}

/// One random event of variant `kind` (0..NUM_VARIANTS).
fn event(r: &mut Rng, kind: usize) -> NavEvent {
    let step = r.u32();
    match kind {
        0 => NavEvent::Observed {
            step,
            world_from_camera: r.pose(),
            intrinsics: r.intrinsics(),
            observation: r.opt(|r| {
                Box::new(Observation {
                    rgb: r.image(|r| [r.u32() as u8; 3]),
                    depth_m: r.image(Rng::f32),
                    semantic: r.opt(|r| r.image(Rng::u32)),
                    intrinsics: r.intrinsics(),
                    world_from_camera: r.pose(),
                })
            }),
        },
        1 => {
            let labels = r.bool();
            let delta = MapDelta {
                base_len: r.usize(1000),
                appended: gaussians(r, labels),
                changed_indices: r.vec(3, Rng::u32),
                changed: gaussians(r, false),
                pruned: r.vec(3, Rng::u32),
            };
            NavEvent::MapUpdated {
                step,
                report: InsertReport {
                    added: r.usize(1000),
                    pruned: r.usize(1000),
                    iterations: r.u32(),
                    loss_before: r.opt(Rng::f64),
                    loss_after: r.opt(Rng::f64),
                    duration_ms: r.f64(),
                },
                splats: r.usize(1 << 20),
                delta: Box::new(delta),
            }
        }
        2 => NavEvent::Detections { step, detections: r.vec(3, detection) },
        3 => NavEvent::DetectorFailed { step, error: r.string() },
        4 => NavEvent::Panorama {
            step,
            perception: Box::new(ActivePerception {
                opacity: r.vec(6, Rng::f32),
                width: r.u32(),
                height: r.u32(),
                cluster_of_pixel: r.vec(6, |r| r.u32() as i32),
                unobserved_fraction: r.f32(),
                cluster_sizes: r.vec(3, |r| r.usize(100)),
                target_deg: r.opt(|r| (r.f32(), r.f32())),
                adjustment: r.opt(|r| ViewAdjustment { yaw_steps: r.u32() as i32, pitch_steps: r.u32() as i32 }),
            }),
        },
        5 => NavEvent::ActivePerception { step, yaw_steps: r.u32() as i32, pitch_steps: r.u32() as i32, unobserved_share: r.f32() },
        6 => NavEvent::Frontiers {
            step,
            grouping: [FrontierGrouping::Clusters, FrontierGrouping::Pieces, FrontierGrouping::Points][r.usize(3)],
            points_xz_m: r.vec(4, Rng::xz),
            groups: r.vec(3, |r| FrontierGroup { frontier_id: r.opt(|r| r.usize(50)), representative_xz_m: r.xz(), points_xz_m: r.vec(3, Rng::xz) }),
        },
        7 => NavEvent::MemorySnapshot { step, memory: Box::new(memory(r)) },
        8 => NavEvent::PlanningInputs { step, inputs: Box::new(inputs(r)) },
        9 => NavEvent::FrontierViews { step, views: r.vec(3, frontier_view) },
        10 => NavEvent::ViewpointFailed { step, frontier_id: r.usize(50), error: r.string() },
        11 => NavEvent::Composite { step, image: r.image(|r| [r.u32() as u8, 1, 2]), prompt: r.string() },
        12 => NavEvent::Planned { step, frontiers: r.vec(3, |r| (r.usize(50), r.xz())), answer: answer(r) },
        13 => NavEvent::PlannerFailed { step, error: r.string() },
        14 => NavEvent::Detected { step, category: r.string(), pixels: r.u32(), xz_m: r.xz() },
        15 => NavEvent::Verified { step, detection: detection(r), centre_m: [r.f32(), r.f32(), r.f32()], verification: verification(r) },
        16 => NavEvent::NoFrontiers { step },
        17 => NavEvent::FrontierExplored { step, xz_m: r.xz() },
        18 => NavEvent::TargetRetried { step, xz_m: r.xz() },
        19 => NavEvent::Replanned { step, xz_m: r.xz() },
        20 => NavEvent::Unreachable { step, frontiers: r.usize(50) },
        21 => NavEvent::Sighted { step, sighting: sighting(r), replanned: r.bool(), approach_xz_m: r.opt(Rng::xz) },
        22 => {
            let causes = [ActionCause::LookAround, ActionCause::Frontier, ActionCause::Target, ActionCause::Sighting, ActionCause::NoGoal, ActionCause::NoWay];
            let actions = [Action::Stop, Action::Forward, Action::TurnLeft, Action::TurnRight, Action::LookUp, Action::LookDown];
            NavEvent::Acted { step, action: actions[r.usize(6)], cause: causes[r.usize(6)] }
        }
        23 => NavEvent::ContextSighted { step, sighting: sighting(r) },
        _ => NavEvent::Metrics {
            step,
            metrics: StepMetrics { distance_to_goal_m: r.opt(Rng::f32), path_length_m: r.f32(), target_in_view: r.bool(), navigator_ms: r.f64() },
        },
    }
}

const NUM_VARIANTS: usize = 25;

/// The serialised value of `e`, read back and serialised again: the same event and the same text.
fn assert_round_trips(e: &NavEvent) {
    let text = serde_json::to_string(&VersionedEvent::new(e.clone())).unwrap();
    let back: VersionedEvent = serde_json::from_str(&text).unwrap_or_else(|err| panic!("{err}: {text}"));
    assert_eq!(back.schema, gsnav_core::navigator::EVENT_SCHEMA_VERSION);
    // NaN-free values: equality is exact (floats compared by value; -0.0 keeps its sign in JSON).
    assert_eq!(&back.event, e, "{text}");
    assert_eq!(serde_json::to_string(&back).unwrap(), text);
}

#[test]
fn every_event_variant_round_trips_through_serde() {
    let mut r = Rng(0x005E_ED0F_6A5A_u64);
    let mut seen = [0usize; NUM_VARIANTS];
    for i in 0..NUM_VARIANTS * 40 {
        let kind = i % NUM_VARIANTS;
        let e = event(&mut r, kind);
        assert_round_trips(&e);
        seen[kind] += 1;
    }
    assert!(seen.iter().all(|n| *n == 40));
    // The generator covers every variant: a variant added to NavEvent without a case here
    // lands in the last arm (Metrics) and this count differs.
    let names: std::collections::BTreeSet<String> =
        (0..NUM_VARIANTS).map(|k| format!("{:?}", event(&mut r, k)).split([' ', '{', '(']).next().unwrap().to_string()).collect();
    assert_eq!(names.len(), NUM_VARIANTS, "{names:?}");
}

/// Every event of a real episode (observations and panoramas kept, images on) round-trips.
#[test]
fn every_event_of_a_real_episode_round_trips() {
    let mut ep = common::house_episode(1, "chair", 96, 72);
    let mut nav = Navigator::new(
        NavigatorConfig::default(),
        "chair",
        Box::new(gsnav_core::policy::baselines::PriorPlanner::default()),
        Box::new(SemanticDetector::new(ep.categories.clone(), ErrorModel::default())),
        ep.categories.clone(),
    )
    .unwrap()
    .keeping_observations(true);
    let mut events = Vec::new();
    common::run_to_stop(&mut nav, &mut ep, 40, &mut events);
    let kinds: std::collections::BTreeSet<String> = events.iter().map(|e| format!("{e:?}").split([' ', '{', '(']).next().unwrap().to_string()).collect();
    for must in ["Observed", "MapUpdated", "Panorama", "MemorySnapshot", "PlanningInputs", "FrontierViews", "Composite", "Planned", "Acted"] {
        assert!(kinds.contains(must), "the episode emits {must}: {kinds:?}");
    }
    for e in &events {
        assert_round_trips(e);
    }
}
