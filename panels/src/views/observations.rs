//! The observation at the current step: RGB, depth and semantics (when the recording kept
//! the images), with the camera pose.

use super::empty_ui;
use crate::viewer::Viewer;
use gsnav_core::navigator::NavEvent;

#[derive(Debug, Default)]
pub struct ObservationsState {
    pub far_m: f32,
}

pub fn observations_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let step = v.time.step();
    let Some((at, obs, pose)) = v.store.latest(step, |e| match e {
        NavEvent::Observed { step, observation, world_from_camera, .. } => Some((*step, observation.clone(), *world_from_camera)),
        _ => None,
    }) else {
        return empty_ui(ui, "no observation yet");
    };
    let t = pose.translation.vector;
    ui.weak(format!("step {at}: camera at ({:.2}, {:.2}, {:.2}) m", t.x, t.y, t.z));
    let Some(obs) = obs else {
        return empty_ui(ui, "this recording kept no images of the observation (gsnav run --record-images rgb or all)");
    };
    if v.observations.far_m <= 0.0 {
        v.observations.far_m = 5.0;
    }
    let n = if obs.semantic.is_some() { 3.0 } else { 2.0 };
    let w = ((ui.available_width() - 8.0 * n) / n).max(60.0);
    let h = w * obs.rgb.height as f32 / obs.rgb.width.max(1) as f32;
    ui.horizontal_top(|ui| {
        let rgb = v.textures.get(ui.ctx(), &format!("obs_rgb_{at}"), || crate::images::rgb8(&obs.rgb));
        ui.vertical(|ui| {
            ui.weak("RGB");
            ui.image((rgb.id(), egui::vec2(w, h)));
        });
        let far = v.observations.far_m;
        let d = &obs.depth_m;
        let depth = v.textures.get(ui.ctx(), &format!("obs_depth_{at}_{far}"), || crate::images::depth(d.width, d.height, &d.data, far));
        ui.vertical(|ui| {
            ui.weak(format!("depth (white near, black {far} m)"));
            ui.image((depth.id(), egui::vec2(w, h)));
        });
        if let Some(s) = &obs.semantic {
            let sem = v.textures.get(ui.ctx(), &format!("obs_sem_{at}"), || crate::images::labels(s.width, s.height, &s.data));
            ui.vertical(|ui| {
                ui.weak("semantics (instance ids)");
                ui.image((sem.id(), egui::vec2(w, h)));
            });
        }
    });
    ui.add(egui::Slider::new(&mut v.observations.far_m, 1.0..=10.0).text("depth range m"));
}
