//! KITTI's BEV AP on hand-built scenes, and its recall sampling on hand-built score lists.
//!
//! The devkit samples recall at 41 points with one true positive per sample at most, so a
//! scene with fewer counted cars than that scores low even when perfect. Most cases here
//! therefore evaluate [`COPIES`] copies of one frame: from 41 counted cars on, each sample
//! gets the true positive nearest its recall, and the expected APs are plain fractions.

use super::*;
use crate::kitti::{get_thresholds, N_SAMPLE_PTS};
use crate::{evaluate_kitti, KittiOptions, KittiResult};

/// Copies of a one-frame scene: enough for the devkit's 41 recall samples.
const COPIES: usize = N_SAMPLE_PTS;

fn kitti(frames: &[Frame]) -> KittiResult {
    evaluate_kitti(frames, &KittiOptions::default()).unwrap()
}

fn copies(frame: Frame) -> Vec<Frame> {
    vec![frame; COPIES]
}

fn assert_all(values: [Option<f64>; 3], expected: [f64; 3], what: &str) {
    for (got, want) in values.iter().zip(expected) {
        assert_close(got.unwrap_or_else(|| panic!("{what}: no AP")), want, what);
    }
}

/// Three near, fully visible cars: Easy, Moderate and Hard alike.
fn near_cars() -> Vec<Label> {
    vec![car(8.0, 0.0), car(12.0, 3.0), car(16.0, -3.0)]
}

fn perfect(gts: Vec<Label>) -> Frame {
    let predictions = gts
        .iter()
        .enumerate()
        .map(|(i, g)| on(g, 0.9 - 0.1 * i as f64))
        .collect();
    frame(gts, predictions)
}

#[test]
fn perfect_predictions_of_enough_cars_give_one() {
    let result = kitti(&copies(perfect(near_cars())));
    assert_eq!(result.ground_truth, [3 * COPIES; 3]);
    assert_all(result.r11, [1.0; 3], "R11");
    assert_all(result.r40, [1.0; 3], "R40");
}

#[test]
fn few_cars_score_low_even_when_perfect() {
    // 3 cars, all found: 3 thresholds, so precision 1 at samples 0, 1, 2 and 0 after:
    // R11 counts sample 0 of 0, 4, ..., 40; R40 samples 1 and 2 of 1..=40.
    let result = kitti(&[perfect(near_cars())]);
    assert_all(result.r11, [1.0 / 11.0; 3], "R11");
    assert_all(result.r40, [2.0 / 40.0; 3], "R40");
}

#[test]
fn every_second_car_found_samples_that_recall() {
    // 2 of 4 with precision 1: samples at recall <= 0.5 have precision 1, the rest 0:
    // R11 = 6/11 (0, .1, ..., .5), R40 = 20/40 (1/40, ..., 20/40).
    let mut gts = near_cars();
    gts.push(car(10.0, -4.0));
    let predictions = vec![on(&gts[0], 0.9), on(&gts[2], 0.8)];
    let result = kitti(&copies(frame(gts, predictions)));
    assert_all(result.r11, [6.0 / 11.0; 3], "R11");
    assert_all(result.r40, [0.5; 3], "R40");
    let none = kitti(&copies(frame(near_cars(), vec![])));
    assert_all(none.r11, [0.0; 3], "R11 of nothing");
    assert_all(none.r40, [0.0; 3], "R40 of nothing");
}

#[test]
fn van_is_ignored_truck_is_not() {
    // One car found (0.8) and a confident detection (0.9) on another object: on a Van it
    // is assigned to the ignored Van; on a Truck the devkit counts it false, so the only
    // threshold (0.8) has precision 1/2 at every sample.
    for (kind, expected) in [("Van", 1.0), ("Truck", 0.5)] {
        let other = label(kind, &lidar_box(12.0, 5.0, 0.0));
        let gts = vec![car(10.0, 0.0), other.clone()];
        let predictions = vec![on(&other, 0.9), on(&gts[0], 0.8)];
        let result = kitti(&copies(frame(gts, predictions)));
        assert_all(result.r40, [expected; 3], kind);
        assert_all(result.r11, [expected; 3], kind);
    }
}

