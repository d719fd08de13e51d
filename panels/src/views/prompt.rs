//! Prompt and answers: the composite X and the prompt as sent, the prompt template to edit,
//! the unobserved colour and the annotations, the planners to re-ask (two configurations, A
//! and B), and any two answers side by side with their differences marked.

use super::{empty_ui, frontier_colour};
use crate::edits::UNOBSERVED_COLOURS;
use crate::requests::{PlannerChoice, Slot};
use crate::viewer::Viewer;
use egui::{Color32, RichText};
use gsnav_core::navigator::NavEvent;
use gsnav_core::policy::PlannerAnswer;
use gsnav_core::replay::{Comparison, WordDiff};

/// Which answer a side of the comparison shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Recorded,
    Slot(Slot),
}

pub fn prompt_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let Some(step) = v.planning_step_in_force() else {
        return empty_ui(ui, "no planning step yet");
    };
    let (composite, sent) = v
        .store
        .events_at(step)
        .iter()
        .find_map(|e| if let NavEvent::Composite { image, prompt, .. } = e { Some((Some(image.clone()), prompt.clone())) } else { None })
        .unwrap_or((None, String::new()));
    let recorded: Option<PlannerAnswer> =
        v.store.events_at(step).iter().find_map(|e| if let NavEvent::Planned { answer, .. } = e { Some(answer.clone()) } else { None });
    let failed = v.store.events_at(step).iter().find_map(|e| if let NavEvent::PlannerFailed { error, .. } = e { Some(error.clone()) } else { None });
    if v.edits_for_current().is_none() {
        return;
    }
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        ui.heading(format!("planning step {step}"));
        let replay = v.edits.as_ref().and_then(|e| e.current_replay().cloned());
        egui::CollapsingHeader::new("composite X").default_open(true).show(ui, |ui| {
            let (key, img) = match (&replay, &composite) {
                (Some(r), _) => (format!("x_replay_{step}_{:p}", std::sync::Arc::as_ptr(r)), Some(r.composite.clone())),
                (None, Some(c)) => (format!("x_{step}"), Some(c.clone())),
                (None, None) => (String::new(), None),
            };
            match img {
                Some(img) => {
                    let tex = v.textures.get(ui.ctx(), &key, || crate::images::rgb8(&img));
                    let size = crate::images::fit(egui::vec2(img.width as f32, img.height as f32), egui::vec2(ui.available_width(), 420.0), 2.0);
                    ui.image((tex.id(), size));
                    if replay.is_some() {
                        ui.colored_label(Color32::from_rgb(120, 200, 255), "X as the edits make it");
                    }
                }
                None => {
                    ui.weak("no composite recorded at this step (the planner reads no images)");
                }
            }
        });
        egui::CollapsingHeader::new("prompt as sent").show(ui, |ui| {
            let text = replay.as_ref().map_or(sent.clone(), |r| r.prompt.clone());
            let mut shown = text.as_str();
            egui::ScrollArea::vertical().id_salt("prompt_sent_scroll").max_height(200.0).show(ui, |ui| {
                ui.add(egui::TextEdit::multiline(&mut shown).desired_rows(6).desired_width(f32::INFINITY).font(egui::TextStyle::Monospace));
            });
        });
        edits_ui(ui, v);
        planners_ui(ui, v);
        if let Some(f) = &failed {
            ui.colored_label(Color32::from_rgb(230, 80, 80), format!("the planner failed at this step (the nearest frontier was taken): {f}"));
        }
        compare_ui(ui, v, recorded.as_ref());
        branch_ui(ui, v);
    });
}

