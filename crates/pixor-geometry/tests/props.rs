//! Property tests (proptest) of IoU and NMS: the laws they must obey on any input,
//! and IoU against shapely on pairs drawn from the same strategies.
//!
//! `iou_properties.rs` and `iou_reference.rs` check fixed seeded sets; these add
//! shrinking searches over wider shapes (slivers, large offsets), rigid motions of a
//! pair, and NMS's invariance to the order of its input.

mod common;

use std::f64::consts::PI;
use std::ffi::OsStr;

use common::write_pairs_csv;
use pixor_geometry::{intersection_area, iou, nms, BevBox};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// Distance from 1 allowed for a box with itself, and asymmetry allowed: rounding only.
const ROUNDING_TOLERANCE: f64 = 1e-12;
/// IoU change allowed when both boxes move together (translation up to 1 km, any
/// rotation): the corners are recomputed, so rounding at 1e3 m of ~1e-13 m shows up
/// relative to the smallest box side (5 cm).
const RIGID_MOTION_TOLERANCE: f64 = 1e-9;
/// |Rust − shapely| allowed, as in `iou_reference.rs`.
const SHAPELY_TOLERANCE: f64 = 1e-9;
/// Pairs drawn for the shapely table.
const SHAPELY_PAIRS: usize = 2000;

/// A box anywhere near a KITTI ROI, from 5 cm slivers to 10 m trucks.
fn bev_box() -> impl Strategy<Value = BevBox> {
    (
        -100.0..100.0f64,
        -100.0..100.0f64,
        -4.0 * PI..4.0 * PI,
        0.05..10.0f64,
        0.05..10.0f64,
    )
        .prop_map(|(x, y, yaw, w, l)| BevBox::new(x, y, yaw, w, l))
}

/// A pair whose second centre lies within reach of the first (most such pairs overlap),
/// and now and then an exact copy or a pure rotation about the same centre.
fn near_pair() -> impl Strategy<Value = (BevBox, BevBox)> {
    (
        bev_box(),
        -1.0..1.0f64,
        -1.0..1.0f64,
        -4.0 * PI..4.0 * PI,
        0.05..10.0f64,
        0.05..10.0f64,
        0..8u8,
    )
        .prop_map(|(a, fx, fy, yaw, w, l, kind)| match kind {
            0 => (a, a),
            1 => (a, BevBox { yaw, ..a }),
            _ => {
                let reach = a.circumradius() + 0.5 * w.hypot(l);
                (
                    a,
                    BevBox::new(a.x + fx * reach, a.y + fy * reach, yaw, w, l),
                )
            }
        })
}

/// `b` moved by the rigid motion "rotate by `turn` about the origin, then translate".
fn moved(b: &BevBox, turn: f64, shift: [f64; 2]) -> BevBox {
    let (sin, cos) = turn.sin_cos();
    BevBox {
        x: b.x * cos - b.y * sin + shift[0],
        y: b.x * sin + b.y * cos + shift[1],
        yaw: b.yaw + turn,
        ..*b
    }
}

proptest! {
    #[test]
    fn iou_is_symmetric_and_in_the_unit_interval((a, b) in near_pair()) {
        let (ab, ba) = (iou(&a, &b), iou(&b, &a));
        prop_assert!((0.0..=1.0).contains(&ab), "iou {} for {:?} {:?}", ab, a, b);
        prop_assert!((ab - ba).abs() <= ROUNDING_TOLERANCE, "iou(a, b) {} vs iou(b, a) {}", ab, ba);
        let inter = intersection_area(&a, &b);
        prop_assert!(inter >= 0.0 && inter <= a.area().min(b.area()), "intersection {}", inter);
    }

    #[test]
    fn a_box_has_iou_one_with_itself(a in bev_box()) {
        let v = iou(&a, &a);
        prop_assert!(v <= 1.0 && 1.0 - v <= ROUNDING_TOLERANCE, "iou {} for {:?} with itself", v, a);
    }

    #[test]
    fn boxes_farther_apart_than_their_half_diagonals_do_not_overlap(
        a in bev_box(),
        b in bev_box(),
        direction in -PI..PI,
        gap in 1e-9..50.0f64,
    ) {
        let distance = a.circumradius() + b.circumradius() + gap;
        let far = BevBox { x: a.x + distance * direction.cos(), y: a.y + distance * direction.sin(), ..b };
        prop_assert_eq!(iou(&a, &far), 0.0);
        prop_assert_eq!(iou(&far, &a), 0.0);
    }

    #[test]
    fn iou_is_invariant_under_moving_both_boxes_together(
        (a, b) in near_pair(),
        turn in -PI..PI,
        shift in prop::array::uniform2(-1000.0..1000.0f64),
    ) {
        let before = iou(&a, &b);
        let after = iou(&moved(&a, turn, shift), &moved(&b, turn, shift));
        prop_assert!((before - after).abs() <= RIGID_MOTION_TOLERANCE, "iou {} before, {} after moving {:?} {:?}", before, after, a, b);
    }
}