#[test]
fn difficulty_follows_occlusion_truncation_and_height() {
    // Found: A only. B occluded 1 (Moderate on), C truncated 0.4 and D occluded 2 (Hard
    // only), E too small for any (about 20 px at 40 m) and unfound: recall 1, 1/2, 1/4.
    let a = car(10.0, 0.0);
    let mut b = car(14.0, 3.0);
    b.occluded = 1;
    let mut c = car(18.0, -3.0);
    c.truncated = 0.4;
    let mut d = car(12.0, -5.0);
    d.occluded = 2;
    let e = car(40.0, 0.0);
    assert!(
        e.bbox[3] - e.bbox[1] < 25.0,
        "E is below every minimum height"
    );
    let result = kitti(&copies(frame(
        vec![a.clone(), b, c, d, e],
        vec![on(&a, 0.9)],
    )));
    assert_eq!(result.ground_truth, [COPIES, 2 * COPIES, 4 * COPIES]);
    assert_all(result.r40, [1.0, 0.5, 0.25], "R40");
    assert_all(result.r11, [1.0, 6.0 / 11.0, 3.0 / 11.0], "R11");
}

#[test]
fn boxes_just_over_and_under_the_overlap() {
    // IoU (4 - d)/(4 + d): 0.70213 at d = 0.70 is a match, 0.69492 at d = 0.72 is not.
    for (shift, expected) in [(0.70, 1.0), (0.72, 0.0)] {
        let moved = detection(&lidar_box(10.0 + shift, 0.0, 0.0), 0.9);
        let result = kitti(&copies(frame(vec![car(10.0, 0.0)], vec![moved])));
        assert_all(result.r40, [expected; 3], &format!("shift {shift}"));
    }
}

#[test]
fn dontcare_counts_only_when_asked_to() {
    // The devkit's BEV metric gives DontCare no effect; the 2D rule ignores a detection
    // lying inside one.
    let stray = lidar_box(14.0, -4.0, 0.0);
    let stray_box = camera()
        .lidar_to_label(&stray, "Car", None, IMAGE_SIZE)
        .unwrap()
        .bbox;
    let area = dontcare([
        stray_box[0] - 2.0,
        stray_box[1] - 2.0,
        stray_box[2] + 2.0,
        stray_box[3] + 2.0,
    ]);
    let gt = car(10.0, 0.0);
    let frames = copies(frame(
        vec![gt.clone(), area],
        vec![detection(&stray, 0.9), on(&gt, 0.8)],
    ));
    assert_all(kitti(&frames).r40, [0.5; 3], "devkit");
    let with_2d = evaluate_kitti(
        &frames,
        &KittiOptions {
            dontcare_image_overlap: true,
        },
    )
    .unwrap();
    assert_all(with_2d.r40, [1.0; 3], "2D DontCare rule");
}

#[test]
fn devkit_thresholds_take_the_nearest_recall() {
    // 80 true positives of 80: sample k/40 is nearest to recall 2k/80, the score at index
    // 2k - 1, and sample 0 takes the first score.
    let mut scores: Vec<f64> = (0..80).map(|i| 1.0 - 0.01 * i as f64).collect();
    scores.reverse();
    let thresholds = get_thresholds(&mut scores, 80);
    let expected: Vec<f64> = std::iter::once(0)
        .chain((1..=40).map(|k| 2 * k - 1))
        .map(|i| 1.0 - 0.01 * i as f64)
        .collect();
    assert_eq!(thresholds, expected);
}

#[test]
fn each_true_positive_serves_one_sample_at_most() {
    // 4 ground truths: one threshold each, highest first, whatever recall they reach.
    let mut scores = vec![0.6, 0.9, 0.7, 0.8];
    assert_eq!(get_thresholds(&mut scores, 4), vec![0.9, 0.8, 0.7, 0.6]);
    let mut half = vec![0.9, 0.8];
    assert_eq!(get_thresholds(&mut half, 4).len(), 2);
}