/// Saves the edited step as a branch recording of the open file (the parent's steps up to it,
/// this step's inputs, views, X and, when asked, the newest answer replaced).
fn branch_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let Some(e) = v.edits.as_ref() else { return };
    let Some(output) = e.current_replay().cloned() else { return };
    let (step, edits) = (e.step, e.replay_edits());
    let answer = [Slot::B, Slot::A].iter().find_map(|s| e.answers.get(s).and_then(|(_, r)| r.as_ref().ok().cloned()));
    ui.separator();
    ui.horizontal(|ui| {
        let label = ui.label("branch file");
        ui.add(egui::TextEdit::singleline(&mut v.branch_path).desired_width(200.0).id_salt("branch_path")).labelled_by(label.id);
        if ui
            .button("Save branch")
            .on_hover_text("A recording of the parent's steps up to this one, with this step as edited (never over an existing file)")
            .clicked()
        {
            let path = v.branch_path.trim().to_string();
            v.request(crate::requests::Request::SaveBranch { path, step, edits, output, answer });
        }
    });
}

fn edits_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    let mut rerender = false;
    let recorded_annotation = v.planning_step_in_force().and_then(|s| {
        v.store.events_at(s).iter().find_map(|e| if let NavEvent::PlanningInputs { inputs, .. } = e { Some(inputs.settings.annotation) } else { None })
    });
    let Some(e) = v.edits.as_mut() else { return };
    egui::CollapsingHeader::new("edit the prompt template").id_salt("prompt_template").show(ui, |ui| match &mut e.prompt {
        Some(p) => {
            ui.weak(format!("template '{}' (placeholders such as {{target}} are filled by the seam)", p.name));
            egui::ScrollArea::vertical().id_salt("prompt_editor_scroll").max_height(260.0).show(ui, |ui| {
                ui.add(
                    egui::TextEdit::multiline(&mut p.text)
                        .desired_rows(12)
                        .desired_width(f32::INFINITY)
                        .font(egui::TextStyle::Monospace)
                        .id_salt("prompt_editor"),
                );
            });
            ui.horizontal(|ui| {
                if ui.button("Re-render with this prompt").clicked() {
                    rerender = true;
                }
                if ui.button("Restore the recorded template").clicked() {
                    e.prompt.clone_from(&e.recorded_prompt);
                    rerender = true;
                }
            });
        }
        None => {
            ui.weak("the planner of this step reads no prompt");
        }
    });
    ui.horizontal_wrapped(|ui| {
        ui.label("unobserved colour");
        let current = e.unobserved.or(recorded_annotation.map(|a| a.unobserved_colour));
        for (n, c) in UNOBSERVED_COLOURS {
            if ui.selectable_label(current == Some(c), n).clicked() {
                e.unobserved = Some(c);
                rerender = true;
            }
        }
        let mut rgb = current.flatten().unwrap_or([128, 0, 128]);
        if ui.color_edit_button_srgb(&mut rgb).on_hover_text("Any colour").changed() {
            e.unobserved = Some(Some(rgb));
            rerender = true;
        }
    });
    if let Some(rec) = recorded_annotation {
        egui::CollapsingHeader::new("annotations").show(ui, |ui| {
            let mut a = e.annotation.unwrap_or(rec);
            let before = a;
            ui.checkbox(&mut a.gaze_point, "gaze point");
            ui.checkbox(&mut a.frontier_labels, "frontier ids");
            ui.checkbox(&mut a.history_trajectory, "history trajectory");
            ui.checkbox(&mut a.agent_marker, "agent pose");
            ui.checkbox(&mut a.guidance_trajectories, "guidance trajectories");
            ui.checkbox(&mut a.sighting_rays, "sighting rays");
            ui.checkbox(&mut a.context_rays, "context rays");
            if a != before {
                e.annotation = Some(a);
                rerender = true;
            }
        });
    }
    if let Some(err) = &e.replay_error {
        ui.colored_label(Color32::from_rgb(230, 80, 80), format!("the replay failed: {err}"));
    }
    ui.horizontal(|ui| {
        if ui.button("Re-render").on_hover_text("Re-render the FPVs, BEV and X with the edits").clicked() {
            rerender = true;
        }
        if ui.button("Reset edits").clicked() {
            let (step, prompt) = (e.step, e.recorded_prompt.clone());
            *e = crate::edits::StepEdits::new(step, prompt);
        }
    });
    if rerender {
        v.request_replay();
    }
}

