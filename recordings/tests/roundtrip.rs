//! Recordings against the navigator: every event of an episode reads back equal to what the
//! navigator emitted, the map at every step equals the navigator's, and a file cut anywhere or
//! with flipped bytes never panics the reader and yields its complete prefix.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Setup, record, record_with};
use gsnav_core::navigator::NavEvent;
use gsnav_recordings::{ImageMode, Recording};
use gsnav_renderer::GaussianSet;

fn same_bits(a: &GaussianSet, b: &GaussianSet) -> bool {
    let bits = |g: &GaussianSet| -> Vec<u32> {
        g.means
            .iter()
            .flatten()
            .chain(g.rotations.iter().flatten())
            .chain(g.log_scales.iter().flatten())
            .chain(&g.opacity_logits)
            .chain(g.sh.iter().flatten())
            .map(|v| v.to_bits())
            .collect()
    };
    a.len() == b.len() && bits(a) == bits(b) && a.labels == b.labels
}

/// The recording read back: every event equal to the navigator's, the map at every step bit
/// for bit the navigator's, the index's planning steps those of the events.
fn check(label: &str, bytes: &[u8], events: &[NavEvent], maps: &[GaussianSet], keyframe_every: u32) {
    let rec = Recording::from_bytes(bytes, "memory").unwrap();
    assert!(rec.cut.is_none(), "{label}: {:?}", rec.cut);
    let read = rec.events().unwrap();
    assert_eq!(read.len(), events.len(), "{label}");
    assert!(read == events, "{label}: the events read back differ");
    assert_eq!(rec.last_step() as usize, maps.len(), "{label}");
    for (i, map) in maps.iter().enumerate() {
        let step = i as u32 + 1;
        assert!(same_bits(&rec.map_at(step).unwrap(), map), "{label} step {step}: map_at differs from the navigator's map");
        let at = rec.events_at(step).unwrap();
        assert!(at.iter().all(|e| e.step() == step) && !at.is_empty(), "{label} step {step}");
    }
    let planned: Vec<u32> = events.iter().filter(|e| matches!(e, NavEvent::Planned { .. })).map(NavEvent::step).collect();
    assert!(!planned.is_empty(), "{label}: no planning step");
    assert_eq!(rec.planning_steps(), planned, "{label}");
    let info = rec.info().unwrap();
    assert_eq!(
        (info.steps as usize, info.final_splats, info.keyframes),
        (maps.len(), maps.last().unwrap().len(), maps.len() / keyframe_every as usize),
        "{label}"
    );
    eprintln!("{label}: {} steps, {} events, {} bytes ({} per step)", maps.len(), events.len(), bytes.len(), bytes.len() / maps.len());
}

#[test]
fn every_event_reads_back_and_the_map_at_every_step_is_the_navigators() {
    for (house, category, keyframe_every) in [(1, "chair", 7), (3, "bed", 50)] {
        let (bytes, events, maps) = record(house, category, 80, keyframe_every, ImageMode::All);
        assert!(events.iter().any(|e| matches!(e, NavEvent::Observed { observation: Some(_), .. })));
        check(&format!("house {house}"), &bytes, &events, &maps, keyframe_every);
    }
}

/// The `paper` configuration (`configs/paper.toml`, the paper's agent) and a large house.
#[test]
fn the_paper_config_and_a_large_house_read_back() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/paper.toml")).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    let config: gsnav_core::navigator::NavigatorConfig = table["navigator"].clone().try_into().unwrap();
    let paper = Setup { agent: gsnav_sim::AgentConfig::paper(), config, ..Setup::default() };
    let (bytes, events, maps) = record_with(paper, 2, "bed", 60, 20, ImageMode::Rgb);
    check("paper config", &bytes, &strip_observations(&events), &maps, 20);
    let large = Setup { house: gsnav_sim::house::HouseSize::Large.config(), ..Setup::default() };
    let (bytes, events, maps) = record_with(large, 7, "toilet", 60, 25, ImageMode::None);
    check("large house", &bytes, &strip_observations(&events), &maps, 25);
}

