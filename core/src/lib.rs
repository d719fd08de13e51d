//! gsnav-core: the navigator's algorithms, environment-agnostic.
//!
//! Grid algorithms, each matching the library the 3DGSNav / L3MVN code uses, so results compare
//! one to one (see `scripts/reference/` and `core/tests/`):
//! - [`grid`]: the typed 2-D grid (cell size in metres, world origin) everything else uses.
//! - [`fmm`]: Fast Marching Method like scikit-fmm (`skfmm.distance`, second order, masks,
//!   several sources) and the L3MVN local planner's distance-from-goal field.
//! - [`edt`]: exact Euclidean distance transform like `scipy.ndimage.distance_transform_edt`.
//! - [`dbscan`]: DBSCAN like scikit-learn's, with a grid neighbour search.
//! - [`watershed`]: marker-based watershed like `skimage.segmentation.watershed`.
//! - [`morphology`]: disk dilation like `skimage.morphology.binary_dilation(_, disk(r))`.
//! - [`npy`]: reading numpy `.npy` arrays (habitat top-down grids, reference outputs).
//!
//! Perception (paper section 3.1):
//! - [`mapping`]: online Gaussian mapping from posed RGB-D frames (SplaTAM insertion, the
//!   paper's backend loss over a keyframe window, pruning).
//! - [`active`]: active perception from the panoramic opacity field.
//! - [`exploration`]: the exploration map (floor / obstacles / unknown) from top-down renders.
//! - [`frontiers`]: L3MVN frontiers, Chebyshev refinement, EDT + watershed clustering.
//! - [`trajectory`]: guidance trajectories with the paper's distance-transform cost.
//! - [`local_planner`]: the FMM local planner producing discrete actions.
//!
//! Planning (paper sections 3.2-3.3):
//! - [`viewpoint`]: virtual viewpoint initialisation and free-viewpoint optimisation.
//! - [`annotate`]: annotated FPVs, the BEV and the composite image X.
//! - [`policy`]: the planner trait and answer type, the OpenAI-compatible VLM client, prompts,
//!   and the offline planners (`prior`, `nearest`, `random`).
//! - [`detect`]: detectors (the semantic oracle with an error model).
//! - [`navigator`]: the episode loop, `Navigator::step(observation) -> action`.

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
pub mod sighting;
pub mod trajectory;
pub mod watershed;
#[cfg(feature = "onnx")]
pub mod yolox;
pub mod verify;
pub mod viewpoint;

pub use action::Action;
pub use grid::{Grid, GridError};
pub use observation::Observation;
