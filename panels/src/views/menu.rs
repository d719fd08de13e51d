//! The menu bar: open a recording, save a live episode, the live navigator's controls, the
//! layout, and the timeline's commands with their shortcuts.

use crate::requests::{LiveCommand, Request};
use crate::shortcuts::SHORTCUTS;
use crate::viewer::{Viewer, default_layout};

pub fn menu_bar_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open...").clicked() {
                v.request(Request::OpenDialog);
                ui.close();
            }
            ui.horizontal(|ui| {
                let label = ui.label("path");
                let edit = ui.add(egui::TextEdit::singleline(&mut v.open_path).hint_text("rec.mcap or a folder").desired_width(220.0)).labelled_by(label.id);
                let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if (ui.button("Open").clicked() || enter) && !v.open_path.trim().is_empty() {
                    v.request(Request::Open(v.open_path.trim().to_string()));
                    ui.close();
                }
            });
            ui.separator();
            ui.add_enabled_ui(!v.store.is_empty(), |ui| {
                ui.horizontal(|ui| {
                    let label = ui.label("save as");
                    ui.add(egui::TextEdit::singleline(&mut v.save_path).desired_width(220.0)).labelled_by(label.id);
                    if ui.button("Save recording").on_hover_text("Write the episode in view as an MCAP recording (never over an existing file)").clicked() {
                        v.request(Request::SaveRecording(v.save_path.trim().to_string()));
                        ui.close();
                    }
                });
            });
        });
        ui.menu_button("Timeline", |ui| {
            for s in &SHORTCUTS {
                if ui.add(egui::Button::new(s.what).shortcut_text(ui.ctx().format_shortcut(&s.keys))).clicked() {
                    v.time.push(s.command);
                }
            }
        });
        if v.live.is_some() {
            ui.menu_button("Navigator", |ui| {
                for (label, c) in [("Pause", LiveCommand::Pause), ("Resume", LiveCommand::Resume), ("Step", LiveCommand::Step), ("Stop", LiveCommand::Stop)] {
                    if ui.button(label).clicked() {
                        v.request(Request::Live(c));
                    }
                }
            });
        }
        ui.menu_button("Layout", |ui| {
            if ui.button("Reset layout").clicked() {
                v.tree = default_layout();
                ui.close();
            }
        });
        ui.separator();
        let title = if v.source.name.is_empty() { "no episode open (File > Open, or drop an .mcap here)".to_string() } else { v.source.name.clone() };
        ui.label(egui::RichText::new(title).strong());
        for (k, val) in v.source.meta.iter().take(4) {
            ui.weak(format!("{k}: {val}"));
        }
        if v.source.live {
            ui.colored_label(egui::Color32::from_rgb(220, 60, 60), "LIVE");
        }
    });
}
