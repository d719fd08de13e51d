//! Visual prompts: the FPV's unobserved colour and gaze point, the BEV's marks, the composite,
//! and every switch (the paper's annotation ablations).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::Grid;
use gsnav_core::annotate::{AnnotationConfig, BLUE, BevFrontier, PURPLE, RED, annotate_bev, annotate_fpv, composite, crop_bev};
use gsnav_core::exploration::ExplorationMap;

#[test]
fn fpv_paints_unobserved_pixels_and_the_gaze_point() {
    let (w, h) = (40u32, 30u32);
    let colour = vec![[0.5f32, 0.5, 0.5]; (w * h) as usize];
    // Left half observed, right half not.
    let opacity: Vec<f32> = (0..w * h).map(|p| if p % w < 20 { 0.9 } else { 0.1 }).collect();
    let img = annotate_fpv(w, h, &colour, &opacity, Some((10.5, 15.5)), &AnnotationConfig::default());
    assert_eq!(*img.get(35, 5).unwrap(), PURPLE);
    assert_eq!(*img.get(5, 5).unwrap(), [128, 128, 128]);
    assert_eq!(*img.get(10, 15).unwrap(), RED, "gaze dot at the frontier's projection");
    assert_ne!(*img.get(18, 15).unwrap(), RED, "the dot stays small");
    let black = AnnotationConfig { unobserved_colour: Some([0, 0, 0]), ..AnnotationConfig::default() };
    assert_eq!(*annotate_fpv(w, h, &colour, &opacity, None, &black).get(35, 5).unwrap(), [0, 0, 0]);
    let off = AnnotationConfig { unobserved_colour: None, gaze_point: false, ..AnnotationConfig::default() };
    let plain = annotate_fpv(w, h, &colour, &opacity, Some((10.5, 15.5)), &off);
    assert!(plain.data.iter().all(|p| *p == [128, 128, 128]), "switched off: the render as it is");
}

fn small_map() -> ExplorationMap {
    let (w, h) = (60, 40);
    let traversable = Grid::from_vec(w, h, 0.05, (0..w * h).map(|i| (i % w) < 40).collect()).unwrap();
    let obstacles = Grid::from_vec(w, h, 0.05, (0..w * h).map(|i| (i % w) == 40).collect()).unwrap();
    let zeros = Grid::new(w, h, 0.05, 0.0f32).unwrap();
    ExplorationMap { floor_opacity: zeros.clone(), obstacle_opacity: zeros, obstacles, traversable }
}

#[test]
fn bev_draws_history_agent_frontiers_and_trajectories() {
    let map = small_map();
    let history: Vec<(usize, usize)> = (5..25).map(|c| (20, c)).collect();
    let frontier = BevFrontier { id: 3, cell: (10, 38), trajectory: (25..38).map(|c| (20 - (c - 25) * 10 / 13, c)).collect() };
    let cfg = AnnotationConfig::default();
    let s = cfg.bev_scale;
    let img = annotate_bev(&map, &history, (20, 25), 0.0, std::slice::from_ref(&frontier), &cfg);
    assert_eq!((img.width as usize, img.height as usize), (60 * s, 40 * s));
    let at = |r: usize, c: usize| *img.get((c * s) as u32, (r * s) as u32).unwrap();
    assert_eq!(at(20, 12), BLUE, "history trajectory in blue");
    assert_eq!(at(20, 26), PURPLE, "agent triangle, pointing along +col");
    assert_eq!(at(20, 21), BLUE, "the triangle does not extend far behind the agent");
    assert_eq!(at(10, 38), RED, "frontier marker");
    assert_eq!(at(5, 50), [128, 128, 128], "unknown stays gray");
    assert_eq!(at(5, 40), [40, 40, 40], "obstacles dark");
    // Label digits are drawn beside the marker.
    let label_area: usize = (0..12 * s)
        .flat_map(|dy| (0..12 * s).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| *img.get((38 * s + 3 * s + dx) as u32, (10 * s - 4 * s + dy) as u32).unwrap_or(&[0, 0, 0]) == [0, 0, 0])
        .count();
    assert!(label_area > 5, "digit pixels: {label_area}");
    let off = AnnotationConfig { history_trajectory: false, agent_marker: false, frontier_labels: false, guidance_trajectories: false, ..cfg };
    let bare = annotate_bev(&map, &history, (20, 25), 0.0, &[frontier], &off);
    assert!(bare.data.iter().all(|p| [[235, 235, 225], [40, 40, 40], [128, 128, 128]].contains(p)), "switched off: only the map");
}

