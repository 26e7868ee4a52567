//! The sparse pair lists against the dense computation they replace: every pair, its
//! exact IoU, kept where it exceeds the threshold. Both must agree to the bit, since the
//! metrics' results must not change.

use std::f64::consts::PI;

use pixor_geometry::{iou, BevBox};
use proptest::prelude::*;

use crate::image_plane::{overlap_of_first, DontCareRegions};
use crate::overlaps::{Overlaps, PairBudget, TooManyPairs};

/// Thresholds from a sliver of overlap to near identity, the metrics' among them.
const THRESHOLDS: [f64; 5] = [1e-9, 0.1, 0.5, 0.7, 0.95];

/// Mostly cars crowded into a few metres (so that pairs overlap at every IoU), a copy of
/// an earlier box nudged (IoU near 1, ties), and the boxes a careless index gets wrong:
/// degenerate, invalid, far away, beyond the index's coordinate range or enormous.
fn crowd() -> impl Strategy<Value = Vec<BevBox>> {
    let bev = (
        -6.0..6.0f64,
        -6.0..6.0f64,
        -2.0 * PI..2.0 * PI,
        0.0..4.0f64,
        0.0..6.0f64,
    );
    let nudge = (0..64usize, -0.3..0.3f64, -0.3..0.3f64, -0.2..0.2f64);
    proptest::collection::vec((bev, nudge, 0..16u8), 0..40).prop_map(|drawn| {
        let mut boxes: Vec<BevBox> = Vec::with_capacity(drawn.len());
        for ((x, y, yaw, w, l), (earlier, dx, dy, dyaw), kind) in drawn {
            let b = match (kind, boxes.len()) {
                (0..=5, n) if n > 0 => {
                    let e = boxes[earlier % n];
                    BevBox::new(e.x + dx, e.y + dy, e.yaw + dyaw, e.w, e.l)
                }
                (6, n) if n > 0 => boxes[earlier % n],
                (7, _) => BevBox::new(x, y, yaw, 0.0, l),
                (8, _) => BevBox::new(f64::NAN, y, yaw, w, l),
                (9, _) => BevBox::new(x, y, yaw, -w - 1.0, l),
                (10, _) => BevBox::new(x + 1e6, y - 1e6, yaw, w, l),
                (11, _) => BevBox::new(2e150 + x * 1e140, y, yaw, 1e141, 1e141),
                (12, _) => BevBox::new(x, y, yaw, 1e300, 1e300),
                _ => BevBox::new(x, y, yaw, w, l),
            };
            boxes.push(b);
        }
        boxes
    })
}

fn dense_rows(rows: &[BevBox], columns: &[BevBox], threshold: f64) -> Vec<Vec<(usize, f64)>> {
    rows.iter()
        .map(|r| {
            columns
                .iter()
                .enumerate()
                .map(|(c, col)| (c, iou(r, col)))
                .filter(|&(_, v)| v > threshold)
                .collect()
        })
        .collect()
}

/// An image box anywhere on a 100 px square, at times inverted or a bare line.
fn image_box() -> impl Strategy<Value = [f64; 4]> {
    (0.0..100.0f64, 0.0..100.0f64, -20.0..60.0f64, -20.0..60.0f64)
        .prop_map(|(x, y, w, h)| [x, y, x + w, y + h])
}

proptest! {
    #[test]
    fn sparse_rows_hold_exactly_the_dense_pairs_above_the_threshold(
        rows in crowd(),
        columns in crowd(),
    ) {
        for threshold in THRESHOLDS {
            let sparse = Overlaps::above(&rows, &columns, threshold, &mut PairBudget::new()).unwrap();
            for (r, expected) in dense_rows(&rows, &columns, threshold).iter().enumerate() {
                prop_assert_eq!(sparse.row(r), expected.as_slice(), "row {} at IoU {}", r, threshold);
            }
        }
    }

    #[test]
    fn a_box_is_in_dontcare_exactly_when_one_region_covers_enough_of_it(
        regions in proptest::collection::vec(image_box(), 0..30),
        boxes in proptest::collection::vec(image_box(), 1..30),
    ) {
        // Every region twice: a copy must change nothing.
        let indexed = DontCareRegions::new([regions.clone(), regions.clone()].concat());
        for share in [0.0, 0.5, 0.7] {
            for b in &boxes {
                let expected = regions.iter().any(|r| overlap_of_first(b, r) > share);
                prop_assert_eq!(indexed.cover(b, share), expected, "{:?} at share {}", b, share);
            }
        }
    }
}

#[test]
fn rows_and_columns_may_be_empty() {
    let b = BevBox::new(0.0, 0.0, 0.0, 2.0, 4.0);
    let none = Overlaps::above(&[], &[b], 0.5, &mut PairBudget::new()).unwrap();
    let no_columns = Overlaps::above(&[b, b], &[], 0.5, &mut PairBudget::new()).unwrap();
    assert!(no_columns.row(0).is_empty() && no_columns.row(1).is_empty());
    assert_eq!(
        none,
        Overlaps::above(&[], &[], 0.5, &mut PairBudget::new()).unwrap()
    );
}

#[test]
fn regions_the_tree_cannot_hold_are_still_checked() {
    let nan_region = [f64::NAN, 0.0, 5.0, 5.0];
    let everything = [-1e200, -1e200, 1e200, 1e200];
    let b = [1.0, 1.0, 2.0, 2.0];
    assert!(overlap_of_first(&b, &nan_region) > 0.5 && overlap_of_first(&b, &everything) > 0.5);
    assert!(DontCareRegions::new(vec![nan_region]).cover(&b, 0.5));
    assert!(DontCareRegions::new(vec![everything]).cover(&b, 0.5));
    assert!(!DontCareRegions::new(vec![[3.0, 3.0, 4.0, 4.0]]).cover(&b, 0.5));
}

#[test]
fn a_box_with_a_nan_corner_is_checked_against_every_region() {
    let regions = [[0.0, 0.0, 10.0, 10.0], [f64::NAN, 0.0, 5.0, 5.0]];
    let b = [1.0, 1.0, 2.0, f64::NAN];
    let expected = regions.iter().any(|r| overlap_of_first(&b, r) > 0.5);
    assert_eq!(
        DontCareRegions::new(regions.to_vec()).cover(&b, 0.5),
        expected
    );
}

#[test]
fn pairs_past_the_budget_are_an_error_naming_the_frame() {
    let car = BevBox::new(10.0, 0.0, 0.0, 1.6, 3.9);
    // 3 × 4 identical boxes: 12 pairs at IoU 1.
    let (rows, columns) = (vec![car; 3], vec![car; 4]);
    let mut budget = PairBudget::with_limit(20);
    assert_eq!(
        Overlaps::above(&rows, &columns, 0.5, &mut budget)
            .unwrap()
            .row(0)
            .len(),
        4
    );
    // 8 left: the next 12 do not fit, whichever side holds the tree.
    assert_eq!(
        Overlaps::above(&rows, &columns, 0.5, &mut budget),
        Err(TooManyPairs)
    );
    assert_eq!(
        Overlaps::above(&columns, &rows, 0.5, &mut budget),
        Err(TooManyPairs)
    );
    assert_eq!(
        Overlaps::above(&rows[..2], &columns, 0.5, &mut budget)
            .unwrap()
            .row(1)
            .len(),
        4
    );
    let message = TooManyPairs
        .in_frame("paper metric", "000042", 3, 4, 0.5)
        .to_string();
    assert!(
        message.starts_with("frame 000042: paper metric: more than") && !message.contains('\n'),
        "{message}"
    );
}
