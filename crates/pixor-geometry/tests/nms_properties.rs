//! NMS properties that need no reference: the kept set is exactly what greedy
//! suppression by the stated order and rule must give.

mod common;

use common::{clustered_scene, scattered_cars, Rng};
use pixor_geometry::{iou, nms, BevBox};

fn scene(seed: u64, objects: usize, count: usize, jitter: f64) -> (Vec<BevBox>, Vec<f32>) {
    let mut rng = Rng::new(seed);
    let cars = scattered_cars(&mut rng, objects);
    let (boxes, mut scores) = clustered_scene(&mut rng, &cars, count, jitter);
    for i in (0..count).step_by(37) {
        scores[i] = f32::NAN;
    }
    (boxes, scores)
}

/// Visiting order the contract promises: descending score, ties by ascending index.
fn precedes(scores: &[f32], i: usize, j: usize) -> bool {
    scores[i] > scores[j] || (scores[i] == scores[j] && i < j)
}

#[test]
fn kept_boxes_are_exactly_the_greedy_survivors() {
    for (seed, objects, count, jitter) in [(1, 20, 300, 0.5), (2, 3, 600, 0.3), (3, 1, 800, 0.6)] {
        let (boxes, scores) = scene(seed, objects, count, jitter);
        for threshold in [0.0, 0.1, 0.25, 0.5, 0.75, 0.95] {
            let kept = nms(&boxes, &scores, threshold).unwrap_or_else(|e| panic!("{e}"));
            let context = format!("seed {seed}, threshold {threshold}");
            let mut is_kept = vec![false; boxes.len()];
            for pair in kept.windows(2) {
                assert!(
                    precedes(&scores, pair[0], pair[1]),
                    "{context}: {} kept before {}",
                    pair[0],
                    pair[1]
                );
            }
            for &i in &kept {
                assert!(
                    i < boxes.len() && !is_kept[i],
                    "{context}: index {i} out of range or repeated"
                );
                assert!(!scores[i].is_nan(), "{context}: kept NaN-scored {i}");
                is_kept[i] = true;
            }
            for (a, &i) in kept.iter().enumerate() {
                for &j in &kept[a + 1..] {
                    let v = iou(&boxes[i], &boxes[j]);
                    assert!(
                        v <= threshold,
                        "{context}: kept {i} and {j} overlap with IoU {v}"
                    );
                }
            }
            for j in (0..boxes.len()).filter(|&j| !is_kept[j] && !scores[j].is_nan()) {
                let suppressor = kept
                    .iter()
                    .find(|&&i| precedes(&scores, i, j) && iou(&boxes[i], &boxes[j]) > threshold);
                assert!(suppressor.is_some(), "{context}: {j} dropped but no earlier kept box overlaps it by more than the threshold");
            }
        }
    }
}

#[test]
fn a_threshold_of_one_keeps_every_scored_candidate() {
    let (boxes, scores) = scene(4, 5, 500, 0.2);
    let kept = nms(&boxes, &scores, 1.0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(kept.len(), scores.iter().filter(|s| !s.is_nan()).count());
}

#[test]
fn mismatched_lengths_are_an_error_either_way() {
    let (boxes, scores) = scene(5, 2, 10, 0.3);
    assert!(nms(&boxes[..9], &scores, 0.5).is_err());
    assert!(nms(&boxes, &scores[..9], 0.5).is_err());
}
