//! The FPV gallery: one tile per frontier of the planning step in view, with its initial and
//! optimised view, the gaze point, the losses and the facts; a replay's view beside them.
//! Dragging on the optimised view moves the gaze point there (an edit, re-rendered by the
//! replay service).

use super::{empty_ui, frontier_colour};
use crate::viewer::Viewer;
use egui::{Color32, Stroke};
use gsnav_core::navigator::{FrontierView, NavEvent};
use gsnav_core::viewpoint::ViewpointMode;

pub fn fpv_gallery_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let Some(step) = v.planning_step_in_force() else {
        return empty_ui(ui, "no planning step yet");
    };
    let views: Vec<FrontierView> =
        v.store.events_at(step).iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views.clone()) } else { None }).unwrap_or_default();
    if views.is_empty() {
        return empty_ui(ui, &format!("planning step {step} recorded no frontier views"));
    }
    ui.weak(format!("planning step {step}: drag on an optimised view to move its gaze point"));
    let tile_w = ((ui.available_width() - 32.0) / 3.0).clamp(80.0, 320.0);
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        for view in &views {
            frontier_tile_ui(ui, v, step, view, tile_w);
            ui.separator();
        }
    });
}

fn frontier_tile_ui(ui: &mut egui::Ui, v: &mut Viewer, step: u32, view: &FrontierView, tile_w: f32) {
    let id = view.frontier_id;
    let selected = v.selected_frontier == Some(id);
    ui.horizontal(|ui| {
        let title = egui::RichText::new(format!("frontier {id}")).strong().color(frontier_colour(id, selected));
        if ui.add(egui::Button::new(title).selected(selected)).clicked() {
            v.selected_frontier = if selected { None } else { Some(id) };
        }
        if v.chosen_frontier() == Some(id) {
            ui.label(egui::RichText::new("chosen by the planner").strong().color(Color32::from_rgb(90, 200, 110)));
        }
        let f = &view.facts;
        ui.label(format!("{:.1} m away · unobserved {:.0} % · unknown {:.1} m2", view.path_length_m, f.unobserved_share * 100.0, f.unknown_area_m2));
        let mode = v.edits.as_ref().filter(|e| e.step == step).and_then(|e| e.modes.get(&id).copied()).unwrap_or_default();
        let mut m = mode;
        egui::ComboBox::new(("viewpoint_mode", id), "viewpoint").selected_text(mode_name(m)).show_ui(ui, |ui| {
            for choice in [ViewpointMode::Optimised, ViewpointMode::InitialOnly, ViewpointMode::FromAgent] {
                ui.selectable_value(&mut m, choice, mode_name(choice));
            }
        });
        if m != mode
            && let Some(e) = v.edits_for_current()
        {
            e.modes.insert(id, m);
            v.request_replay();
        }
    });
    if !view.facts.categories_seen.is_empty() {
        let seen: Vec<String> = view.facts.categories_seen.iter().map(|(c, s)| format!("{c} {:.0}%", s * 100.0)).collect();
        ui.weak(format!("seen: {}", seen.join(", ")));
    }
    let size_of = |w: u32, h: u32| egui::vec2(tile_w, tile_w * h as f32 / w.max(1) as f32);
    ui.horizontal_top(|ui| {
        // Initial view: the optimiser's iteration 0.
        ui.vertical(|ui| {
            ui.weak("initial");
            match super::optimiser::iteration_texture(ui, v, step, view, 0) {
                Some((tex, w, h)) => {
                    ui.image((tex.id(), size_of(w, h)));
                }
                None => {
                    ui.weak("(no viewpoint)");
                }
            }
        });
        ui.vertical(|ui| {
            ui.weak("optimised (drag the gaze point)");
            if let Some(fpv) = &view.fpv {
                let tex = v.textures.get(ui.ctx(), &format!("fpv_{step}_{id}"), || crate::images::rgb8(fpv));
                let size = size_of(fpv.width, fpv.height);
                let response = ui.add(egui::Image::new((tex.id(), size)).sense(egui::Sense::click_and_drag()));
                response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, format!("optimised view of frontier {id}")));
                gaze_edit(ui, v, step, view, &response, (fpv.width, fpv.height));
            } else {
                ui.weak("(FPV not recorded)");
            }
        });
        let replayed = v.edits.as_ref().filter(|e| e.step == step).and_then(|e| e.current_replay().cloned());
        if let Some(r) = replayed
            && let Some(rv) = r.views.iter().find(|x| x.frontier_id == id)
            && let Some(fpv) = &rv.fpv
        {
            ui.vertical(|ui| {
                ui.colored_label(Color32::from_rgb(120, 200, 255), "edited replay");
                let tex = v.textures.get(ui.ctx(), &format!("fpv_replay_{step}_{id}_{:p}", std::sync::Arc::as_ptr(&r)), || crate::images::rgb8(fpv));
                ui.image((tex.id(), size_of(fpv.width, fpv.height)));
                if let Some(l) = rv.viewpoint.as_ref().and_then(|vp| vp.iterations.last()) {
                    ui.weak(format!("L {:.3} (visible {:.0} %)", l.losses.total, l.losses.visible_share * 100.0));
                }
            });
        }
    });
    if let Some(vp) = &view.viewpoint
        && let (Some(first), Some(last)) = (vp.iterations.first(), vp.iterations.last())
    {
        let l = &last.losses;
        ui.weak(format!(
            "losses {} iterations: total {:.3} -> {:.3} · opacity {:.3} · visibility {:.3} · alignment {:.3} · trajectory {:.3} · visible {:.0} %",
            vp.iterations.len().saturating_sub(1),
            first.losses.total,
            l.total,
            l.opacity,
            l.visibility,
            l.alignment,
            l.trajectory,
            l.visible_share * 100.0
        ));
    }
}

