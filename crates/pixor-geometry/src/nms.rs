//! Greedy non-maximum suppression over oriented boxes.

use std::cmp::Reverse;

use crate::clip::ClipScratch;
use crate::iou::{prepared_iou, PreparedBox};
use crate::BevBox;

/// Why [`nms`] refused its input; nothing is suppressed in either case.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NmsError {
    /// The box and score slices differ in length, so boxes and scores cannot be paired.
    #[error("nms: {boxes} boxes but {scores} scores")]
    LengthMismatch {
        /// Length of the box slice.
        boxes: usize,
        /// Length of the score slice.
        scores: usize,
    },
    /// The IoU threshold is NaN, which no IoU can be compared with.
    #[error("nms: the IoU threshold is NaN")]
    NanThreshold,
}

/// Greedy NMS: the indices of the boxes kept, in the order they were kept.
///
/// Candidates are visited by descending score, equal scores by ascending index
/// (`-0.0` and `0.0` are equal). A candidate is kept unless its [`iou`](crate::iou)
/// with an already kept box is strictly greater than `iou_threshold`; an IoU equal to
/// the threshold does not suppress. Candidates with a NaN score are dropped. An
/// invalid box (see [`BevBox::is_valid`]) overlaps nothing, so it is kept whenever
/// `iou_threshold >= 0`; a negative threshold keeps only the first candidate.
///
/// Refuses slices of different lengths ([`NmsError::LengthMismatch`]) and a NaN
/// threshold ([`NmsError::NanThreshold`]). Costs a sort of the candidates, then one IoU
/// per candidate and kept box: O(n log n + n·k) for k kept boxes, no allocation per pair.
pub fn nms(boxes: &[BevBox], scores: &[f32], iou_threshold: f64) -> Result<Vec<usize>, NmsError> {
    if boxes.len() != scores.len() {
        return Err(NmsError::LengthMismatch {
            boxes: boxes.len(),
            scores: scores.len(),
        });
    }
    if iou_threshold.is_nan() {
        return Err(NmsError::NanThreshold);
    }
    let mut order: Vec<(Reverse<u32>, usize)> = scores
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.is_nan())
        .map(|(i, &s)| (Reverse(score_key(s)), i))
        .collect();
    order.sort_unstable();

    let mut scratch = ClipScratch::new();
    let mut kept = Vec::new();
    let mut kept_boxes: Vec<PreparedBox> = Vec::new();
    for (index, bbox) in order
        .into_iter()
        .filter_map(|(_, i)| boxes.get(i).map(|b| (i, b)))
    {
        let candidate = PreparedBox::new(bbox);
        if kept_boxes
            .iter()
            .all(|k| prepared_iou(k, &candidate, &mut scratch) <= iou_threshold)
        {
            kept.push(index);
            kept_boxes.push(candidate);
        }
    }
    Ok(kept)
}

/// An integer with the same order as the (non-NaN) score, `-0.0` and `0.0` mapped
/// together, so that sorting compares integers.
fn score_key(score: f32) -> u32 {
    let bits = (score + 0.0).to_bits(); // -0.0 + 0.0 is +0.0
    if bits & 0x8000_0000 != 0 {
        !bits
    } else {
        bits | 0x8000_0000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x: f64, y: f64) -> BevBox {
        BevBox::new(x, y, 0.0, 2.0, 4.0)
    }

    #[test]
    fn length_mismatch_is_an_error() {
        let err = nms(&[car(0.0, 0.0)], &[0.5, 0.4], 0.5).unwrap_err();
        assert_eq!(
            err,
            NmsError::LengthMismatch {
                boxes: 1,
                scores: 2
            }
        );
        assert_eq!(err.to_string(), "nms: 1 boxes but 2 scores");
    }

    #[test]
    fn nan_threshold_is_an_error() {
        assert_eq!(
            nms(&[car(0.0, 0.0)], &[0.5], f64::NAN),
            Err(NmsError::NanThreshold)
        );
    }

    #[test]
    fn score_keys_order_like_the_scores() {
        let ascending = [
            f32::NEG_INFINITY,
            -1e30,
            -1.0,
            -1e-40,
            -0.0,
            0.0,
            1e-40,
            0.5,
            1.0,
            f32::MAX,
            f32::INFINITY,
        ];
        for pair in ascending.windows(2) {
            let (a, b) = (score_key(pair[0]), score_key(pair[1]));
            assert_eq!(
                a.cmp(&b),
                pair[0].partial_cmp(&pair[1]).unwrap(),
                "{} vs {}",
                pair[0],
                pair[1]
            );
        }
    }

    #[test]
    fn empty_input_keeps_nothing() {
        assert_eq!(nms(&[], &[], 0.5), Ok(vec![]));
    }

    #[test]
    fn nan_scores_are_dropped_and_ties_go_by_index() {
        let boxes = [
            car(0.0, 0.0),
            car(10.0, 0.0),
            car(20.0, 0.0),
            car(30.0, 0.0),
        ];
        let kept = nms(&boxes, &[0.5, f32::NAN, 0.9, 0.5], 0.5).unwrap();
        assert_eq!(kept, vec![2, 0, 3]);
    }

    #[test]
    fn negative_and_positive_zero_scores_tie() {
        let boxes = [car(0.0, 0.0), car(10.0, 0.0)];
        assert_eq!(nms(&boxes, &[-0.0, 0.0], 0.5).unwrap(), vec![0, 1]);
    }

    #[test]
    fn iou_equal_to_the_threshold_does_not_suppress() {
        // Same box shifted by half its length: intersection 4, union 12, IoU 1/3.
        let boxes = [car(0.0, 0.0), car(2.0, 0.0)];
        let pair_iou = crate::iou(&boxes[0], &boxes[1]);
        assert_eq!(nms(&boxes, &[0.9, 0.8], pair_iou).unwrap(), vec![0, 1]);
        assert_eq!(nms(&boxes, &[0.9, 0.8], pair_iou - 1e-9).unwrap(), vec![0]);
    }

    #[test]
    fn a_lower_scored_overlap_is_suppressed_even_when_first_in_the_input() {
        let boxes = [car(0.2, 0.0), car(0.0, 0.0), car(50.0, 0.0)];
        assert_eq!(nms(&boxes, &[0.3, 0.8, 0.1], 0.5).unwrap(), vec![1, 2]);
    }
}
