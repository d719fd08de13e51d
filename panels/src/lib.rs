//! gsnav-panels: the viewer's egui panels over one store of navigator events (filled from a
//! recording or live from the navigator's sink) and one time control (DESIGN.md, "Time
//! model"). Panels read the store and push commands or requests; they never call the
//! navigator and do no file or network I/O (the app carries out their [`requests`]).
//!
//! - [`store`]: the events of an episode by step, and its [`store::Timeline`].
//! - [`time`]: [`time::TimeControl`], which alone changes the current step, from commands
//!   applied once per frame.
//! - [`shortcuts`]: the keyboard shortcuts, declared once for buttons, menus and tooltips.
//! - [`map_cache`]: the Gaussian map at a step from the per-step deltas.
//! - [`viewer`]: the whole viewer (store, time, edits, the tile layout); [`views`] has one
//!   module per panel (`splat_view_ui`, `bev_ui`, `fpv_gallery_ui`, `optimiser_ui`,
//!   `prompt_ui`, `compare_ui`, `verify_ui`, `observations_ui`, `metrics_ui`, `timeline_ui`).
//! - [`edits`] and [`requests`]: a planning step's edits, and what panels ask of the app.

pub mod edits;
pub mod images;
pub mod map_cache;
pub mod requests;
pub mod shortcuts;
pub mod store;
pub mod time;
pub mod viewer;
pub mod views;

pub use requests::{Reply, Request};
pub use viewer::Viewer;