#[test]
fn iou_matches_shapely_on_pairs_drawn_by_the_strategies() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    // A fixed seed: the table is the same on every run, so a failure reproduces.
    let mut runner = TestRunner::new_with_rng(
        Config::default(),
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    );
    let strategy = (
        near_pair(),
        -PI..PI,
        prop::array::uniform2(-100.0..100.0f64),
    );
    let pairs: Vec<(BevBox, BevBox)> = (0..SHAPELY_PAIRS)
        .map(|k| {
            let ((a, b), turn, shift) = strategy
                .new_tree(&mut runner)
                .expect("strategy draws")
                .current();
            // Every other pair moved rigidly, so the table also covers far-off, turned scenes.
            if k % 2 == 0 {
                (a, b)
            } else {
                (moved(&a, turn, shift), moved(&b, turn, shift))
            }
        })
        .collect();
    let input = write_pairs_csv("props-iou-pairs.csv", &pairs);
    let output = input.with_extension("out");
    pixor_testkit::run_tool(
        &python,
        "iou_reference.py",
        &[
            input.as_os_str(),
            OsStr::new("--output"),
            output.as_os_str(),
        ],
    );
    let text =
        std::fs::read_to_string(&output).unwrap_or_else(|e| panic!("{}: {e}", output.display()));
    let reference: Vec<f64> = text
        .lines()
        .map(|l| {
            l.trim()
                .parse()
                .unwrap_or_else(|e| panic!("{}: {l:?}: {e}", output.display()))
        })
        .collect();
    assert_eq!(
        reference.len(),
        pairs.len(),
        "{}: one IoU per pair",
        output.display()
    );
    let mut overlapping = 0;
    for (k, ((a, b), want)) in pairs.iter().zip(&reference).enumerate() {
        let got = iou(a, b);
        assert!(
            (got - want).abs() <= SHAPELY_TOLERANCE,
            "pair {k}: rust {got} shapely {want}\n  a = {a:?}\n  b = {b:?}"
        );
        overlapping += usize::from(*want > 0.0);
    }
    assert!(
        overlapping > pairs.len() / 2,
        "only {overlapping} of {} pairs overlap: the table tests little",
        pairs.len()
    );
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_file(&output);
}

/// Candidates as a detector gives them: jittered copies of a few objects, so that
/// suppression has work to do.
fn clustered_boxes(max: usize) -> impl Strategy<Value = Vec<BevBox>> {
    let object = (
        0.0..30.0f64,
        -15.0..15.0f64,
        -PI..PI,
        1.4..2.0f64,
        3.2..5.0f64,
    );
    let jitter = (
        -0.8..0.8f64,
        -0.8..0.8f64,
        -0.5..0.5f64,
        -0.3..0.3f64,
        -0.5..0.5f64,
    );
    (
        prop::collection::vec(object, 1..5),
        prop::collection::vec((any::<prop::sample::Index>(), jitter), 1..max),
    )
        .prop_map(|(objects, copies)| {
            copies
                .into_iter()
                .map(|(pick, (dx, dy, dyaw, dw, dl))| {
                    let (x, y, yaw, w, l) = objects[pick.index(objects.len())];
                    BevBox::new(x + dx, y + dy, yaw + dyaw, w + dw, l + dl)
                })
                .collect()
        })
}

