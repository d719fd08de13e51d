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

    /// What is wrong with an observation from outside (a service's client, a bag): images of
    /// other sizes than the intrinsics, non-positive focal lengths, a pose that is not finite.
    pub fn check(&self) -> Result<(), String> {
        let k = &self.intrinsics;
        if k.width == 0 || k.height == 0 || !(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite()) {
            return Err(format!("intrinsics {k:?}: a positive size and finite positive focal lengths are needed"));
        }
        let sizes = [("rgb", self.rgb.width, self.rgb.height), ("depth_m", self.depth_m.width, self.depth_m.height)]
            .into_iter()
            .chain(self.semantic.as_ref().map(|s| ("semantic", s.width, s.height)));
        for (name, w, h) in sizes {
            if (w, h) != (k.width, k.height) {
                return Err(format!("{name} is {w}x{h}, the intrinsics {}x{}", k.width, k.height));
            }
        }
        let p = &self.world_from_camera;
        if !p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err("world_from_camera is not finite".into());
        }
        Ok(())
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
