//! The BEV: the planner's annotated BEV (as recorded, or as a replay's edits made it) and the
//! raw exploration map (floor, obstacles, unknown) side by side, or the raw map alone with the
//! frontiers, trajectories and agent drawn over it. Hovering the raw map shows the cell.

use super::{empty_ui, frontier_colour};
use crate::viewer::Viewer;
use egui::{Color32, Pos2, Stroke};
use gsnav_core::exploration::ExplorationMap;
use gsnav_core::navigator::NavEvent;
use gsnav_core::navigator::seam::{self, PlanningInputs};
use gsnav_renderer::image::{Image, Rgb8};
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BevMode {
    #[default]
    SideBySide,
    Overlay,
}

/// The exploration map and BEV of the planning step in view.
#[derive(Debug, Default)]
pub struct BevState {
    pub mode: BevMode,
    cached: Option<(u32, Arc<ExplorationMap>, Arc<Image<Rgb8>>)>,
    pub error: Option<String>,
}

fn raw_image(emap: &ExplorationMap) -> Image<Rgb8> {
    let (w, h) = (emap.traversable.width(), emap.traversable.height());
    let mut data = Vec::with_capacity(w * h);
    for row in 0..h {
        for col in 0..w {
            let c = (row, col);
            data.push(if emap.obstacles[c] {
                [200, 70, 60]
            } else if emap.traversable[c] {
                let o = emap.floor_opacity[c].clamp(0.0, 1.0);
                let g = (120.0 + 120.0 * o) as u8;
                [g, g, g]
            } else {
                [20, 20, 28]
            });
        }
    }
    Image { width: w as u32, height: h as u32, data }
}

/// The exploration map, the annotated BEV and the inputs of a planning step.
type PlanningData = (Arc<ExplorationMap>, Arc<Image<Rgb8>>, PlanningInputs);

fn planning_data(v: &mut Viewer, step: u32) -> Result<PlanningData, String> {
    let events = v.store.events_at(step);
    let inputs = events.iter().find_map(|e| if let NavEvent::PlanningInputs { inputs, .. } = e { Some(inputs.as_ref().clone()) } else { None });
    let inputs = inputs.ok_or_else(|| format!("step {step} has no planning inputs"))?;
    if let Some((s, emap, bev)) = &v.bev.cached
        && *s == step
    {
        return Ok((emap.clone(), bev.clone(), inputs));
    }
    let views = events.iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views.clone()) } else { None }).unwrap_or_default();
    let map = v.maps.map_at(&v.store, step)?.ok_or("no map")?;
    let emap = Arc::new(seam::exploration_map(&map, &inputs).map_err(|e| e.to_string())?);
    let bev = Arc::new(seam::planning_bev(&emap, &inputs, &views));
    v.bev.cached = Some((step, emap.clone(), bev.clone()));
    Ok((emap, bev, inputs))
}

pub fn bev_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let Some(step) = v.planning_step_in_force() else {
        return empty_ui(ui, "no planning step yet");
    };
    ui.horizontal(|ui| {
        ui.selectable_value(&mut v.bev.mode, BevMode::SideBySide, "side by side");
        ui.selectable_value(&mut v.bev.mode, BevMode::Overlay, "raw map + overlay");
        ui.weak(format!("BEV of planning step {step}"));
    });
    let (emap, bev, inputs) = match planning_data(v, step) {
        Ok(d) => d,
        Err(e) => {
            ui.colored_label(Color32::from_rgb(230, 80, 80), e);
            return;
        }
    };
    // A replay of the current edits has its own BEV.
    let replayed = v.edits.as_ref().filter(|e| e.step == step).and_then(|e| e.current_replay().cloned());
    let raw_tex = v.textures.get(ui.ctx(), &format!("bev_raw_{step}"), || crate::images::rgb8(&raw_image(&emap)));
    let avail = ui.available_size();
    match v.bev.mode {
        BevMode::SideBySide => {
            let half = egui::vec2((avail.x - 8.0) / 2.0, avail.y);
            ui.horizontal_top(|ui| {
                let (key, img) = match &replayed {
                    Some(r) => (format!("bev_replay_{step}_{:p}", Arc::as_ptr(r)), r.bev.clone()),
                    None => (format!("bev_{step}"), (*bev).clone()),
                };
                let tex = v.textures.get(ui.ctx(), &key, || crate::images::rgb8(&img));
                let size = crate::images::fit(egui::vec2(img.width as f32, img.height as f32), half, 4.0);
                ui.add(egui::Image::new((tex.id(), size))).on_hover_text(if replayed.is_some() {
                    "annotated BEV (edited replay)"
                } else {
                    "annotated BEV (as the planner saw it)"
                });
                raw_map_ui(ui, v, &raw_tex, &emap, &inputs, half, false);
            });
        }
        BevMode::Overlay => raw_map_ui(ui, v, &raw_tex, &emap, &inputs, avail, true),
    }
}