#[test]
fn composite_places_fpvs_in_a_grid_beside_the_bev() {
    let fpv = |v: u8| gsnav_renderer::image::Image::new(32, 24, [v, v, v]);
    let bev = gsnav_renderer::image::Image::new(50, 70, [9, 9, 9]);
    let x = composite(&[(0, fpv(200)), (1, fpv(100)), (2, fpv(50))], &bev, 2);
    // 2 columns x 2 rows of 32x24 (+4 px gaps), then the BEV.
    assert_eq!((x.width, x.height), (2 * 36 + 50, 70));
    assert_eq!(*x.get(20, 20).unwrap(), [200; 3]);
    assert_eq!(*x.get(36 + 20, 20).unwrap(), [100; 3]);
    assert_eq!(*x.get(20, 28 + 20).unwrap(), [50; 3]);
    assert_eq!(*x.get(72 + 10, 10).unwrap(), [9; 3]);
}

/// The BEV crop keeps the explored cells (plus the margin and the extra cells) pixel for pixel
/// and drops the unknown rest.
#[test]
fn bev_crop_keeps_the_explored_part() {
    let (w, h) = (100, 80);
    // Explored: rows 30..40, cols 50..70 (traversable), one obstacle column at 70.
    let traversable = Grid::from_vec(w, h, 0.05, (0..w * h).map(|i| (30..40).contains(&(i / w)) && (50..70).contains(&(i % w))).collect()).unwrap();
    let obstacles = Grid::from_vec(w, h, 0.05, (0..w * h).map(|i| (30..40).contains(&(i / w)) && i % w == 70).collect()).unwrap();
    let zeros = Grid::new(w, h, 0.05, 0.0f32).unwrap();
    let map = ExplorationMap { floor_opacity: zeros.clone(), obstacle_opacity: zeros, obstacles, traversable };
    let cfg = AnnotationConfig::default();
    let bev = annotate_bev(&map, &[], (35, 55), 0.0, &[], &cfg);
    let s = cfg.bev_scale;
    let (crop, (r0, c0)) = crop_bev(&bev, &map, &[(45, 60)], 2, &cfg);
    // Rows 30..=45 (the extra cell) and cols 50..=70, grown by 2.
    assert_eq!((r0, c0), (28, 48));
    assert_eq!((crop.width as usize, crop.height as usize), ((71 + 2 - 48) * s, (46 + 2 - 28) * s));
    for y in 0..crop.height as usize {
        for x in 0..crop.width as usize {
            assert_eq!(crop.data[y * crop.width as usize + x], bev.data[(r0 * s + y) * bev.width as usize + c0 * s + x]);
        }
    }
}

/// A sighting along +x (the grid's columns) from the centre of cell (20, 5), depth range 1 m
/// (20 cells).
fn sighting_along_x(map: &ExplorationMap, category: &str) -> gsnav_core::sighting::Sighting {
    let origin = map.obstacles.cell_centre_m(20, 5);
    gsnav_core::sighting::Sighting {
        step: 1,
        category: category.into(),
        instance: Some(7),
        origin_xz_m: origin,
        direction_xz: [1.0, 0.0],
        min_range_m: 1.0,
        pixels: 300,
        followed: false,
    }
}

/// Sighting rays: a ray from a map point (world x, z) is rasterised cell by cell along its
/// bearing (checked against the grid's own metres -> cell conversion), dashed up to the depth
/// range and solid beyond it, and switched off it draws nothing.
#[test]
fn bev_draws_sighting_rays_dashed_then_solid() {
    use gsnav_core::annotate::{ORANGE, draw_sightings_bev};
    let map = small_map();
    let cfg = AnnotationConfig::default();
    let s = cfg.bev_scale;
    let sighting = sighting_along_x(&map, "tv_monitor");
    let (cells, near) = sighting.ray_cells(0.5, 0.05, |xz| map.obstacles.cell_at_m(xz), |c| map.obstacles[c]);
    assert_eq!(near, 20, "cells before the range: {cells:?}");
    assert_eq!(cells.len(), 31);
    assert!(cells.iter().enumerate().all(|(k, c)| *c == (20, 5 + k)), "{cells:?}");
    // A wall the map holds across the ray (column 30) ends it there: not drawn through.
    let (walled, walled_near) = sighting.ray_cells(0.5, 0.05, |xz| map.obstacles.cell_at_m(xz), |c| c.1 == 30);
    assert_eq!((walled.len(), walled_near), (25, 20), "{walled:?}");
    assert_eq!(walled.last(), Some(&(20, 29)));
    let mut img = annotate_bev(&map, &[], (35, 55), 0.0, &[], &AnnotationConfig { agent_marker: false, ..cfg });
    let before = img.clone();
    draw_sightings_bev(&mut img, &[(cells.clone(), near)], &cfg);
    let at =
        |img: &gsnav_renderer::image::Image<gsnav_renderer::image::Rgb8>, r: usize, c: usize| *img.get((c * s + s / 2) as u32, (r * s + s / 2) as u32).unwrap();
    let near_orange = (5..25).filter(|&c| at(&img, 20, c) == ORANGE).count();
    assert!((8..=12).contains(&near_orange), "dashed: {near_orange} of 20 cells");
    assert!((25..36).all(|c| at(&img, 20, c) == ORANGE), "solid beyond the range");
    assert_eq!(at(&img, 10, 30), at(&before, 10, 30), "nothing off the ray");
    let mut off = before.clone();
    draw_sightings_bev(&mut off, &[(cells, near)], &AnnotationConfig { sighting_rays: false, ..cfg });
    assert!(off.data == before.data);
}

