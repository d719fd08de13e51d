//! Verification: the detector's boxes on the step's observation, and each re-verification
//! cycle: the candidate, the render-only actions with the views rendered from the map, and
//! the verifier's words and decision.

use super::empty_ui;
use crate::viewer::Viewer;
use egui::{Color32, Stroke};
use gsnav_core::detect::Detection;
use gsnav_core::navigator::NavEvent;
use gsnav_core::verify::Verification;

pub fn verify_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let now = v.time.step();
    let Some(step) = v.store.timeline().verification.range(..=now).next_back().copied() else {
        detections_ui(ui, v, now);
        return empty_ui(ui, "no re-verification yet");
    };
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        detections_ui(ui, v, step);
        let cycles: Vec<(Detection, [f32; 3], Verification)> = v
            .store
            .events_at(step)
            .iter()
            .filter_map(|e| {
                if let NavEvent::Verified { detection, centre_m, verification, .. } = e {
                    Some((detection.clone(), *centre_m, verification.clone()))
                } else {
                    None
                }
            })
            .collect();
        for (i, (det, centre, ver)) in cycles.iter().enumerate() {
            ui.separator();
            let verdict = if ver.confirmed { ("confirmed", Color32::from_rgb(90, 200, 110)) } else { ("left", Color32::from_rgb(230, 90, 90)) };
            ui.horizontal(|ui| {
                ui.label(egui::RichText::new(format!("step {step}, cycle {i}: {} ({:.2}, {} px)", det.category, det.score, det.pixels)).strong());
                ui.colored_label(verdict.1, verdict.0);
                ui.weak(format!("by {} · centre ({:.2}, {:.2}, {:.2}) m", ver.verifier, centre[0], centre[1], centre[2]));
            });
            ui.horizontal_wrapped(|ui| {
                for (k, s) in ver.steps.iter().enumerate() {
                    ui.vertical(|ui| {
                        ui.set_max_width(200.0);
                        let view = &s.view;
                        let tex = v.textures.get(ui.ctx(), &format!("verify_{step}_{i}_{k}"), || crate::images::colour(view.width, view.height, &view.colour));
                        let w = 190.0;
                        let r = ui.image((tex.id(), egui::vec2(w, w * view.height as f32 / view.width.max(1) as f32)));
                        if let Some((u, x)) = view.candidate_px {
                            let p = r.rect.min + egui::vec2(u / view.width as f32 * r.rect.width(), x / view.height as f32 * r.rect.height());
                            ui.painter_at(r.rect).circle_stroke(p, 6.0, Stroke::new(2.0, Color32::YELLOW));
                        }
                        ui.label(egui::RichText::new(format!("{k}: {:?}", s.answer.action)).strong());
                        if let Some(c) = s.answer.confidence {
                            ui.weak(format!("confidence {c:.2}"));
                        }
                        ui.label(&s.answer.reasoning);
                    });
                }
            });
        }
    });
}

/// The detector's boxes over the observation of `step` (when its images were recorded).
fn detections_ui(ui: &mut egui::Ui, v: &mut Viewer, step: u32) {
    let events = v.store.events_at(step);
    let dets: Vec<Detection> =
        events.iter().find_map(|e| if let NavEvent::Detections { detections, .. } = e { Some(detections.clone()) } else { None }).unwrap_or_default();
    let failed = events.iter().find_map(|e| if let NavEvent::DetectorFailed { error, .. } = e { Some(error.clone()) } else { None });
    if let Some(f) = failed {
        ui.colored_label(Color32::from_rgb(230, 80, 80), format!("the detector failed at step {step}: {f}"));
    }
    if dets.is_empty() {
        return;
    }
    let rgb = events.iter().find_map(|e| if let NavEvent::Observed { observation: Some(o), .. } = e { Some(o.rgb.clone()) } else { None });
    ui.label(egui::RichText::new(format!("detections at step {step}")).strong());
    if let Some(img) = rgb {
        let tex = v.textures.get(ui.ctx(), &format!("obs_rgb_{step}"), || crate::images::rgb8(&img));
        let w = ui.available_width().min(360.0);
        let r = ui.image((tex.id(), egui::vec2(w, w * img.height as f32 / img.width as f32)));
        let painter = ui.painter_at(r.rect);
        let s = r.rect.width() / img.width as f32;
        for d in &dets {
            let [x0, y0, x1, y1] = d.bbox.map(|c| c as f32 * s);
            let rect = egui::Rect::from_min_max(r.rect.min + egui::vec2(x0, y0), r.rect.min + egui::vec2(x1, y1));
            painter.rect_stroke(rect, 0.0, Stroke::new(2.0, Color32::from_rgb(255, 200, 0)), egui::StrokeKind::Outside);
            painter.text(
                rect.left_top(),
                egui::Align2::LEFT_BOTTOM,
                format!("{} {:.2}", d.category, d.score),
                egui::FontId::proportional(12.0),
                Color32::from_rgb(255, 200, 0),
            );
        }
    }
    for d in &dets {
        ui.weak(format!("{} score {:.2}, {} px, box {:?}", d.category, d.score, d.pixels, d.bbox));
    }
}
