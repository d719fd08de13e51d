//! The sample recordings in `recordings/samples/` (made by `scripts/make_samples.sh`) open with
//! the current reader: complete, with their planning steps, their verification cycles and the
//! map at every step; a recording of another event schema is refused with a clear error.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::navigator::NavEvent;
use gsnav_recordings::Recording;
use std::path::PathBuf;

fn sample(name: &str) -> Recording {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples").join(name);
    Recording::open(&path).unwrap_or_else(|e| panic!("{e}: regenerate the samples with scripts/make_samples.sh"))
}

#[test]
fn the_samples_open_with_the_current_reader() {
    let success = sample("house1_chair_success.mcap");
    let noisy = sample("house4_toilet_noisy.mcap");
    let vlm = sample("house2_bed_vlm_mock.mcap");
    for (rec, target) in [(&success, "chair"), (&noisy, "toilet"), (&vlm, "bed")] {
        assert!(rec.cut.is_none() && rec.meta.target == target, "{:?}", rec.meta);
        assert!(!rec.planning_steps().is_empty());
        for step in 1..=rec.last_step() {
            let splats =
                rec.events_at(step).unwrap().iter().find_map(|e| if let NavEvent::MapUpdated { splats, .. } = e { Some(*splats) } else { None }).unwrap();
            assert_eq!(rec.map_at(step).unwrap().len(), splats, "{target} step {step}");
        }
    }
    assert!(vlm.meta.planner.contains("mock"), "{}", vlm.meta.planner);
    let vlm = vlm.events().unwrap();
    assert!(
        vlm.iter().any(|e| matches!(e, NavEvent::Planned { answer, .. } if !answer.reasoning.is_empty() && !answer.per_frontier.is_empty())),
        "the VLM sample's answers carry reasoning"
    );
    let (success, noisy) = (success.events().unwrap(), noisy.events().unwrap());
    let stopped = |events: &[NavEvent]| events.iter().any(|e| matches!(e, NavEvent::Acted { action: gsnav_core::Action::Stop, .. }));
    assert!(stopped(&success) && success.iter().any(|e| matches!(e, NavEvent::Verified { verification, .. } if verification.confirmed)));
    assert!(
        noisy.iter().any(|e| matches!(e, NavEvent::Verified { verification, .. } if !verification.confirmed)),
        "the noisy sample holds a rejected re-verification"
    );
}

/// A recording whose description names another event schema: refused, naming both versions.
#[test]
fn a_recording_of_another_schema_is_refused() {
    let mut writer = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let none = std::collections::BTreeMap::new();
    let sid = writer.add_schema("gsnav.RecordMeta", "jsonschema", b"{}").unwrap();
    let ch = writer.add_channel(sid, gsnav_recordings::META_TOPIC, "json", &none).unwrap();
    let meta = serde_json::json!({"gsnav_version": "9", "event_schema": 999, "scene_id": "", "episode_id": "", "target": "", "planner": "", "detector": "", "config_toml": "", "keyframe_every": 50});
    writer
        .write_to_known_channel(&mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 0, publish_time: 0 }, meta.to_string().as_bytes())
        .unwrap();
    writer.finish().unwrap();
    let bytes = writer.into_inner().into_inner();
    let err = Recording::from_bytes(&bytes, "future.mcap").unwrap_err().to_string();
    assert!(err.contains("event schema 999") && err.contains("regenerate"), "{err}");
    let err = Recording::from_bytes(b"not an mcap at all", "junk").unwrap_err().to_string();
    assert!(err.contains("not a gsnav recording"), "{err}");
}
