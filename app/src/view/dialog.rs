//! The app's own file dialog (no desktop portal needed): a folder's subfolders and `.mcap`
//! recordings, a path field, up; picking a recording opens it.

use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct FileDialog {
    pub dir: PathBuf,
    pub typed: String,
    pub error: Option<String>,
}

impl FileDialog {
    /// Starts in the folder of `near` (a file open), else the working folder.
    #[must_use]
    pub fn new(near: Option<&Path>) -> Self {
        let dir = near.and_then(|p| if p.is_dir() { Some(p.to_path_buf()) } else { p.parent().map(Path::to_path_buf) }).filter(|d| d.is_dir());
        let dir = dir.or_else(|| std::env::current_dir().ok()).unwrap_or_else(|| PathBuf::from("."));
        Self { typed: dir.display().to_string(), dir, error: None }
    }

    /// The recordings in the folder, by name.
    #[must_use]
    pub fn recordings(&self) -> Vec<PathBuf> {
        self.entries().into_iter().filter(|p| p.is_file()).collect()
    }

    fn entries(&self) -> Vec<PathBuf> {
        let Ok(rd) = std::fs::read_dir(&self.dir) else { return Vec::new() };
        let mut v: Vec<PathBuf> = rd
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir() && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')) || p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        v.sort_by_key(|p| (!p.is_dir(), p.file_name().map(|n| n.to_string_lossy().to_lowercase())));
        v
    }

    /// Draws the dialog; returns the file picked, and false once it is closed.
    pub fn ui(&mut self, ctx: &egui::Context) -> (Option<PathBuf>, bool) {
        let mut open = true;
        let mut picked = None;
        egui::Window::new("Open a recording").open(&mut open).default_size([460.0, 420.0]).collapsible(false).show(ctx, |ui| {
            ui.horizontal(|ui| {
                if ui.button("up").clicked()
                    && let Some(p) = self.dir.parent()
                {
                    self.dir = p.to_path_buf();
                    self.typed = self.dir.display().to_string();
                }
                let r = ui.add(egui::TextEdit::singleline(&mut self.typed).desired_width(320.0));
                if r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                    let p = PathBuf::from(self.typed.trim());
                    if p.is_dir() {
                        self.dir = p;
                        self.error = None;
                    } else if p.is_file() {
                        picked = Some(p);
                    } else {
                        self.error = Some(format!("{} does not exist", p.display()));
                    }
                }
            });
            if let Some(e) = &self.error {
                ui.colored_label(egui::Color32::from_rgb(230, 80, 80), e);
            }
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| {
                let entries = self.entries();
                if entries.is_empty() {
                    ui.weak("no folders or .mcap recordings here");
                }
                for p in entries {
                    let name = p.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                    if p.is_dir() {
                        if ui.selectable_label(false, format!("[dir] {name}")).clicked() {
                            self.typed = p.display().to_string();
                            self.dir = p;
                        }
                    } else {
                        let size = std::fs::metadata(&p).map_or(0, |m| m.len());
                        if ui.selectable_label(false, format!("{name}  ({:.1} MB)", size as f64 / 1e6)).clicked() {
                            picked = Some(p);
                        }
                    }
                }
            });
        });
        (picked.clone(), open && picked.is_none())
    }
}
