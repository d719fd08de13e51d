//! Errors and notes (each dismissable) and the long jobs with their progress and a cancel
//! button, above the timeline.

use crate::requests::Request;
use crate::viewer::Viewer;

pub fn messages_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let mut dismiss = None;
    for (i, m) in v.messages.iter().enumerate().rev().take(3) {
        ui.horizontal(|ui| {
            if ui.small_button("x").on_hover_text("Dismiss").clicked() {
                dismiss = Some(i);
            }
            let colour = if m.error { egui::Color32::from_rgb(230, 80, 80) } else { ui.visuals().text_color() };
            ui.colored_label(colour, &m.text);
        });
    }
    if let Some(i) = dismiss {
        v.messages.remove(i);
    }
    let mut cancel = Vec::new();
    for j in v.jobs.values() {
        ui.horizontal(|ui| {
            ui.add(egui::Spinner::new());
            ui.label(&j.label);
            if let Some(f) = j.fraction {
                ui.add(egui::ProgressBar::new(f).desired_width(160.0).show_percentage());
            }
            if ui.button("Cancel").clicked() {
                cancel.push(j.job);
            }
        });
    }
    for j in cancel {
        v.request(Request::Cancel(j));
    }
}
