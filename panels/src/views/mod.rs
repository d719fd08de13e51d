//! One module per panel; each draws from the viewer's store at the current step and pushes
//! time commands or requests, nothing else.

pub mod bev;
pub mod fpv;
pub mod menu;
pub mod messages;
pub mod metrics;
pub mod observations;
pub mod optimiser;
pub mod prompt;
#[cfg(feature = "gpu")]
pub mod splat_gpu;
pub mod splat_view;
pub mod timeline;
pub mod verify;

/// The colour of frontier `id` in every panel (the selected one is drawn brighter).
#[must_use]
pub fn frontier_colour(id: usize, selected: bool) -> egui::Color32 {
    const PALETTE: [[u8; 3]; 8] = [[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60]];
    let [r, g, b] = PALETTE[id % PALETTE.len()];
    if selected { egui::Color32::from_rgb(255, 255, 0) } else { egui::Color32::from_rgb(r, g, b) }
}

/// A line of placeholder text for a panel that has nothing at this step.
pub fn empty_ui(ui: &mut egui::Ui, text: &str) {
    ui.centered_and_justified(|ui| ui.weak(text));
}
