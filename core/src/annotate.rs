//! Structured visual prompts (paper section 3.3): annotated frontier FPVs, the annotated BEV and
//! the composite image X given to the planner.
//!
//! - FPV: unobserved pixels (rendered opacity below tau) painted in the configured colour
//!   (purple by default; black, gray or any RGB), and the gaze point (a red dot at the
//!   frontier's projection).
//! - BEV: the exploration map (free, obstacle, unknown), the agent's history trajectory in blue,
//!   its current position as a purple triangle pointing along its heading, each frontier's label
//!   and its guidance trajectory; [`draw_sightings_bev`] adds the detector's sightings beyond the
//!   depth range as dashed orange rays and [`draw_context_sightings_bev`] the other objects seen
//!   beyond it as thin teal rays labelled with their category (gsnav's additions).
//! - Composite X: the FPVs in a grid, each labelled with its frontier id, beside the BEV.
//!
//! Every annotation can be switched off (the paper's ablations).

use crate::Grid;
use crate::exploration::{CellClass, ExplorationMap};
use gsnav_renderer::image::{Image, Rgb8, colour_to_rgb8};

/// Named colours.
pub const RED: Rgb8 = [230, 30, 30];
pub const BLUE: Rgb8 = [40, 90, 230];
pub const PURPLE: Rgb8 = [150, 40, 190];
pub const GREEN: Rgb8 = [40, 170, 70];
pub const WHITE: Rgb8 = [255, 255, 255];
pub const BLACK: Rgb8 = [0, 0, 0];
pub const GRAY: Rgb8 = [128, 128, 128];
pub const ORANGE: Rgb8 = [245, 140, 20];
pub const TEAL: Rgb8 = [0, 140, 150];

/// The unobserved colour from its config-file name: `purple` (the paper's), `black`, `gray` /
/// `grey` (the colours its appendix found VLMs misread), `white`, `#rrggbb`, or `none` (leave
/// the pixels as rendered). Case does not matter.
pub fn parse_unobserved_colour(name: &str) -> Result<Option<Rgb8>, String> {
    let n = name.trim().to_ascii_lowercase();
    let hex = |s: &str| u8::from_str_radix(s, 16).ok();
    match n.as_str() {
        "purple" => Ok(Some(PURPLE)),
        "black" => Ok(Some(BLACK)),
        "gray" | "grey" => Ok(Some(GRAY)),
        "white" => Ok(Some(WHITE)),
        "none" => Ok(None),
        _ => match n.strip_prefix('#') {
            Some(h) if h.len() == 6 && h.bytes().all(|b| b.is_ascii_hexdigit()) => match (hex(&h[0..2]), hex(&h[2..4]), hex(&h[4..6])) {
                (Some(r), Some(g), Some(b)) => Ok(Some([r, g, b])),
                _ => Err(format!("'{name}' is not a #rrggbb colour")),
            },
            Some(_) => Err(format!("'{name}' is not a #rrggbb colour (six hex digits)")),
            None => Err(format!("'{name}' is not a colour: use [r, g, b], purple, black, gray, white, #rrggbb or none")),
        },
    }
}

/// How the prompts name the unobserved colour to the VLM ("PURPLE pixels are space the robot
/// has not observed yet"): the name of a named colour in capitals, else its RGB; unpainted
/// pixels are left as rendered, which fades them toward the render's black background.
#[must_use]
pub fn unobserved_colour_name(colour: Option<Rgb8>) -> String {
    match colour {
        Some(PURPLE) => "PURPLE".into(),
        Some(BLACK) => "BLACK".into(),
        Some(GRAY) => "GRAY".into(),
        Some(WHITE) => "WHITE".into(),
        Some([r, g, b]) => format!("RGB({r}, {g}, {b})"),
        None => "DARK (unpainted, faded toward black)".into(),
    }
}