/// Context sightings: a thin teal ray (dashed to the depth range, solid beyond, not stopped at
/// the wall the map holds) with the category written at its far end in teal on white, readable
/// (the label's ink has the glyphs' pixel count), kept inside the image at the edge, and
/// nothing when switched off.
#[test]
fn bev_draws_context_rays_with_their_category() {
    use gsnav_core::annotate::{ContextRay, TEAL, WHITE, draw_context_sightings_bev, draw_text};
    use gsnav_core::sighting::ContextSightings;
    let map = small_map();
    let cfg = AnnotationConfig::default();
    let s = cfg.bev_scale;
    let sighting = sighting_along_x(&map, "bed");
    let mut sightings = ContextSightings::default();
    sightings.observe(sighting.clone());
    let rays = sightings.rays(0.05, |xz| map.obstacles.cell_at_m(xz));
    let [ContextRay { cells, near_len, category }] = &rays[..] else { panic!("{rays:?}") };
    assert_eq!((category.as_str(), *near_len, cells.last()), ("bed", 20, Some(&(20, 45))), "1 m past the range, through the wall at column 40");
    // Drawn: a ray 0.5 m past the range, which keeps the labels inside this small map.
    let (cells, near) = sighting.ray_cells(0.5, 0.05, |xz| map.obstacles.cell_at_m(xz), |c| map.obstacles[c]);
    let ray = |category: &str| ContextRay { cells: cells.clone(), near_len: near, category: category.into() };
    let mut img = annotate_bev(&map, &[], (35, 55), 0.0, &[], &AnnotationConfig { agent_marker: false, ..cfg });
    let before = img.clone();
    draw_context_sightings_bev(&mut img, &[ray("bed")], &cfg);
    let at =
        |img: &gsnav_renderer::image::Image<gsnav_renderer::image::Rgb8>, r: usize, c: usize| *img.get((c * s + s / 2) as u32, (r * s + s / 2) as u32).unwrap();
    let dashed = (5..25).filter(|&c| at(&img, 20, c) == TEAL).count();
    assert!((5..=10).contains(&dashed), "dashed: {dashed} of 20 cells");
    assert!((25..35).all(|c| at(&img, 20, c) == TEAL), "solid beyond the range");
    // The label: "BED" (10 glyph pixels each), s x s each, right of the ray's end.
    let end = cells.last().copied().unwrap();
    let (u0, v0) = ((end.1 * s + s / 2 + s) as u32, ((end.0 * s) as f32 + s as f32 / 2.0 - 3.5 * s as f32) as u32);
    let label_w = (3 * 4 * s + s) as u32;
    let ink = (v0..v0 + 7 * s as u32).flat_map(|y| (u0..u0 + label_w).map(move |x| (x, y))).filter(|&(x, y)| *img.get(x, y).unwrap() == TEAL).count();
    assert_eq!(ink, 30 * s * s, "label ink");
    assert_eq!(*img.get(u0, v0).unwrap(), WHITE, "label box");
    assert_eq!(at(&img, 5, 5), at(&before, 5, 5), "nothing off the ray and label");
    let mut off = before.clone();
    draw_context_sightings_bev(&mut off, &[ray("bed")], &AnnotationConfig { context_rays: false, ..cfg });
    assert!(off.data == before.data);
    // Two objects sighted along the same bearing: the second label goes below the first.
    let mut two = before.clone();
    draw_context_sightings_bev(&mut two, &[ray("bed"), ray("sofa")], &cfg);
    let ink_in = |img: &gsnav_renderer::image::Image<gsnav_renderer::image::Rgb8>, v: u32| {
        (v..v + 7 * s as u32).flat_map(|y| (u0..u0 + (4 * 4 * s + s) as u32).map(move |x| (x, y))).filter(|&(x, y)| *img.get(x, y).unwrap() == TEAL).count()
    };
    assert_eq!(ink_in(&two, v0), 30 * s * s, "the first label as it was");
    assert_eq!(ink_in(&two, v0 + 7 * s as u32), 33 * s * s, "SOFA one label height below");
    // A label at the right edge moves left to fit: all of its ink stays in the image.
    let mut edge = gsnav_renderer::image::Image::new(40, 20, [0, 0, 0]);
    draw_text(&mut edge, "sofa", 35.0, 5.0, 1, TEAL);
    let ink = edge.data.iter().filter(|p| **p == TEAL).count();
    assert_eq!(ink, 7 + 8 + 8 + 10, "S 7, O 8, F 8, A 10 glyph pixels");
}
