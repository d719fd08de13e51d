//! One posed RGB-D(+labels) observation, the shape every source hands the navigator in:
//! the simulator, real RGB-D sequences, a recording being replayed.

use crate::mapping::RgbdFrame;
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::image::{Image, Rgb8};
use nalgebra::Isometry3;

/// One observation: 8-bit RGB, depth in metres along the optical axis (0 = invalid), optional
/// instance labels, all of the intrinsics' size; the camera pose uses OpenCV axes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observation {
    pub rgb: Image<Rgb8>,
    pub depth_m: Image<f32>,
    /// Instance id per pixel, when the source has one.
    pub semantic: Option<Image<u32>>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f32>,
}

impl Observation {
    /// The instance labels as a slice, when present.
    #[must_use]
    pub fn semantic_data(&self) -> Option<&[u32]> {
        self.semantic.as_ref().map(|s| s.data.as_slice())
    }

    /// The camera's floor position (x, z) in metres.
    #[must_use]
    pub fn agent_xz_m(&self) -> [f64; 2] {
        crate::navigator::agent_xz_of(&self.world_from_camera)
    }
}

/// The 8-bit colour as linear [0, 1] floats, as the mapper takes it (the one u8 -> f32
/// conversion of an observation).
impl From<&Observation> for RgbdFrame {
    fn from(obs: &Observation) -> Self {
        Self {
            rgb: obs.rgb.data.iter().map(|p| p.map(|c| f32::from(c) / 255.0)).collect(),
            depth_m: obs.depth_m.data.clone(),
            semantic: obs.semantic.as_ref().map(|s| s.data.clone()),
            intrinsics: obs.intrinsics,
            world_from_camera: obs.world_from_camera,
        }
    }
}
