//! gsnav-core: the navigator, environment-agnostic (no simulator code at run time).
//!
//! Grid algorithms, each matching the library the 3DGSNav / L3MVN code uses, so results compare
//! one to one (see `scripts/reference/` and `core/tests/`):
//! - [`grid`]: the typed 2-D grid (cell size in metres, world origin) everything else uses.
//! - [`fmm`]: Fast Marching Method like scikit-fmm and the L3MVN planner's distance field.
//! - [`edt`]: exact Euclidean distance transform like `scipy.ndimage.distance_transform_edt`.
//! - [`dbscan`]: DBSCAN like scikit-learn's.
//! - [`watershed`]: marker watershed like `skimage.segmentation.watershed`.
//! - [`morphology`]: disk dilation like `skimage.morphology.binary_dilation(_, disk(r))`.
//! - [`npy`]: reading numpy `.npy` arrays.
//!
//! Inputs and outputs: [`observation`] (one posed RGB-D frame, from any source), [`action`]
//! (the agent's discrete actions), [`categories`] (ObjectNav target names).
//!
//! Perception (paper section 3.1): [`mapping`] (online Gaussian mapping), [`active`] (active
//! perception), [`exploration`] (the exploration map), [`frontiers`] (L3MVN frontiers and the
//! paper's clustering), [`trajectory`] (guidance trajectories), [`local_planner`] (the FMM
//! local planner).
//!
//! Planning and verification (paper sections 3.2-3.3): [`viewpoint`] (virtual viewpoints and
//! free-viewpoint optimisation), [`annotate`] (FPVs, BEV, composite X), [`policy`] (the planner
//! trait, the VLM client and prompts, `replay`, the offline `prior` / `nearest` / `random`),
//! [`detect`] (the semantic oracle with an error model, the JSON `http` detector), `yolox`
//! (YOLOX-nano through tract, `onnx` feature), [`verify`] (re-verification with render-only
//! view actions), [`sighting`] (targets seen beyond the depth range).
//!
//! [`navigator`]: the episode loop `Navigator::step(observation) -> action`, its config, its
//! serialisable events and sinks, its memory and the planning seam.

pub mod action;
pub mod active;
pub mod annotate;
pub mod categories;
pub mod dbscan;
pub mod detect;
pub mod edt;
pub mod exploration;
pub mod fmm;
pub mod frontiers;
pub mod grid;
pub mod local_planner;
pub mod mapping;
pub mod morphology;
pub mod navigator;
pub mod npy;
pub mod observation;
pub mod policy;
pub mod redact;
pub mod replay;
pub mod sighting;
pub mod trajectory;
pub mod verify;
pub mod viewpoint;
pub mod watershed;
#[cfg(feature = "onnx")]
pub mod yolox;

pub use action::Action;
pub use grid::{Grid, GridError};
pub use observation::Observation;
