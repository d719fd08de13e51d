//! The timeline: play, pause, step, jump to planning steps and verifications, speed, and a
//! bar of the steps with their planning (blue) and verification (orange) marks; a click seeks.
//! Every control pushes a time command (the time model).

use crate::requests::{LiveCommand, Request};
use crate::shortcuts::tooltip;
use crate::time::TimeCommand;
use crate::viewer::Viewer;

fn command_button(ui: &mut egui::Ui, v: &mut Viewer, label: &str, command: TimeCommand) {
    let mut b = ui.button(label);
    if let Some(t) = tooltip(ui.ctx(), command) {
        b = b.on_hover_text(t);
    }
    if b.clicked() {
        v.time.push(command);
        v.follow_live = false;
    }
}

pub fn timeline_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    ui.horizontal(|ui| {
        command_button(ui, v, "|<", TimeCommand::First);
        command_button(ui, v, "<<", TimeCommand::PrevPlanning);
        command_button(ui, v, "<", TimeCommand::StepBack);
        command_button(ui, v, if v.time.playing() { "Pause" } else { "Play" }, TimeCommand::TogglePlay);
        command_button(ui, v, ">", TimeCommand::StepForward);
        command_button(ui, v, ">>", TimeCommand::NextPlanning);
        command_button(ui, v, ">|", TimeCommand::Last);
        command_button(ui, v, "next check", TimeCommand::NextVerification);
        ui.separator();
        let mut speed = v.time.speed_steps_per_s();
        if ui.add(egui::Slider::new(&mut speed, crate::time::MIN_SPEED..=crate::time::MAX_SPEED).logarithmic(true).text("steps/s")).changed() {
            v.time.push(TimeCommand::SetSpeed(speed));
        }
        ui.separator();
        let last = v.store.timeline().last().unwrap_or(0);
        ui.label(egui::RichText::new(format!("step {} / {last}", v.time.step())).monospace());
        if let Some(live) = v.live.clone() {
            ui.separator();
            ui.checkbox(&mut v.follow_live, "follow").on_hover_text("Show the newest step as the navigator takes it");
            match &live.ended {
                None => {
                    ui.label(if live.paused { "navigator paused" } else { "navigator running" });
                    if live.paused {
                        if ui.button("Resume").clicked() {
                            v.request(Request::Live(LiveCommand::Resume));
                        }
                        if ui.button("Step navigator").on_hover_text("Run one navigator step, then pause").clicked() {
                            v.request(Request::Live(LiveCommand::Step));
                        }
                    } else if ui.button("Pause navigator").clicked() {
                        v.request(Request::Live(LiveCommand::Pause));
                    }
                }
                Some(Ok(line)) => {
                    ui.label(format!("ended: {line}"));
                }
                Some(Err(e)) => {
                    ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("ended with an error: {e}"));
                }
            }
        }
    });
    steps_bar_ui(ui, v);
}

/// The steps as a bar; planning and verification steps marked; click or drag to seek.
fn steps_bar_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let width = ui.available_width();
    let (rect, response) = ui.allocate_exact_size(egui::vec2(width, 22.0), egui::Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 3.0, ui.visuals().extreme_bg_color);
    let tl = v.store.timeline();
    let (Some(first), Some(last)) = (tl.first(), tl.last()) else { return };
    let span = (last - first).max(1) as f32;
    let x_of = |s: u32| rect.left() + 6.0 + (rect.width() - 12.0) * (s - first) as f32 / span;
    for &s in &tl.planning {
        painter.line_segment([egui::pos2(x_of(s), rect.top() + 2.0), egui::pos2(x_of(s), rect.center().y)], (2.0, egui::Color32::from_rgb(80, 140, 255)));
    }
    for &s in &tl.verification {
        painter.line_segment([egui::pos2(x_of(s), rect.center().y), egui::pos2(x_of(s), rect.bottom() - 2.0)], (2.0, egui::Color32::from_rgb(255, 150, 40)));
    }
    let x = x_of(v.time.step().clamp(first, last));
    painter.line_segment([egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())], (3.0, ui.visuals().strong_text_color()));
    if let Some(p) = response.interact_pointer_pos()
        && (response.clicked() || response.dragged())
    {
        let t = ((p.x - rect.left() - 6.0) / (rect.width() - 12.0)).clamp(0.0, 1.0);
        v.time.push(TimeCommand::Seek(first + (t * span).round() as u32));
        v.follow_live = false;
    }
    response.on_hover_text("Steps: planning steps in blue, verifications in orange; click to seek");
}