fn planner_choice_ui(ui: &mut egui::Ui, id: &str, choice: &mut PlannerChoice) {
    egui::ComboBox::new(("planner", id), "planner").selected_text(choice.name()).show_ui(ui, |ui| {
        for c in [PlannerChoice::Prior, PlannerChoice::Nearest, PlannerChoice::Random] {
            let name = c.name();
            if ui.selectable_label(choice.name() == name, name).clicked() {
                *choice = c;
            }
        }
        if ui.selectable_label(matches!(choice, PlannerChoice::Vlm { .. }), "vlm").clicked() && !matches!(choice, PlannerChoice::Vlm { .. }) {
            *choice = PlannerChoice::Vlm { preset: "vllm".into(), url: String::new(), model: String::new(), api_key: String::new(), timeout_s: 60.0 };
        }
    });
}

/// A VLM's endpoint fields, under its row.
fn vlm_fields_ui(ui: &mut egui::Ui, id: &str, choice: &mut PlannerChoice) {
    let PlannerChoice::Vlm { preset, url, model, api_key, timeout_s } = choice else { return };
    ui.indent(("vlm_fields", id), |ui| {
        ui.horizontal_wrapped(|ui| {
            ui.label("preset");
            ui.add(egui::TextEdit::singleline(preset).desired_width(70.0).id_salt((id, "preset")));
            ui.label("model");
            ui.add(egui::TextEdit::singleline(model).desired_width(120.0).hint_text("preset's").id_salt((id, "model")));
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("URL");
            ui.add(egui::TextEdit::singleline(url).desired_width(220.0).hint_text("preset's").id_salt((id, "url")));
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("API key");
            ui.add(egui::TextEdit::singleline(api_key).password(true).desired_width(140.0).hint_text("or the preset's variable").id_salt((id, "key")))
                .on_hover_text("Kept in memory only: never saved, recorded or logged");
            ui.add(egui::DragValue::new(timeout_s).range(1.0..=600.0).suffix(" s timeout"));
        });
    });
}

fn planners_ui(ui: &mut egui::Ui, v: &mut Viewer) {
    ui.separator();
    ui.label(RichText::new("re-ask").strong());
    let mut ask = Vec::new();
    for slot in [Slot::A, Slot::B] {
        let choice = match slot {
            Slot::A => &mut v.planners.a,
            Slot::B => &mut v.planners.b,
        };
        ui.horizontal(|ui| {
            ui.label(RichText::new(slot.label()).strong());
            if ui.button(format!("Ask {}", slot.label())).clicked() {
                ask.push(slot);
            }
            planner_choice_ui(ui, slot.label(), choice);
        });
        vlm_fields_ui(ui, slot.label(), choice);
    }
    for slot in ask {
        v.request_ask(slot);
    }
}

fn answer_of<'a>(v: &'a Viewer, recorded: Option<&'a PlannerAnswer>, side: Side) -> Option<(String, &'a PlannerAnswer, Option<f64>)> {
    match side {
        Side::Recorded => recorded.map(|a| ("recorded".to_string(), a, None)),
        Side::Slot(s) => v
            .edits
            .as_ref()?
            .answers
            .get(&s)
            .and_then(|(label, r)| r.as_ref().ok().map(|t| (format!("{} ({label})", s.label()), &t.answer, Some(t.latency_ms)))),
    }
}

