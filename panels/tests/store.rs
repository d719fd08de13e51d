//! The store and the time control over a real recording (the committed samples): the store's
//! timeline agrees with the recording reader's own index of planning and verification steps,
//! and stepping through it visits every step with data.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::navigator::NavEvent;
use gsnav_panels::store::EpisodeStore;
use gsnav_panels::time::{TimeCommand, TimeControl};
use gsnav_recordings::reader::Recording;

#[test]
fn a_recordings_timeline_is_the_readers_index() {
    let samples = concat!(env!("CARGO_MANIFEST_DIR"), "/../recordings/samples");
    for name in ["house1_chair_success", "house4_toilet_noisy"] {
        let rec = Recording::open(std::path::Path::new(&format!("{samples}/{name}.mcap"))).unwrap();
        let events = rec.events().unwrap();
        let n = events.len();
        let store = EpisodeStore::from_events(events);
        assert_eq!(store.len(), n);
        let tl = store.timeline();
        assert_eq!(tl.planning.iter().copied().collect::<Vec<_>>(), rec.planning_steps(), "{name}");
        assert_eq!(tl.verification.iter().copied().collect::<Vec<_>>(), rec.verification_steps(), "{name}");
        assert_eq!(tl.last(), Some(rec.last_step()), "{name}");
        // Stepping forward from the start visits every step with data, then stays at the end.
        let mut t = TimeControl::default();
        let mut seen = vec![];
        for _ in 0..=tl.steps.len() {
            t.apply(tl, 0.0);
            seen.push(t.step());
            t.push(TimeCommand::StepForward);
        }
        seen.dedup();
        assert_eq!(seen, tl.steps.iter().copied().collect::<Vec<_>>(), "{name}");
        // The latest metrics at a step come from it or the nearest step before it with any.
        let last = tl.last().unwrap();
        let metrics = store.latest(last, |e| if let NavEvent::Metrics { step, .. } = e { Some(*step) } else { None });
        assert!(metrics.is_some_and(|s| s <= last), "{name}: {metrics:?}");
    }
}

/// The map cache against the recording reader's own `map_at` (keyframe + deltas): at every
/// tenth step, going forward and back, and when events arrive as a live episode sends them
/// (a step shown before its map delta came).
#[test]
fn the_map_at_a_step_is_the_readers() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../recordings/samples/house1_chair_success.mcap");
    let rec = Recording::open(std::path::Path::new(path)).unwrap();
    let events = rec.events().unwrap();
    let store = EpisodeStore::from_events(events.clone());
    let mut cache = gsnav_panels::map_cache::MapCache::default();
    let last = rec.last_step();
    let mut steps: Vec<u32> = (1..=last).step_by(10).collect();
    steps.extend((1..=last).rev().step_by(7));
    for s in steps {
        let ours = cache.map_at(&store, s).unwrap().unwrap();
        let theirs = rec.map_at(s).unwrap();
        assert_eq!(ours.means, theirs.means, "step {s}");
        assert_eq!(ours.opacity_logits, theirs.opacity_logits, "step {s}");
    }
    // Live: every event appended one at a time, the map asked for after each.
    let mut live = EpisodeStore::default();
    let mut cache = gsnav_panels::map_cache::MapCache::default();
    for e in events {
        let s = e.step();
        live.append(e);
        cache.map_at(&live, s).unwrap();
    }
    let ours = cache.map_at(&live, last).unwrap().unwrap();
    assert_eq!(ours.means, rec.map_at(last).unwrap().means, "the live episode's map");
    assert!(matches!(live.events_at(1).first(), Some(NavEvent::Observed { .. })));
}