/// Scores with many exact ties (multiples of 1/8), now and then NaN.
fn tied_scores(len: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(
        prop_oneof![9 => (0..=8u8).prop_map(|k| f32::from(k) / 8.0), 1 => Just(f32::NAN)],
        len,
    )
}

/// The visiting order NMS documents: descending score, ties by ascending index.
fn precedes(scores: &[f32], i: usize, j: usize) -> bool {
    scores[i] > scores[j] || (scores[i] == scores[j] && i < j)
}

fn scene_with_ties() -> impl Strategy<Value = (Vec<BevBox>, Vec<f32>)> {
    clustered_boxes(60).prop_flat_map(|boxes| {
        let len = boxes.len();
        (Just(boxes), tied_scores(len))
    })
}

/// Distinct scores, in a random order.
fn scene_with_distinct_scores() -> impl Strategy<Value = (Vec<BevBox>, Vec<f32>)> {
    clustered_boxes(60).prop_flat_map(|boxes| {
        let len = boxes.len();
        let scores: Vec<f32> = (0..len)
            .map(|k| (k + 1) as f32 / (len + 1) as f32)
            .collect();
        (Just(boxes), Just(scores).prop_shuffle())
    })
}

proptest! {
    #[test]
    fn nms_keeps_a_greedy_subset_in_the_documented_order(
        (boxes, scores) in scene_with_ties(),
        threshold in prop_oneof![Just(0.0), Just(1.0), 0.0..1.0f64],
    ) {
        let kept = nms(&boxes, &scores, threshold).unwrap();
        let mut is_kept = vec![false; boxes.len()];
        for &i in &kept {
            prop_assert!(i < boxes.len() && !is_kept[i], "index {} out of range or repeated in {:?}", i, kept);
            prop_assert!(!scores[i].is_nan(), "kept {} with a NaN score", i);
            is_kept[i] = true;
        }
        for pair in kept.windows(2) {
            prop_assert!(precedes(&scores, pair[0], pair[1]), "{} kept before {}: {:?}", pair[0], pair[1], kept);
        }
        for (a, &i) in kept.iter().enumerate() {
            for &j in &kept[a + 1..] {
                let v = iou(&boxes[i], &boxes[j]);
                prop_assert!(v <= threshold, "kept {} and {} overlap with IoU {} > {}", i, j, v, threshold);
            }
        }
        for j in (0..boxes.len()).filter(|&j| !is_kept[j] && !scores[j].is_nan()) {
            let suppressor = kept.iter().find(|&&i| precedes(&scores, i, j) && iou(&boxes[i], &boxes[j]) > threshold);
            prop_assert!(suppressor.is_some(), "{} dropped, but no kept box ranked before it overlaps it by more than {}", j, threshold);
        }
    }

    #[test]
    fn nms_does_not_depend_on_the_input_order_when_scores_are_distinct(
        (boxes, scores) in scene_with_distinct_scores(),
        threshold in 0.0..1.0f64,
        shuffle_seed in any::<u64>(),
    ) {
        let mut order: Vec<usize> = (0..boxes.len()).collect();
        // A Fisher–Yates shuffle from a SplitMix64 stream of `shuffle_seed`.
        let mut rng = common::Rng::new(shuffle_seed);
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let permuted_boxes: Vec<BevBox> = order.iter().map(|&i| boxes[i]).collect();
        let permuted_scores: Vec<f32> = order.iter().map(|&i| scores[i]).collect();
        let kept = nms(&boxes, &scores, threshold).unwrap();
        let kept_after_permuting: Vec<usize> =
            nms(&permuted_boxes, &permuted_scores, threshold).unwrap().into_iter().map(|k| order[k]).collect();
        // Distinct scores fix the visiting order, so even the kept order must agree.
        prop_assert_eq!(kept, kept_after_permuting);
    }
}