fn raw_map_ui(ui: &mut egui::Ui, v: &mut Viewer, tex: &egui::TextureHandle, emap: &ExplorationMap, inputs: &PlanningInputs, avail: egui::Vec2, overlay: bool) {
    let (w, h) = (emap.traversable.width(), emap.traversable.height());
    let size = crate::images::fit(egui::vec2(w as f32, h as f32), avail, 8.0);
    let response = ui.add(egui::Image::new((tex.id(), size)).sense(egui::Sense::click()));
    let rect = response.rect;
    let cell = inputs.settings.exploration.cell_size_m;
    let to_screen =
        |(row, col): (usize, usize)| rect.min + egui::vec2((col as f32 + 0.5) / w as f32 * rect.width(), (row as f32 + 0.5) / h as f32 * rect.height());
    let of_xz = |xz: [f64; 2]| {
        let col = (xz[0] - inputs.extent.origin_xz_m[0]) / cell;
        let row = (xz[1] - inputs.extent.origin_xz_m[1]) / cell;
        rect.min + egui::vec2(col as f32 / w as f32 * rect.width(), row as f32 / h as f32 * rect.height())
    };
    if overlay {
        let painter = ui.painter_at(rect);
        let hist: Vec<Pos2> = inputs.history_xz_m.iter().map(|&p| of_xz(p)).collect();
        painter.add(egui::Shape::line(hist, Stroke::new(1.5, Color32::WHITE)));
        for f in &inputs.frontiers {
            let sel = v.selected_frontier == Some(f.frontier_id);
            let colour = frontier_colour(f.frontier_id, sel);
            let pts: Vec<Pos2> = f.trajectory_cells.iter().map(|&c| to_screen(c)).collect();
            painter.add(egui::Shape::line(pts, Stroke::new(if sel { 3.0 } else { 1.5 }, colour)));
            let p = of_xz(f.xz_m);
            painter.circle_filled(p, 5.0, colour);
            if v.chosen_frontier() == Some(f.frontier_id) {
                painter.circle_stroke(p, 9.0, Stroke::new(2.0, Color32::from_rgb(90, 200, 110)));
            }
            painter.text(p + egui::vec2(6.0, -6.0), egui::Align2::LEFT_BOTTOM, f.frontier_id.to_string(), egui::FontId::proportional(13.0), colour);
        }
        painter.circle_filled(of_xz(inputs.agent_xz_m()), 5.0, Color32::from_rgb(255, 60, 60));
    }
    if let Some(p) = response.hover_pos() {
        let col = ((p.x - rect.left()) / rect.width() * w as f32) as usize;
        let row = ((p.y - rect.top()) / rect.height() * h as f32) as usize;
        if row < h && col < w {
            let c = (row, col);
            let xz = inputs.extent.cell_centre_m(cell, c);
            let class = if emap.obstacles[c] {
                "obstacle"
            } else if emap.traversable[c] {
                "observed floor"
            } else {
                "unknown"
            };
            response.on_hover_text(format!(
                "cell (row {row}, col {col}) at x {:.2} m, z {:.2} m\n{class}\nfloor opacity {:.3}\nobstacle opacity {:.3}",
                xz[0], xz[1], emap.floor_opacity[c], emap.obstacle_opacity[c]
            ));
        }
    }
}
