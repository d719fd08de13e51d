//! The free-viewpoint optimiser: the loss curves of a frontier's virtual viewpoint over its
//! Adam iterations (egui_plot), the total loss of every frontier, and an iteration scrubber
//! with the FPV and the pose at iteration k (rendered from the map when not recorded).

use super::{empty_ui, frontier_colour};
use crate::viewer::Viewer;
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
use gsnav_core::navigator::seam::PlanningInputs;
use gsnav_core::navigator::{FrontierView, NavEvent};
use gsnav_core::viewpoint::ViewIteration;
use gsnav_renderer::Camera;
use gsnav_renderer::camera::PinholeCamera;
use gsnav_renderer::raster::{RenderOptions, render};

#[derive(Debug, Default)]
pub struct OptimiserState {
    pub iteration: usize,
}

fn inputs_at(v: &Viewer, step: u32) -> Option<PlanningInputs> {
    v.store.events_at(step).iter().find_map(|e| if let NavEvent::PlanningInputs { inputs, .. } = e { Some(inputs.as_ref().clone()) } else { None })
}

/// The FPV of iteration `k` of a frontier's viewpoint: recorded (`keep_fpvs`) or rendered
/// from the map at the step with the FPV intrinsics. `None` without a viewpoint.
pub fn iteration_texture(ui: &egui::Ui, v: &mut Viewer, step: u32, view: &FrontierView, k: usize) -> Option<(egui::TextureHandle, u32, u32)> {
    let vp = view.viewpoint.as_ref()?;
    let it: &ViewIteration = vp.iterations.get(k)?;
    let inputs = inputs_at(v, step)?;
    let kk = inputs.fpv_intrinsics();
    let key = format!("iter_{step}_{}_{k}", view.frontier_id);
    if let Some(t) = v.textures.cached(&key) {
        return Some((t, kk.width, kk.height));
    }
    if let Some(fpv) = &it.fpv {
        return Some((v.textures.get(ui.ctx(), &key, || crate::images::colour(kk.width, kk.height, fpv)), kk.width, kk.height));
    }
    let map = v.maps.map_at(&v.store, step).ok()??;
    let camera = Camera::Pinhole(PinholeCamera { world_from_camera: it.world_from_camera, intrinsics: kk });
    let out = render(&map, &camera, &RenderOptions::default()).ok()?;
    Some((v.textures.get(ui.ctx(), &key, || crate::images::colour(out.width, out.height, &out.colour)), kk.width, kk.height))
}

pub fn optimiser_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let Some(step) = v.planning_step_in_force() else {
        return empty_ui(ui, "no planning step yet");
    };
    let views: Vec<FrontierView> =
        v.store.events_at(step).iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views.clone()) } else { None }).unwrap_or_default();
    let with_vp: Vec<&FrontierView> = views.iter().filter(|f| f.viewpoint.as_ref().is_some_and(|vp| !vp.iterations.is_empty())).collect();
    if with_vp.is_empty() {
        return empty_ui(ui, &format!("planning step {step} recorded no viewpoint iterations"));
    }
    let chosen = v.selected_frontier.and_then(|id| with_vp.iter().position(|f| f.frontier_id == id)).unwrap_or(0);
    let view = with_vp[chosen];
    ui.horizontal(|ui| {
        ui.label("frontier");
        for f in &with_vp {
            let sel = f.frontier_id == view.frontier_id;
            if ui.selectable_label(sel, egui::RichText::new(f.frontier_id.to_string()).color(frontier_colour(f.frontier_id, false))).clicked() {
                v.selected_frontier = Some(f.frontier_id);
            }
        }
    });
    let Some(vp) = view.viewpoint.as_ref() else { return };
    let n = vp.iterations.len();
    v.optimiser.iteration = v.optimiser.iteration.min(n - 1);
    let k = v.optimiser.iteration;
    let curve =
        |f: &dyn Fn(&ViewIteration) -> f32| -> PlotPoints<'static> { vp.iterations.iter().enumerate().map(|(i, it)| [i as f64, f64::from(f(it))]).collect() };
    let plot_h = (ui.available_height() * 0.4).max(120.0);
    Plot::new(("losses", step, view.frontier_id)).height(plot_h).legend(Legend::default()).x_axis_label("iteration").show(ui, |p| {
        p.line(Line::new("total", curve(&|it| it.losses.total)).width(2.5));
        p.line(Line::new("opacity", curve(&|it| it.losses.opacity)));
        p.line(Line::new("visibility", curve(&|it| it.losses.visibility)));
        p.line(Line::new("alignment", curve(&|it| it.losses.alignment)));
        p.line(Line::new("trajectory", curve(&|it| it.losses.trajectory)));
        p.vline(VLine::new("k", k as f64));
    });
    let mut kk = k;
    ui.add(egui::Slider::new(&mut kk, 0..=n - 1).text("iteration"));
    v.optimiser.iteration = kk;
    let it = &vp.iterations[kk];
    let t = it.world_from_camera.translation.vector;
    let (roll, pitch, yaw) = it.world_from_camera.rotation.euler_angles();
    ui.horizontal_top(|ui| {
        if let Some((tex, w, h)) = iteration_texture(ui, v, step, view, kk) {
            let width = (ui.available_width() * 0.55).min(360.0);
            ui.image((tex.id(), egui::vec2(width, width * h as f32 / w as f32)));
        }
        ui.vertical(|ui| {
            ui.monospace(format!("iteration {kk} of {}", n - 1));
            ui.monospace(format!("position ({:.2}, {:.2}, {:.2}) m", t.x, t.y, t.z));
            ui.monospace(format!("roll {:.1} deg, pitch {:.1} deg, yaw {:.1} deg", roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()));
            let l = &it.losses;
            ui.monospace(format!("total      {:.4}", l.total));
            ui.monospace(format!("opacity    {:.4}", l.opacity));
            ui.monospace(format!("visibility {:.4}", l.visibility));
            ui.monospace(format!("alignment  {:.4}", l.alignment));
            ui.monospace(format!("trajectory {:.4}", l.trajectory));
            ui.monospace(format!("visible    {:.0} %", l.visible_share * 100.0));
        });
    });
    ui.separator();
    ui.weak("total loss of every frontier");
    Plot::new(("totals", step)).height(110.0).legend(Legend::default()).show(ui, |p| {
        for f in &with_vp {
            if let Some(vp) = &f.viewpoint {
                let pts: PlotPoints<'static> = vp.iterations.iter().enumerate().map(|(i, it)| [i as f64, f64::from(it.losses.total)]).collect();
                p.line(Line::new(format!("frontier {}", f.frontier_id), pts).color(frontier_colour(f.frontier_id, v.selected_frontier == Some(f.frontier_id))));
            }
        }
    });
}