/// A VLM planner against a loopback OpenAI-compatible mock (`scripts/mock_vlm.py`): the
/// answers, with their per-frontier descriptions and reasoning, read back exactly.
#[test]
fn a_vlm_planners_episode_reads_back() {
    let Some(mock) = common::MockVlm::start() else { return };
    let mut vlm = gsnav_core::policy::vlm::VlmPreset::Vllm.config();
    vlm.base_url = format!("http://127.0.0.1:{}/v1", mock.port);
    vlm.model = "mock".into();
    vlm.api_key_env = None;
    vlm.api_key_required = false;
    let planner = gsnav_core::policy::vlm::VlmPlanner::from_env(vlm).unwrap();
    let setup = Setup { planner: Some(Box::new(planner)), ..Setup::default() };
    let (bytes, events, maps) = record_with(setup, 2, "bed", 40, 10, ImageMode::Rgb);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, NavEvent::Planned { answer, .. } if answer.reasoning.contains("unexplored region") && !answer.per_frontier.is_empty())),
        "the mock's answers were used"
    );
    check("VLM mock", &bytes, &strip_observations(&events), &maps, 10);
}

fn strip_observations(events: &[NavEvent]) -> Vec<NavEvent> {
    events
        .iter()
        .map(|e| match e {
            NavEvent::Observed { step, world_from_camera, intrinsics, .. } => {
                NavEvent::Observed { step: *step, world_from_camera: *world_from_camera, intrinsics: *intrinsics, observation: None }
            }
            e => e.clone(),
        })
        .collect()
}

/// With `--record-images rgb` the observation leaves `Observed` (its RGB is on `/camera/rgb`);
/// with `none` no camera image is written.
#[test]
fn image_modes_keep_what_they_say() {
    for mode in [ImageMode::Rgb, ImageMode::None] {
        let (bytes, events, _) = record(1, "chair", 12, 50, mode);
        let rec = Recording::from_bytes(&bytes, "memory").unwrap();
        let stripped = strip_observations(&events);
        assert!(rec.events().unwrap() == stripped, "{mode:?}");
        let rgb = rec.channel_stats().unwrap().get("/camera/rgb").map_or(0, |c| c.0);
        assert_eq!(rgb, if mode == ImageMode::Rgb { 12 } else { 0 }, "{mode:?}");
    }
}

/// A file cut at any of 200 offsets or with random bytes flipped: the reader never panics, and
/// a cut file yields the events of its complete chunks (a prefix of what was written), saying
/// that it was cut.
#[test]
fn a_cut_or_damaged_file_yields_its_complete_prefix() {
    let (bytes, events, _) = record(1, "chair", 40, 10, ImageMode::Rgb);
    let mut state = 0x9E37_79B9_7F4A_7C15_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let stripped = strip_observations(&events);
    let mut prefixes = 0;
    for _ in 0..200 {
        let cut = (next() % bytes.len() as u64) as usize;
        match Recording::from_bytes(&bytes[..cut], "cut") {
            Ok(rec) => {
                assert!(rec.cut.is_some(), "a file cut at {cut} of {} says so", bytes.len());
                let read = rec.events().unwrap();
                assert!(read.len() <= events.len() && read[..] == stripped[..read.len()], "cut at {cut}: not a prefix");
                prefixes += usize::from(!read.is_empty());
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
    assert!(prefixes > 100, "{prefixes} cuts gave a non-empty prefix");
    let flips: usize = std::env::var("GSNAV_FLIPS").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    for _ in 0..flips {
        let mut damaged = bytes.clone();
        for _ in 0..=(next() % 8) {
            let i = (next() % damaged.len() as u64) as usize;
            damaged[i] ^= 1 << (next() % 8);
        }
        // Any outcome but a panic: an error, a prefix, or (a flip in padding) the whole.
        let _ = Recording::from_bytes(&damaged, "damaged").map(|r| (r.info(), r.events(), r.map_at(r.last_step())));
    }
}