/// Serde for [`AnnotationConfig::unobserved_colour`]: writes an RGB array or `"none"`, reads
/// those and the names of [`parse_unobserved_colour`].
mod unobserved_colour_serde {
    use super::{Rgb8, parse_unobserved_colour};
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serialize, Serializer};

    // Serde's `with` hands the field by reference.
    #[allow(clippy::ref_option, clippy::trivially_copy_pass_by_ref)]
    pub fn serialize<S: Serializer>(colour: &Option<Rgb8>, s: S) -> Result<S::Ok, S::Error> {
        match colour {
            Some(rgb) => rgb.serialize(s),
            None => s.serialize_str("none"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Rgb8>, D::Error> {
        struct Colour;
        impl<'de> Visitor<'de> for Colour {
            type Value = Option<Rgb8>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an [r, g, b] array of 0-255 or a colour name (purple, black, gray, white, #rrggbb, none)")
            }
            fn visit_str<E: Error>(self, v: &str) -> Result<Self::Value, E> {
                parse_unobserved_colour(v).map_err(E::custom)
            }
            // JSON's null (what a derived `Option` wrote before).
            fn visit_none<E: Error>(self) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_unit<E: Error>(self) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut rgb = [0u8; 3];
                for (i, c) in rgb.iter_mut().enumerate() {
                    *c = seq.next_element()?.ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<u8>()?.is_some() {
                    return Err(A::Error::invalid_length(4, &self));
                }
                Ok(Some(rgb))
            }
        }
        d.deserialize_any(Colour)
    }
}

/// Which annotations are drawn, and how.
#[allow(clippy::struct_excessive_bools)] // one switch per annotation, as the paper's ablations
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnnotationConfig {
    /// Paint unobserved FPV pixels; `None` leaves them as rendered. In a config file an RGB
    /// array, a name (`"purple"`, `"black"`, `"gray"` / `"grey"`, `"white"`), `"#rrggbb"` or
    /// `"none"` ([`parse_unobserved_colour`]); the prompts name it ([`unobserved_colour_name`]).
    #[serde(with = "unobserved_colour_serde")]
    pub unobserved_colour: Option<Rgb8>,
    /// Rendered opacity below this is unobserved (paper: tau = 0.3).
    pub unobserved_below: f32,
    pub gaze_point: bool,
    pub gaze_radius_px: f32,
    pub history_trajectory: bool,
    pub agent_marker: bool,
    pub frontier_labels: bool,
    pub guidance_trajectories: bool,
    /// The detector's sightings beyond the depth range on the BEV ([`draw_sightings_bev`];
    /// gsnav's addition).
    pub sighting_rays: bool,
    /// Objects other than the target seen beyond the depth range (context sightings), labelled
    /// with their category ([`draw_context_sightings_bev`]; gsnav's addition).
    pub context_rays: bool,
    /// BEV pixels per map cell (integer upscaling).
    pub bev_scale: usize,
}

impl Default for AnnotationConfig {
    fn default() -> Self {
        Self {
            unobserved_colour: Some(PURPLE),
            unobserved_below: 0.3,
            gaze_point: true,
            gaze_radius_px: 4.0,
            history_trajectory: true,
            agent_marker: true,
            frontier_labels: true,
            guidance_trajectories: true,
            sighting_rays: true,
            context_rays: true,
            bev_scale: 2,
        }
    }
}

/// The largest gaze-point radius a config may ask for (FPV pixels).
pub const MAX_GAZE_RADIUS_PX: f32 = 64.0;

impl AnnotationConfig {
    /// The first value out of range, as (key, why): `unobserved_below` is an opacity in [0, 1],
    /// the gaze radius finite within [0, 64] px, `bev_scale` 1 to 16.
    #[must_use]
    pub fn first_invalid(&self) -> Option<(&'static str, String)> {
        if !(self.unobserved_below.is_finite() && (0.0..=1.0).contains(&self.unobserved_below)) {
            return Some(("annotation.unobserved_below", format!("{} must be an opacity in [0, 1]", self.unobserved_below)));
        }
        if !(self.gaze_radius_px.is_finite() && (0.0..=MAX_GAZE_RADIUS_PX).contains(&self.gaze_radius_px)) {
            return Some(("annotation.gaze_radius_px", format!("{} must be finite, 0 to {MAX_GAZE_RADIUS_PX} px", self.gaze_radius_px)));
        }
        if !(1..=16).contains(&self.bev_scale) {
            return Some(("annotation.bev_scale", format!("{} must be 1 to 16 pixels per map cell", self.bev_scale)));
        }
        None
    }
}

/// A 2-pixel outline of `bbox` (x0, y0, x1, y1 exclusive), clipped to the image.
pub fn outline_box(img: &mut Image<Rgb8>, bbox: [u32; 4], colour: Rgb8) {
    let (w, h) = (img.width, img.height);
    let [x0, y0, x1, y1] = [bbox[0].min(w), bbox[1].min(h), bbox[2].min(w), bbox[3].min(h)];
    if x1 <= x0 || y1 <= y0 {
        return;
    }
    for y in y0..y1 {
        for x in x0..x1 {
            if x < x0 + 2 || x + 2 >= x1 || y < y0 + 2 || y + 2 >= y1 {
                img.data[(y * w + x) as usize] = colour;
            }
        }
    }
}

/// An annotated first-person view of one frontier.
#[must_use]
pub fn annotate_fpv(width: u32, height: u32, colour: &[[f32; 3]], opacity: &[f32], gaze_px: Option<(f32, f32)>, config: &AnnotationConfig) -> Image<Rgb8> {
    let mut img = Image { width, height, data: colour.iter().map(|c| colour_to_rgb8(*c)).collect() };
    if let Some(c) = config.unobserved_colour {
        for (p, &a) in img.data.iter_mut().zip(opacity) {
            if a < config.unobserved_below {
                *p = c;
            }
        }
    }
    if config.gaze_point
        && let Some((u, v)) = gaze_px
    {
        fill_disc(&mut img, u, v, config.gaze_radius_px + 1.0, WHITE);
        fill_disc(&mut img, u, v, config.gaze_radius_px, RED);
    }
    img
}

fn fill_disc(img: &mut Image<Rgb8>, u: f32, v: f32, r: f32, c: Rgb8) {
    let (x0, x1) = ((u - r).floor().max(0.0) as u32, (u + r).ceil().max(0.0) as u32);
    let (y0, y1) = ((v - r).floor().max(0.0) as u32, (v + r).ceil().max(0.0) as u32);
    for y in y0..y1.min(img.height) {
        for x in x0..x1.min(img.width) {
            let (dx, dy) = (x as f32 + 0.5 - u, y as f32 + 0.5 - v);
            if dx * dx + dy * dy <= r * r
                && let Some(p) = img.get_mut(x, y)
            {
                *p = c;
            }
        }
    }
}

/// A frontier to label on the BEV.
#[derive(Clone, Debug, PartialEq)]
pub struct BevFrontier {
    pub id: usize,
    /// (row, col) in the exploration map.
    pub cell: (usize, usize),
    /// Its guidance trajectory, (row, col) cells.
    pub trajectory: Vec<(usize, usize)>,
}

/// The annotated bird's-eye view. Cells are (row, col) of the exploration map; the agent's
/// heading is the map angle of its forward direction (radians, atan2(row, col) convention, as
/// `exploration::heading_in_map_rad` gives it).
#[must_use]
pub fn annotate_bev(
    map: &ExplorationMap,
    history: &[(usize, usize)],
    agent: (usize, usize),
    heading_rad: f64,
    frontiers: &[BevFrontier],
    config: &AnnotationConfig,
) -> Image<Rgb8> {
    let classes: Grid<CellClass> = map.classes();
    let s = config.bev_scale.max(1);
    let (w, h) = (classes.width() * s, classes.height() * s);
    let mut img = Image::new(w as u32, h as u32, [128, 128, 128]);
    for r in 0..classes.height() {
        for c in 0..classes.width() {
            let colour = match classes[(r, c)] {
                CellClass::Traversable => [235, 235, 225],
                CellClass::Obstacle => [40, 40, 40],
                CellClass::Unknown => [128, 128, 128],
            };
            for dy in 0..s {
                for dx in 0..s {
                    img.data[(r * s + dy) * w + c * s + dx] = colour;
                }
            }
        }
    }
    let centre = |cell: (usize, usize)| ((cell.1 * s) as f32 + s as f32 / 2.0, (cell.0 * s) as f32 + s as f32 / 2.0);
    if config.guidance_trajectories {
        for f in frontiers {
            draw_polyline(&mut img, &f.trajectory.iter().map(|&c| centre(c)).collect::<Vec<_>>(), GREEN, s as f32 * 0.5);
        }
    }
    if config.history_trajectory {
        draw_polyline(&mut img, &history.iter().map(|&c| centre(c)).collect::<Vec<_>>(), BLUE, s as f32 * 0.75);
    }
    if config.frontier_labels {
        for f in frontiers {
            let (u, v) = centre(f.cell);
            fill_disc(&mut img, u, v, 3.0 * s as f32, RED);
            draw_number(&mut img, f.id, u + 3.5 * s as f32, v - 3.5 * s as f32, s.max(2) / 2 + 1, BLACK);
        }
    }
    if config.agent_marker {
        let (u, v) = centre(agent);
        draw_triangle(&mut img, u, v, heading_rad as f32, 5.0 * s as f32, PURPLE);
    }
    img
}

/// Draws sighting rays on a BEV made by [`annotate_bev`] with the same `config`: each ray is its
/// cells from the camera outward, dashed orange from the camera to the depth range (index
/// `near_len`), solid beyond it, where the target lies. `sighting_rays` off draws nothing.
pub fn draw_sightings_bev(img: &mut Image<Rgb8>, rays: &[(Vec<(usize, usize)>, usize)], config: &AnnotationConfig) {
    if !config.sighting_rays {
        return;
    }
    let s = config.bev_scale.max(1);
    let centre = |cell: (usize, usize)| ((cell.1 * s) as f32 + s as f32 / 2.0, (cell.0 * s) as f32 + s as f32 / 2.0);
    for (cells, near_len) in rays {
        for (k, c) in cells.iter().enumerate() {
            let (u, v) = centre(*c);
            if k >= *near_len {
                fill_disc(img, u, v, s as f32 * 0.9, ORANGE);
            } else if (k / 3) % 2 == 0 {
                fill_disc(img, u, v, s as f32 * 0.5, ORANGE);
            }
        }
    }
}

/// A context sighting as [`draw_context_sightings_bev`] draws it.
#[derive(Clone, Debug, PartialEq)]
pub struct ContextRay {
    /// Map cells from the camera outward.
    pub cells: Vec<(usize, usize)>,
    /// How many of them lie before the depth range.
    pub near_len: usize,
    /// The object's category, written at the far end.
    pub category: String,
}

/// Draws context sightings (objects other than the target seen beyond the depth range) on a
/// BEV made by [`annotate_bev`] with the same `config`: each ray is its cells from the camera
/// outward (as [`crate::sighting::Sighting::ray_cells`] gives them; the navigator does not stop
/// them at walls, as a sighting's cone does not), thin and dashed teal up to the depth range
/// (index `near_len`), solid beyond it, with its category written at its far end, moved down
/// (then up) past the labels already written so none covers another. `context_rays` off draws
/// nothing.
pub fn draw_context_sightings_bev(img: &mut Image<Rgb8>, rays: &[ContextRay], config: &AnnotationConfig) {
    if !config.context_rays {
        return;
    }
    let s = config.bev_scale.max(1);
    let centre = |cell: (usize, usize)| ((cell.1 * s) as f32 + s as f32 / 2.0, (cell.0 * s) as f32 + s as f32 / 2.0);
    for ray in rays {
        for (k, c) in ray.cells.iter().enumerate() {
            let (u, v) = centre(*c);
            if k >= ray.near_len || (k / 4) % 3 == 0 {
                fill_disc(img, u, v, s as f32 * 0.4, TEAL);
            }
        }
    }
    // Labels after every ray, so no ray crosses a label.
    let mut placed: Vec<[f32; 4]> = Vec::new();
    let height = (7 * s) as f32;
    for ray in rays {
        let Some(&end) = ray.cells.last() else { continue };
        let (u, v) = centre(end);
        let (w, _) = text_size(&ray.category, s);
        // Where draw_text puts it: moved left to fit at the right edge.
        let u = (u + s as f32).min(img.width.saturating_sub(w as u32) as f32).max(0.0);
        let v0 = v - height / 2.0;
        let overlaps = |v: f32| placed.iter().any(|r| u < r[2] && r[0] < u + w as f32 && v < r[3] && r[1] < v + height);
        let v = (0..12)
            .flat_map(|k| [v0 + k as f32 * height, v0 - k as f32 * height])
            .find(|&v| v >= 0.0 && v + height <= img.height as f32 && !overlaps(v))
            .unwrap_or(v0);
        placed.push([u, v, u + w as f32, v + height]);
        draw_text(img, &ray.category, u, v, s, TEAL);
    }
}

/// The map cells a BEV crop ([`crop_bev`]'s `extra`) must keep to show these context rays
/// whole: each ray's far end and the cell past its label's right edge (none when
/// `context_rays` is off and nothing is drawn).
#[must_use]
pub fn context_ray_extent(rays: &[ContextRay], config: &AnnotationConfig) -> Vec<(usize, usize)> {
    if !config.context_rays {
        return Vec::new();
    }
    let s = config.bev_scale.max(1);
    rays.iter()
        .filter_map(|ray| ray.cells.last().map(|&end| (end, &ray.category)))
        .flat_map(|(end, category)| [end, (end.0 + 4, end.1 + text_size(category, s).0.div_ceil(s) + 2)])
        .collect()
}

/// The size in pixels of `text` as [`draw_text`] draws it at `scale` (its white box).
#[must_use]
pub fn text_size(text: &str, scale: usize) -> (usize, usize) {
    let s = scale.max(1);
    (text.chars().count() * 4 * s + s, 7 * s)
}

fn draw_polyline(img: &mut Image<Rgb8>, pts: &[(f32, f32)], c: Rgb8, r: f32) {
    for seg in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (seg[0], seg[1]);
        let n = ((x1 - x0).hypot(y1 - y0).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f32 / n as f32;
            fill_disc(img, x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, r.max(0.75), c);
        }
    }
    if pts.len() == 1 {
        fill_disc(img, pts[0].0, pts[0].1, r.max(0.75), c);
    }
}

/// A filled triangle centred at (u, v) pointing along `heading` (image x right, y down).
fn draw_triangle(img: &mut Image<Rgb8>, u: f32, v: f32, heading: f32, size: f32, c: Rgb8) {
    let (fx, fy) = (heading.cos(), heading.sin());
    let tip = (u + fx * size, v + fy * size);
    let back = (u - fx * size * 0.6, v - fy * size * 0.6);
    let left = (back.0 - fy * size * 0.6, back.1 + fx * size * 0.6);
    let right = (back.0 + fy * size * 0.6, back.1 - fx * size * 0.6);
    let tri = [tip, left, right];
    let (xmin, xmax) = (tri.iter().map(|p| p.0).fold(f32::INFINITY, f32::min), tri.iter().map(|p| p.0).fold(f32::NEG_INFINITY, f32::max));
    let (ymin, ymax) = (tri.iter().map(|p| p.1).fold(f32::INFINITY, f32::min), tri.iter().map(|p| p.1).fold(f32::NEG_INFINITY, f32::max));
    let edge = |a: (f32, f32), b: (f32, f32), p: (f32, f32)| (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
    for y in ymin.floor().max(0.0) as u32..(ymax.ceil().max(0.0) as u32).min(img.height) {
        for x in xmin.floor().max(0.0) as u32..(xmax.ceil().max(0.0) as u32).min(img.width) {
            let p = (x as f32 + 0.5, y as f32 + 0.5);
            let (e0, e1, e2) = (edge(tri[0], tri[1], p), edge(tri[1], tri[2], p), edge(tri[2], tri[0], p));
            if ((e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0))
                && let Some(px) = img.get_mut(x, y)
            {
                *px = c;
            }
        }
    }
}

/// 3x5 glyphs, rows top to bottom, 3 bits each (MSB = left): digits 0-9 ...
const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// ... and the letters A-Z (lower case is drawn as upper case).
const LETTERS: [[u8; 5]; 26] = [
    [0b010, 0b101, 0b111, 0b101, 0b101], // A
    [0b110, 0b101, 0b110, 0b101, 0b110], // B
    [0b011, 0b100, 0b100, 0b100, 0b011], // C
    [0b110, 0b101, 0b101, 0b101, 0b110], // D
    [0b111, 0b100, 0b110, 0b100, 0b111], // E
    [0b111, 0b100, 0b110, 0b100, 0b100], // F
    [0b011, 0b100, 0b101, 0b101, 0b011], // G
    [0b101, 0b101, 0b111, 0b101, 0b101], // H
    [0b111, 0b010, 0b010, 0b010, 0b111], // I
    [0b001, 0b001, 0b001, 0b101, 0b010], // J
    [0b101, 0b101, 0b110, 0b101, 0b101], // K
    [0b100, 0b100, 0b100, 0b100, 0b111], // L
    [0b101, 0b111, 0b111, 0b101, 0b101], // M
    [0b110, 0b101, 0b101, 0b101, 0b101], // N
    [0b010, 0b101, 0b101, 0b101, 0b010], // O
    [0b110, 0b101, 0b110, 0b100, 0b100], // P
    [0b010, 0b101, 0b101, 0b110, 0b011], // Q
    [0b110, 0b101, 0b110, 0b101, 0b101], // R
    [0b011, 0b100, 0b010, 0b001, 0b110], // S
    [0b111, 0b010, 0b010, 0b010, 0b010], // T
    [0b101, 0b101, 0b101, 0b101, 0b111], // U
    [0b101, 0b101, 0b101, 0b101, 0b010], // V
    [0b101, 0b101, 0b111, 0b111, 0b101], // W
    [0b101, 0b101, 0b010, 0b101, 0b101], // X
    [0b101, 0b101, 0b010, 0b010, 0b010], // Y
    [0b111, 0b001, 0b010, 0b100, 0b111], // Z
];

/// The glyph of `ch`: a digit, a letter (either case), `_` or `-`; anything else is blank.
fn glyph(ch: char) -> [u8; 5] {
    match ch {
        '0'..='9' => DIGITS[(ch as u8 - b'0') as usize],
        'a'..='z' => LETTERS[(ch as u8 - b'a') as usize],
        'A'..='Z' => LETTERS[(ch as u8 - b'A') as usize],
        '_' => [0, 0, 0, 0, 0b111],
        '-' => [0, 0, 0b111, 0, 0],
        _ => [0; 5],
    }
}

/// Draws a non-negative number with its top-left at (u, v), `scale` pixels per glyph pixel, on a
/// white box so it reads on any background.
pub fn draw_number(img: &mut Image<Rgb8>, n: usize, u: f32, v: f32, scale: usize, c: Rgb8) {
    draw_text(img, &n.to_string(), u, v, scale, c);
}

/// Draws `text` (digits, letters drawn upper case, `_`, `-`; other characters blank) with its
/// top-left at (u, v), `scale` pixels per glyph pixel, on a white box; a box that would cross
/// the right or bottom edge is moved left or up to fit.
pub fn draw_text(img: &mut Image<Rgb8>, text: &str, u: f32, v: f32, scale: usize, c: Rgb8) {
    let s = scale.max(1);
    let (w, h) = text_size(text, s);
    let (iw, ih) = (img.width as usize, img.height as usize);
    let x0 = (u.max(0.0) as usize).min(iw.saturating_sub(w));
    let y0 = (v.max(0.0) as usize).min(ih.saturating_sub(h));
    for y in y0..(y0 + h).min(ih) {
        for x in x0..(x0 + w).min(iw) {
            img.data[y * iw + x] = WHITE;
        }
    }
    for (i, ch) in text.chars().enumerate() {
        for (gy, bits) in glyph(ch).iter().enumerate() {
            for gx in 0..3 {
                if bits & (0b100 >> gx) != 0 {
                    for dy in 0..s {
                        for dx in 0..s {
                            let (x, y) = (x0 + s + (i * 4 + gx) * s + dx, y0 + s + gy * s + dy);
                            if x < iw && y < ih {
                                img.data[y * iw + x] = c;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The composite image X: FPVs (all the same size) in a grid of `columns`, each labelled with
/// its frontier id, and the BEV to their right.
#[must_use]
pub fn composite(fpvs: &[(usize, Image<Rgb8>)], bev: &Image<Rgb8>, columns: usize) -> Image<Rgb8> {
    let columns = columns.max(1);
    let (fw, fh) = fpvs.first().map_or((0, 0), |(_, f)| (f.width as usize, f.height as usize));
    let rows = fpvs.len().div_ceil(columns);
    let gap = 4;
    let grid_w = if fpvs.is_empty() { 0 } else { columns.min(fpvs.len()) * (fw + gap) };
    let grid_h = rows * (fh + gap);
    let out_w = grid_w + bev.width as usize;
    let out_h = grid_h.max(bev.height as usize);
    let mut out = Image::new(out_w as u32, out_h as u32, WHITE);
    for (k, (id, f)) in fpvs.iter().enumerate() {
        let (ox, oy) = ((k % columns) * (fw + gap), (k / columns) * (fh + gap));
        for y in 0..(f.height as usize).min(fh) {
            for x in 0..(f.width as usize).min(fw) {
                out.data[(oy + y) * out_w + ox + x] = f.data[y * f.width as usize + x];
            }
        }
        draw_number(&mut out, *id, ox as f32 + 2.0, oy as f32 + 2.0, 2, BLACK);
    }
    for y in 0..bev.height as usize {
        for x in 0..bev.width as usize {
            out.data[y * out_w + grid_w + x] = bev.data[y * bev.width as usize + x];
        }
    }
    out
}

/// Encodes an RGB image as PNG bytes (for the VLM's data URLs and recordings).
#[must_use]
pub fn encode_png(img: &Image<Rgb8>) -> Vec<u8> {
    let mut out = Vec::new();
    let bytes: Vec<u8> = img.data.iter().flatten().copied().collect();
    let ok = {
        let mut encoder = png::Encoder::new(&mut out, img.width, img.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        // Writing to a Vec cannot fail for a well-formed image (width * height * 3 bytes).
        encoder.write_header().is_ok_and(|mut w| w.write_image_data(&bytes).is_ok() && w.finish().is_ok())
    };
    if ok { out } else { Vec::new() }
}

/// Crops an annotated BEV (drawn at `config.bev_scale`) to the explored cells, the agent and the
/// given extra cells (frontiers, trajectories), grown by `margin_cells`; returns the crop and its
/// top-left cell (row, col). Planners see the house, not a mostly unknown 30 m square.
#[must_use]
pub fn crop_bev(
    bev: &Image<Rgb8>,
    map: &ExplorationMap,
    extra: &[(usize, usize)],
    margin_cells: usize,
    config: &AnnotationConfig,
) -> (Image<Rgb8>, (usize, usize)) {
    let s = config.bev_scale.max(1);
    let explored = map.explored();
    let (w, h) = (explored.width(), explored.height());
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    let mut grow = |r: usize, c: usize| {
        r0 = r0.min(r);
        r1 = r1.max(r);
        c0 = c0.min(c);
        c1 = c1.max(c);
    };
    for (i, &e) in explored.as_slice().iter().enumerate() {
        if e {
            grow(i / w, i % w);
        }
    }
    for &(r, c) in extra {
        grow(r.min(h - 1), c.min(w - 1));
    }
    if r0 == usize::MAX {
        return (bev.clone(), (0, 0));
    }
    let (r0, c0) = (r0.saturating_sub(margin_cells), c0.saturating_sub(margin_cells));
    let (r1, c1) = ((r1 + margin_cells + 1).min(h), (c1 + margin_cells + 1).min(w));
    let (cw, ch) = ((c1 - c0) * s, (r1 - r0) * s);
    let bw = bev.width as usize;
    let mut out = Image::new(cw as u32, ch as u32, [128, 128, 128]);
    for y in 0..ch {
        let src = (r0 * s + y) * bw + c0 * s;
        out.data[y * cw..(y + 1) * cw].copy_from_slice(&bev.data[src..src + cw]);
    }
    (out, (r0, c0))
}

#[cfg(test)]
mod tests {
    use super::glyph;

    /// Every character the labels use has its own glyph (a copy-pasted row would make two
    /// categories' names read alike), none blank; lower case draws as upper case.
    #[test]
    fn glyphs_are_distinct_and_case_blind() {
        let chars: Vec<char> = ('0'..='9').chain('A'..='Z').chain(['_', '-']).collect();
        for (i, a) in chars.iter().enumerate() {
            assert!(glyph(*a).iter().any(|&row| row != 0), "{a} is blank");
            for b in &chars[i + 1..] {
                assert_ne!(glyph(*a), glyph(*b), "{a} and {b} share a glyph");
            }
        }
        assert!(('a'..='z').all(|c| glyph(c) == glyph(c.to_ascii_uppercase())));
        assert_eq!(glyph('?'), [0; 5]);
    }
}
