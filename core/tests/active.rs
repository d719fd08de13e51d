//! Active perception turns toward the biggest unobserved region: constructed maps (a shell of
//! splats around the agent with a hole in a known direction) and the stop rule.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::active::{ActiveConfig, ViewAdjustment, plan_view};
use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::look_at;
use nalgebra::{Point3, Vector3};

/// World direction (Y up, heading -Z, yaw positive to the right = +X) of yaw/pitch in degrees.
fn direction(yaw_deg: f32, pitch_deg: f32) -> Vector3<f32> {
    let (y, p) = (yaw_deg.to_radians(), pitch_deg.to_radians());
    Vector3::new(y.sin() * p.cos(), p.sin(), -y.cos() * p.cos())
}

/// A dense shell of splats at 2 m around the origin, minus every splat within `hole_deg` of
/// each hole direction.
fn shell(holes: &[(f32, f32, f32)]) -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    let n = 24_000;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    for i in 0..n {
        let yv = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - yv * yv).sqrt();
        let th = golden * i as f32;
        let d = Vector3::new(r * th.cos(), yv, r * th.sin());
        let in_hole = holes.iter().any(|&(yaw, pitch, radius)| d.dot(&direction(yaw, pitch)).acos().to_degrees() < radius);
        if in_hole {
            continue;
        }
        let p = d * 2.0;
        g.push_rgb([p.x, p.y, p.z], [1.0, 0.0, 0.0, 0.0], [0.045f32.ln(); 3], 2.5, [0.5, 0.5, 0.5]);
    }
    g
}

fn agent() -> nalgebra::Isometry3<f32> {
    look_at(&Point3::origin(), &Point3::new(0.0, 0.0, -1.0), &Vector3::y()).unwrap()
}

#[test]
fn turns_toward_a_hole_on_the_right() {
    let g = shell(&[(90.0, 0.0, 30.0)]);
    let r = plan_view(&g, &agent(), 0.0, &Vector3::y(), &ActiveConfig::default()).unwrap();
    let (yaw, pitch) = r.target_deg.unwrap();
    eprintln!("unobserved {:.3}, clusters {:?}, target yaw {yaw:.1} pitch {pitch:.1}", r.unobserved_fraction, r.cluster_sizes);
    assert!((yaw - 90.0).abs() < 3.0 && pitch.abs() < 3.0, "target ({yaw}, {pitch})");
    assert_eq!(r.adjustment, Some(ViewAdjustment { yaw_steps: 3, pitch_steps: 0 }));
}

#[test]
fn picks_the_largest_of_two_holes_and_looks_up() {
    let g = shell(&[(-150.0, 35.0, 28.0), (40.0, -10.0, 12.0)]);
    let r = plan_view(&g, &agent(), 0.0, &Vector3::y(), &ActiveConfig::default()).unwrap();
    let (yaw, pitch) = r.target_deg.unwrap();
    eprintln!("clusters {:?}, target yaw {yaw:.1} pitch {pitch:.1}", r.cluster_sizes);
    assert!(r.cluster_sizes.len() >= 2, "{:?}", r.cluster_sizes);
    assert!((yaw + 150.0).abs() < 5.0 && (pitch - 35.0).abs() < 5.0, "target ({yaw}, {pitch})");
    assert_eq!(r.adjustment, Some(ViewAdjustment { yaw_steps: -5, pitch_steps: 1 }));
}

#[test]
fn a_hole_behind_across_the_seam_is_one_cluster() {
    // Straddles yaw = +-180, where the panorama's left and right edges meet.
    let g = shell(&[(180.0, 0.0, 30.0)]);
    let r = plan_view(&g, &agent(), 0.0, &Vector3::y(), &ActiveConfig::default()).unwrap();
    let (yaw, _) = r.target_deg.unwrap();
    assert!(yaw.abs() > 170.0, "target yaw {yaw}");
    assert_eq!(r.adjustment.unwrap().yaw_steps.abs(), 6);
}

#[test]
fn a_complete_view_stops_and_empty_maps_point_somewhere() {
    let full = shell(&[]);
    let r = plan_view(&full, &agent(), 0.0, &Vector3::y(), &ActiveConfig::default()).unwrap();
    assert!(r.unobserved_fraction < 0.02, "{}", r.unobserved_fraction);
    assert_eq!(r.adjustment, None);
    // Nothing mapped: everything is unobserved, one big cluster, still a decision.
    let empty = GaussianSet::with_sh_degree(0);
    let r = plan_view(&empty, &agent(), 0.0, &Vector3::y(), &ActiveConfig::default()).unwrap();
    assert!(r.unobserved_fraction > 0.99);
    assert!(r.adjustment.is_some());
    assert!(plan_view(&empty, &agent(), 0.0, &Vector3::y(), &ActiveConfig { tau: 2.0, ..ActiveConfig::default() }).is_err());
}
