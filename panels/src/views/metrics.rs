//! The episode's ground truth so far (the runner's `Metrics` events): distance to the goal
//! over the steps, path length, whether the target was in view, and the success and SPL the
//! episode would score if it stopped now (success within 0.1 m of a goal view point, SPL
//! against the start's distance, which is step 1's when its action was a turn).

use super::empty_ui;
use crate::viewer::Viewer;
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
use gsnav_core::action::Action;
use gsnav_core::navigator::NavEvent;

/// Habitat ObjectNav's success distance (metres).
pub const SUCCESS_DISTANCE_M: f32 = 0.1;

pub fn metrics_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let now = v.time.step();
    let mut dtg = Vec::new();
    let mut path = Vec::new();
    let mut in_view = 0;
    let mut last = None;
    let mut first_action = None;
    let mut stopped = false;
    let mut nav_ms = 0.0;
    for &s in v.store.timeline().steps.range(..=now) {
        for e in v.store.events_at(s) {
            match e {
                NavEvent::Metrics { metrics, .. } => {
                    if let Some(d) = metrics.distance_to_goal_m {
                        dtg.push([f64::from(s), f64::from(d)]);
                    }
                    path.push([f64::from(s), f64::from(metrics.path_length_m)]);
                    in_view += u32::from(metrics.target_in_view);
                    nav_ms += metrics.navigator_ms;
                    last = Some(*metrics);
                }
                NavEvent::Acted { action, .. } => {
                    first_action.get_or_insert(*action);
                    stopped = *action == Action::Stop;
                }
                _ => {}
            }
        }
    }
    let Some(m) = last else {
        return empty_ui(ui, "no metrics recorded (the runner adds them: gsnav run --record)");
    };
    let start_m = dtg.first().map(|p| p[1] as f32 + if first_action == Some(Action::Forward) { 0.25 } else { 0.0 });
    let d = m.distance_to_goal_m;
    let success = d.is_some_and(|d| d < SUCCESS_DISTANCE_M);
    let spl = match (success, start_m) {
        (true, Some(s)) => s / m.path_length_m.max(s).max(1e-6),
        _ => 0.0,
    };
    egui::Grid::new("metrics_grid").num_columns(2).show(ui, |ui| {
        ui.label("step");
        ui.monospace(now.to_string());
        ui.end_row();
        ui.label("distance to goal");
        ui.monospace(d.map_or("unreachable".into(), |d| format!("{d:.2} m")));
        ui.end_row();
        ui.label("path length");
        ui.monospace(format!("{:.2} m", m.path_length_m));
        ui.end_row();
        ui.label(if stopped { "success (stopped)" } else { "success if it stopped now" });
        ui.monospace(if success { "yes (SR 1)" } else { "no (SR 0)" });
        ui.end_row();
        ui.label("SPL");
        ui.monospace(format!("{spl:.3}{}", start_m.map_or(String::new(), |s| format!(" (start {s:.2} m)"))));
        ui.end_row();
        ui.label("target in view");
        ui.monospace(format!("{in_view} steps"));
        ui.end_row();
        ui.label("navigator time");
        ui.monospace(format!("{:.1} s", nav_ms / 1e3));
        ui.end_row();
    });
    Plot::new("dtg_plot").legend(Legend::default()).x_axis_label("step").y_axis_label("m").show(ui, |p| {
        p.line(Line::new("distance to goal", PlotPoints::from(dtg)));
        p.line(Line::new("path length", PlotPoints::from(path)));
        p.vline(VLine::new("now", f64::from(now)));
    });
}
