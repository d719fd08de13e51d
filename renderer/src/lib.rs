//! gsnav-renderer: Gaussian splats in, pixels and gradients out (CPU; a GPU backend later).
//!
//! - [`gaussians`]: the Gaussian set (structure of arrays) and its validation.
//! - [`camera`]: pinhole, the paper's panorama and orthographic top-down cameras.
//! - [`raster`]: the tiled, multithreaded CPU rasteriser following gsplat's conventions.
//! - [`scatter`]: its splat-order path for small pinhole images (identical images, a tape for
//!   the backward pass).
//! - [`backward`]: gradients with respect to the camera pose and the Gaussian parameters.
//! - [`loss`]: image losses with gradients (SSIM, L1 / L2, PSNR, the paper's backend loss L_g).
//! - [`optim`]: Adam for camera poses and Gaussians.
//! - [`reference`](mod@reference): a deliberately plain single-threaded renderer, the speed baseline.
//! - [`ply`]: INRIA-layout PLY reading and writing; [`sh`]: spherical harmonics;
//!   [`image`]: shared images; [`math`]: small numeric helpers; [`data`]: locating the
//!   third-party data.

pub mod backward;
pub mod camera;
pub mod data;
pub mod gaussians;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod image;
pub mod loss;
pub mod math;
pub mod optim;
pub mod pixels;
pub mod ply;
pub mod raster;
pub mod reference;
pub mod scatter;
pub mod sh;

pub use camera::{Camera, Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera};
pub use gaussians::GaussianSet;
pub use image::Image;
pub use raster::{PreparedGaussians, Rasteriser, RenderOptions, RenderOutput, render, render_into, render_prepared_into};
