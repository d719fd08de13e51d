//! Images to egui textures, loaded once per key (a step and what the image is), so panels can
//! ask for a texture every frame without re-uploading it.

use egui::{ColorImage, TextureHandle, TextureOptions};
use gsnav_renderer::image::{Image, Rgb8};
use std::collections::HashMap;

/// Textures by key; the viewer clears it when the store changes.
#[derive(Default)]
pub struct Textures {
    by_key: HashMap<String, TextureHandle>,
}

impl std::fmt::Debug for Textures {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Textures({})", self.by_key.len())
    }
}

impl Textures {
    /// The texture for `key`, made from `make` the first time.
    pub fn get(&mut self, ctx: &egui::Context, key: &str, make: impl FnOnce() -> ColorImage) -> TextureHandle {
        self.by_key.entry(key.to_string()).or_insert_with(|| ctx.load_texture(key, make(), TextureOptions::NEAREST)).clone()
    }

    /// The texture of `key`, if made already (to skip the work of making it).
    #[must_use]
    pub fn cached(&self, key: &str) -> Option<TextureHandle> {
        self.by_key.get(key).cloned()
    }

    /// Replaces the texture of `key` (a view re-rendered in place).
    pub fn set(&mut self, ctx: &egui::Context, key: &str, image: ColorImage) -> TextureHandle {
        match self.by_key.get_mut(key) {
            Some(t) => {
                t.set(image, TextureOptions::LINEAR);
                t.clone()
            }
            None => self.get(ctx, key, || image),
        }
    }

    pub fn clear(&mut self) {
        self.by_key.clear();
    }
}

/// An 8-bit RGB image as an egui image.
#[must_use]
pub fn rgb8(image: &Image<Rgb8>) -> ColorImage {
    let bytes: Vec<u8> = image.data.iter().flatten().copied().collect();
    ColorImage::from_rgb([image.width as usize, image.height as usize], &bytes)
}

/// Colours in [0, 1] (a render's output) as an egui image.
#[must_use]
pub fn colour(width: u32, height: u32, colour: &[[f32; 3]]) -> ColorImage {
    let bytes: Vec<u8> = colour.iter().flat_map(|&c| gsnav_renderer::image::colour_to_rgb8(c)).collect();
    ColorImage::from_rgb([width as usize, height as usize], &bytes)
}

/// Depth in metres as a grey ramp (near white, `far_m` and beyond black, invalid dark red).
#[must_use]
pub fn depth(width: u32, height: u32, depth_m: &[f32], far_m: f32) -> ColorImage {
    let bytes: Vec<u8> = depth_m
        .iter()
        .flat_map(|&d| {
            if d.is_finite() && d > 0.0 {
                let v = ((1.0 - (d / far_m).min(1.0)) * 255.0) as u8;
                [v, v, v]
            } else {
                [60, 0, 0]
            }
        })
        .collect();
    ColorImage::from_rgb([width as usize, height as usize], &bytes)
}

/// Instance ids as distinct colours (the renderer's `label_colour`; 0 gray).
#[must_use]
pub fn labels(width: u32, height: u32, ids: &[u32]) -> ColorImage {
    let bytes: Vec<u8> = ids.iter().flat_map(|&id| gsnav_renderer::image::label_colour(id)).collect();
    ColorImage::from_rgb([width as usize, height as usize], &bytes)
}

/// The scale that fits `size` into `avail` keeping its aspect ratio (never above `max_scale`).
#[must_use]
pub fn fit(size: egui::Vec2, avail: egui::Vec2, max_scale: f32) -> egui::Vec2 {
    if size.x <= 0.0 || size.y <= 0.0 {
        return egui::Vec2::ZERO;
    }
    let s = (avail.x / size.x).min(avail.y / size.y).min(max_scale).max(0.05);
    size * s
}
