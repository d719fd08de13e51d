//! The timeline's keyboard shortcuts, declared once: the viewer reads them from the input,
//! and buttons, menus and tooltips name them from here.

use crate::time::TimeCommand;
use egui::{Key, KeyboardShortcut, Modifiers};

/// A key (with modifiers) and the command it pushes.
#[derive(Clone, Copy, Debug)]
pub struct Shortcut {
    pub command: TimeCommand,
    pub keys: KeyboardShortcut,
    /// What it does, for menus and tooltips.
    pub what: &'static str,
}

const fn shortcut(command: TimeCommand, modifiers: Modifiers, key: Key, what: &'static str) -> Shortcut {
    Shortcut { command, keys: KeyboardShortcut::new(modifiers, key), what }
}

/// Every timeline shortcut. Shift is checked before the plain keys: a shortcut with more
/// modifiers comes first, so Shift+Right is not also read as Right.
pub const SHORTCUTS: [Shortcut; 11] = [
    shortcut(TimeCommand::NextPlanning, Modifiers::SHIFT, Key::ArrowRight, "Next planning step"),
    shortcut(TimeCommand::PrevPlanning, Modifiers::SHIFT, Key::ArrowLeft, "Previous planning step"),
    shortcut(TimeCommand::NextVerification, Modifiers::SHIFT, Key::ArrowDown, "Next verification"),
    shortcut(TimeCommand::PrevVerification, Modifiers::SHIFT, Key::ArrowUp, "Previous verification"),
    shortcut(TimeCommand::TogglePlay, Modifiers::NONE, Key::Space, "Play / pause"),
    shortcut(TimeCommand::StepForward, Modifiers::NONE, Key::ArrowRight, "Step forward"),
    shortcut(TimeCommand::StepBack, Modifiers::NONE, Key::ArrowLeft, "Step back"),
    shortcut(TimeCommand::First, Modifiers::NONE, Key::Home, "First step"),
    shortcut(TimeCommand::Last, Modifiers::NONE, Key::End, "Last step"),
    shortcut(TimeCommand::Faster, Modifiers::NONE, Key::Plus, "Play faster"),
    shortcut(TimeCommand::Slower, Modifiers::NONE, Key::Minus, "Play slower"),
];

/// The shortcut of `command`, if it has one.
#[must_use]
pub fn shortcut_for(command: TimeCommand) -> Option<&'static Shortcut> {
    SHORTCUTS.iter().find(|s| s.command == command)
}

/// A tooltip: what the command does and its keys as this platform writes them.
#[must_use]
pub fn tooltip(ctx: &egui::Context, command: TimeCommand) -> Option<String> {
    shortcut_for(command).map(|s| format!("{} ({})", s.what, ctx.format_shortcut(&s.keys)))
}

/// The commands of the shortcuts pressed this frame (each key press consumed once).
#[must_use]
pub fn commands_from_keys(ctx: &egui::Context) -> Vec<TimeCommand> {
    ctx.input_mut(|input| SHORTCUTS.iter().filter(|s| input.consume_shortcut(&s.keys)).map(|s| s.command).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn press(ctx: &egui::Context, key: Key, modifiers: Modifiers) -> Vec<TimeCommand> {
        let input =
            egui::RawInput { events: vec![egui::Event::Key { key, physical_key: None, pressed: true, repeat: false, modifiers }], ..egui::RawInput::default() };
        let mut commands = Vec::new();
        let _ = ctx.run_ui(input, |ui| commands = commands_from_keys(ui.ctx()));
        commands
    }

    #[test]
    fn keys_push_their_commands_once() {
        let ctx = egui::Context::default();
        assert_eq!(press(&ctx, Key::ArrowRight, Modifiers::NONE), vec![TimeCommand::StepForward]);
        assert_eq!(press(&ctx, Key::ArrowRight, Modifiers::SHIFT), vec![TimeCommand::NextPlanning]);
        assert_eq!(press(&ctx, Key::Space, Modifiers::NONE), vec![TimeCommand::TogglePlay]);
        assert_eq!(press(&ctx, Key::Q, Modifiers::NONE), vec![]);
    }

    #[test]
    fn every_shortcut_is_distinct_and_named() {
        let ctx = egui::Context::default();
        for (i, a) in SHORTCUTS.iter().enumerate() {
            assert!(SHORTCUTS[i + 1..].iter().all(|b| b.command != a.command && b.keys != a.keys), "{a:?} twice");
            let tip = tooltip(&ctx, a.command).unwrap_or_default();
            assert!(tip.starts_with(a.what) && tip.len() > a.what.len() + 3, "{tip}");
        }
        assert!(shortcut_for(TimeCommand::Seek(3)).is_none());
    }
}
