//! gsnav-renderer: Gaussian splats in, pixels (and later gradients) out.
//!
//! - [`gaussians`]: the Gaussian set (structure of arrays) and its validation.
//! - [`camera`]: pinhole, the paper's panorama and orthographic top-down cameras.
//! - [`raster`]: the tiled, multithreaded CPU rasteriser following gsplat's conventions.
//! - [`scatter`]: its splat-order path for small images (identical images, no tile lists).
//! - [`reference`]: a deliberately plain single-threaded renderer used as a speed baseline.
//! - [`ply`]: INRIA-layout PLY reading and writing.

pub mod backward;
pub mod camera;
pub mod data;
pub mod gaussians;
pub mod image;
pub mod loss;
pub mod math;
pub mod optim;
pub mod ply;
pub mod raster;
pub mod reference;
pub mod scatter;
pub mod sh;

pub use camera::{Camera, Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera};
pub use gaussians::GaussianSet;
pub use image::Image;
pub use raster::{PreparedGaussians, Rasteriser, RenderOptions, RenderOutput, render, render_into, render_prepared_into};
