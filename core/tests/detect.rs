//! The semantic detector: exact boxes and categories from an instance image, target filtering,
//! and an error model whose rates show up in the detections.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::detect::{Detector, DetectorInput, ErrorModel, SemanticDetector};
use std::collections::HashMap;

fn scene() -> (u32, u32, Vec<u32>) {
    let (w, h) = (64u32, 48u32);
    let mut sem = vec![0u32; (w * h) as usize];
    for y in 10..30 {
        for x in 5..25 {
            sem[(y * w + x) as usize] = 7; // a chair, 20 x 20
        }
    }
    for y in 30..40 {
        for x in 40..60 {
            sem[(y * w + x) as usize] = 9; // a bed, 20 x 10
        }
    }
    sem[0] = 11; // a 1-pixel sofa: below min_pixels
    (w, h, sem)
}

fn categories() -> HashMap<u32, String> {
    [(7, "chair"), (9, "bed"), (11, "sofa")].into_iter().map(|(k, v)| (k, v.to_string())).collect()
}

#[test]
fn oracle_reports_exact_boxes_of_the_wanted_categories() {
    let (w, h, sem) = scene();
    let rgb = vec![[0u8; 3]; (w * h) as usize];
    let input = DetectorInput { width: w, height: h, rgb: &rgb, semantic: Some(&sem) };
    let mut d = SemanticDetector::new(categories(), ErrorModel::default());
    let all = d.detect(&input, &[]);
    assert_eq!(all.len(), 2, "{all:?}");
    assert_eq!((all[0].category.as_str(), all[0].bbox, all[0].pixels), ("chair", [5, 10, 25, 30], 400));
    assert_eq!((all[1].category.as_str(), all[1].bbox, all[1].pixels), ("bed", [40, 30, 60, 40], 200));
    let beds = d.detect(&input, &["bed".to_string()]);
    assert_eq!(beds.len(), 1);
    assert_eq!(beds[0].instance_id, Some(9));
    // No semantic channel: nothing to report.
    assert!(d.detect(&DetectorInput { semantic: None, ..input }, &[]).is_empty());
}

#[test]
fn error_model_rates_show_up() {
    let (w, h, sem) = scene();
    let rgb = vec![[0u8; 3]; (w * h) as usize];
    let input = DetectorInput { width: w, height: h, rgb: &rgb, semantic: Some(&sem) };
    let targets = ["chair".to_string(), "bed".to_string()];
    let trials: usize = 2000;
    let mut missy = SemanticDetector::new(categories(), ErrorModel { miss_rate: 0.3, seed: 5, ..ErrorModel::default() });
    let found: usize = (0..trials).map(|_| missy.detect(&input, &targets).len()).sum();
    let rate = 1.0 - found as f64 / (2 * trials) as f64;
    assert!((rate - 0.3).abs() < 0.04, "miss rate {rate}");
    let mut noisy = SemanticDetector::new(categories(), ErrorModel { false_positive_rate: 0.2, seed: 6, ..ErrorModel::default() });
    let fps: usize = (0..trials).map(|_| noisy.detect(&input, &targets).iter().filter(|d| d.instance_id.is_none()).count()).sum();
    let rate = fps as f64 / trials as f64;
    assert!((rate - 0.2).abs() < 0.04, "false-positive rate {rate}");
    // Same seed, same detections.
    let run = |seed| {
        let mut d = SemanticDetector::new(categories(), ErrorModel { miss_rate: 0.5, confusion_rate: 0.5, false_positive_rate: 0.5, seed });
        (0..20).map(|_| d.detect(&input, &targets)).collect::<Vec<_>>()
    };
    assert_eq!(run(3), run(3));
}
