//! gsnav-panels: the viewer's egui panels over one store of navigator events (filled from a
//! recording or live from the navigator's sink) and one time control (DESIGN.md, "Time
//! model"). Panels read the store and push commands; they never call the navigator and do no
//! file or network I/O.
//!
//! - [`store`]: the events of an episode by step, and its [`store::Timeline`].
//! - [`time`]: [`time::TimeControl`], which alone changes the current step, from commands
//!   applied once per frame.
//! - [`shortcuts`]: the keyboard shortcuts, declared once for buttons, menus and tooltips.

pub mod shortcuts;
pub mod store;
pub mod time;