fn mode_name(m: ViewpointMode) -> &'static str {
    match m {
        ViewpointMode::Optimised => "optimised",
        ViewpointMode::InitialOnly => "initial only",
        ViewpointMode::FromAgent => "from the agent",
    }
}

/// Draws the gaze point (recorded, and edited) and turns a drag into a gaze edit.
fn gaze_edit(ui: &egui::Ui, v: &mut Viewer, step: u32, view: &FrontierView, response: &egui::Response, (w, h): (u32, u32)) {
    let rect = response.rect;
    let to_px = |p: egui::Pos2| ((p.x - rect.left()) / rect.width() * w as f32, (p.y - rect.top()) / rect.height() * h as f32);
    let to_screen = |(u, x): (f32, f32)| rect.min + egui::vec2(u / w as f32 * rect.width(), x / h as f32 * rect.height());
    let painter = ui.painter_at(rect);
    if let Some(g) = view.gaze_px {
        painter.circle_stroke(to_screen(g), 7.0, Stroke::new(2.0, Color32::WHITE));
    }
    let edited = v.edits.as_ref().filter(|e| e.step == step).and_then(|e| e.gaze_px.get(&view.frontier_id).copied());
    if let Some(g) = edited {
        let p = to_screen(g);
        painter.line_segment([p - egui::vec2(8.0, 0.0), p + egui::vec2(8.0, 0.0)], Stroke::new(2.0, Color32::YELLOW));
        painter.line_segment([p - egui::vec2(0.0, 8.0), p + egui::vec2(0.0, 8.0)], Stroke::new(2.0, Color32::YELLOW));
    }
    if let Some(p) = response.interact_pointer_pos()
        && response.dragged()
    {
        painter.circle_stroke(p, 7.0, Stroke::new(2.0, Color32::YELLOW));
    }
    let released = response.drag_stopped() || response.clicked();
    if released && let Some(p) = response.interact_pointer_pos().or(response.hover_pos()) {
        let (u, x) = to_px(p);
        if (0.0..w as f32).contains(&u) && (0.0..h as f32).contains(&x) {
            let id = view.frontier_id;
            if let Some(e) = v.edits_for_current() {
                e.gaze_px.insert(id, (u, x));
            }
            v.request_replay();
        }
    }
}