/// Two answers side by side: choice, confidence, latency, each frontier's words and score,
/// the reasoning as a word diff, and every difference in a line.
pub fn compare_ui(ui: &mut egui::Ui, v: &mut Viewer, recorded: Option<&PlannerAnswer>) {
    ui.separator();
    ui.label(RichText::new("answers").strong());
    if let Some(e) = &v.edits {
        for (slot, (label, r)) in &e.answers {
            if let Err(err) = r {
                ui.colored_label(Color32::from_rgb(230, 80, 80), format!("{} ({label}) failed: {err}", slot.label()));
            }
        }
    }
    let has = |s: Slot| v.edits.as_ref().is_some_and(|e| e.answers.get(&s).is_some_and(|(_, r)| r.is_ok()));
    let (left, right) = match (has(Slot::A), has(Slot::B)) {
        (true, true) => (Side::Slot(Slot::A), Side::Slot(Slot::B)),
        (true, false) => (Side::Recorded, Side::Slot(Slot::A)),
        (false, true) => (Side::Recorded, Side::Slot(Slot::B)),
        (false, false) => (Side::Recorded, Side::Recorded),
    };
    let a = answer_of(v, recorded, left);
    let b = answer_of(v, recorded, right).filter(|_| right != left);
    match (a, b) {
        (Some((al, a, alat)), Some((bl, b, blat))) => {
            let c = Comparison::new(&al, a, alat, &bl, b, blat);
            comparison_ui(ui, &c, v.selected_frontier);
        }
        (Some((al, a, _)), None) => {
            ui.label(format!("{al}: {} chose frontier {}", a.planner, a.chosen_frontier.map_or("none".into(), |f| f.to_string())));
            ui.label(&a.reasoning);
            ui.weak("ask A or B to compare an answer with this one");
        }
        _ => {
            ui.weak("no answer recorded at this step");
        }
    }
}

fn comparison_ui(ui: &mut egui::Ui, c: &Comparison, selected: Option<usize>) {
    let red = Color32::from_rgb(230, 90, 90);
    let green = Color32::from_rgb(90, 200, 110);
    egui::Grid::new("comparison").striped(true).num_columns(3).show(ui, |ui| {
        ui.label("");
        ui.label(RichText::new(&c.a_label).strong());
        ui.label(RichText::new(&c.b_label).strong());
        ui.end_row();
        ui.label("planner");
        ui.label(&c.a_planner);
        ui.label(&c.b_planner);
        ui.end_row();
        let differ = c.a_chosen != c.b_chosen;
        ui.label("chosen frontier");
        for ch in [c.a_chosen, c.b_chosen] {
            let t = ch.map_or("none".to_string(), |f| f.to_string());
            let colour = ch.map_or(Color32::GRAY, |f| frontier_colour(f, selected == Some(f)));
            ui.label(RichText::new(if differ { format!("{t} (differs)") } else { t }).color(colour).strong());
        }
        ui.end_row();
        ui.label("confidence");
        ui.label(c.a_confidence.map_or("-".into(), |x| format!("{x:.2}")));
        ui.label(c.b_confidence.map_or("-".into(), |x| format!("{x:.2}")));
        ui.end_row();
        ui.label("latency");
        ui.label(c.a_latency_ms.map_or("-".into(), |x| format!("{x:.0} ms")));
        ui.label(c.b_latency_ms.map_or("-".into(), |x| format!("{x:.0} ms")));
        ui.end_row();
        for row in &c.frontiers {
            let changed = row.a != row.b;
            ui.label(RichText::new(format!("frontier {}", row.frontier_id)).color(frontier_colour(row.frontier_id, selected == Some(row.frontier_id))));
            for side in [&row.a, &row.b] {
                let t = side.as_ref().map_or("-".to_string(), |(d, s)| format!("{}{d}", s.map_or(String::new(), |s| format!("[{s:.0}] "))));
                ui.label(if changed { RichText::new(t).color(Color32::from_rgb(240, 200, 90)) } else { RichText::new(t) });
            }
            ui.end_row();
        }
    });
    ui.label(RichText::new("reasoning (word diff)").strong());
    ui.horizontal_wrapped(|ui| {
        ui.spacing_mut().item_spacing.x = 4.0;
        for d in &c.reasoning_diff {
            match d {
                WordDiff::Same(t) => {
                    ui.label(t);
                }
                WordDiff::Removed(t) => {
                    ui.label(RichText::new(t).color(red).strikethrough());
                }
                WordDiff::Added(t) => {
                    ui.label(RichText::new(t).color(green).underline());
                }
            }
        }
    });
    if c.differences.is_empty() {
        ui.label("the two answers are the same");
    } else {
        ui.label(RichText::new("differences").strong());
        for d in &c.differences {
            ui.label(format!("- {d}"));
        }
    }
}
