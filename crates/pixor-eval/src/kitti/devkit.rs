//! The devkit's per-class evaluation, function by function: `cleanData`,
//! `computeStatistics`, `getThresholds` and `eval_class` of `evaluate_object.cpp`.

use super::{Difficulty, KittiFrame};

/// `cleanData`: 0 counted, 1 ignored (neighbour class or too hard), -1 not evaluated.
fn clean_data(frame: &KittiFrame, difficulty: Difficulty) -> (Vec<i8>, Vec<i8>, usize) {
    let (min_height, max_occlusion, max_truncation) = difficulty.limits();
    let mut n_gt = 0;
    let ignored_gt = frame
        .gt
        .iter()
        .zip(frame.gt_labels)
        .map(|(g, label)| {
            let valid_class = if g.is("Car") {
                1
            } else if g.is("Van") {
                0
            } else {
                -1
            };
            let height = g.bbox[3] - g.bbox[1];
            let too_hard = label.occluded > max_occlusion
                || label.truncated > max_truncation
                || height < min_height;
            match (valid_class, too_hard) {
                (1, false) => {
                    n_gt += 1;
                    0
                }
                (0, _) | (1, true) => 1,
                _ => -1,
            }
        })
        .collect();
    let ignored_det = frame
        .det
        .iter()
        .map(|d| {
            // The devkit stores a detection's height in an int32_t, truncating it.
            let height = (d.bbox[1] - d.bbox[3]).abs().trunc();
            if height < min_height {
                1
            } else if d.is("Car") {
                0
            } else {
                -1
            }
        })
        .collect();
    (ignored_gt, ignored_det, n_gt)
}

#[derive(Default)]
struct Statistics {
    tp: usize,
    fp: usize,
    /// Scores of the true positives (for the recall thresholds).
    scores: Vec<f64>,
}

/// `computeStatistics`: without `threshold` (recall pass) each ground truth takes its
/// highest-scoring overlapping detection; with it (precision pass) the most
/// overlapping one among those scoring at least `threshold`, and false positives count.
fn compute_statistics(
    frame: &KittiFrame,
    ignored_gt: &[i8],
    ignored_det: &[i8],
    threshold: Option<f64>,
) -> Statistics {
    let compute_fp = threshold.is_some();
    let below_threshold: Vec<bool> = frame
        .scores
        .iter()
        .map(|&s| threshold.is_some_and(|t| s < t))
        .collect();
    let mut assigned = vec![false; frame.det.len()];
    let mut stat = Statistics::default();
    for (g, &gt_state) in ignored_gt.iter().enumerate() {
        if gt_state == -1 {
            continue;
        }
        let mut det_idx = None;
        let mut best_score = NO_DETECTION;
        let mut max_overlap = 0.0;
        let mut assigned_ignored_det = false;
        // Detections ascending, each overlapping more than MIN_OVERLAP: the devkit's loop
        // over all detections with those at or below it skipped.
        for &(d, overlap) in frame.overlaps.row(g) {
            if ignored_det[d] == -1 || assigned[d] || below_threshold[d] {
                continue;
            }
            if !compute_fp {
                if frame.scores[d] > best_score {
                    det_idx = Some(d);
                    best_score = frame.scores[d];
                }
            } else if (overlap > max_overlap || assigned_ignored_det) && ignored_det[d] == 0 {
                max_overlap = overlap;
                det_idx = Some(d);
                assigned_ignored_det = false;
            } else if det_idx.is_none() && ignored_det[d] == 1 {
                det_idx = Some(d);
                assigned_ignored_det = true;
            }
        }
        match det_idx {
            // A missed counted ground truth (the devkit's FN) only matters through n_gt.
            None => {}
            Some(d) if gt_state == 1 || ignored_det[d] == 1 => assigned[d] = true,
            Some(d) => {
                stat.tp += 1;
                stat.scores.push(frame.scores[d]);
                assigned[d] = true;
            }
        }
    }
    if compute_fp {
        // The devkit then assigns each still open detection inside a DontCare region to
        // it (`in_dontcare` is all false without that option): it is no false positive.
        stat.fp = (0..frame.det.len())
            .filter(|&d| !(assigned[d] || ignored_det[d] != 0 || below_threshold[d]))
            .filter(|&d| !frame.in_dontcare[d])
            .count();
    }
    stat
}

/// The devkit's number of recall sample points (`N_SAMPLE_PTS`): recall 0, 1/40, ..., 1.
pub(crate) const N_SAMPLE_PTS: usize = 41;

/// The devkit's `NO_DETECTION`: the score a ground truth's recall-pass candidate must beat.
const NO_DETECTION: f64 = -10_000_000.0;

/// `getThresholds`, verbatim: the scores of the true positives, highest first, each
/// taken when its recall is the nearest to the next of the [`N_SAMPLE_PTS`] recall
/// samples (the last one always).
///
/// Each taken score moves on by one sample, so one true positive serves one sample at
/// most: with fewer true positives than samples the later samples get no threshold and
/// their precision stays 0 (4 perfect detections of 4 cars give R40 = 3/40). KITTI's
/// figures are defined so, and this follows them; the paper's metric ([`crate::paper`])
/// is the one without that floor.
pub(crate) fn get_thresholds(scores: &mut [f64], n_gt: usize) -> Vec<f64> {
    scores.sort_by(|a, b| b.total_cmp(a));
    let n_gt = n_gt as f64;
    let mut thresholds = Vec::new();
    let mut current_recall = 0.0;
    for i in 0..scores.len() {
        let l_recall = (i + 1) as f64 / n_gt;
        let last = i + 1 == scores.len();
        let r_recall = if last {
            l_recall
        } else {
            (i + 2) as f64 / n_gt
        };
        if (r_recall - current_recall) < (current_recall - l_recall) && !last {
            continue;
        }
        thresholds.push(scores[i]);
        current_recall += 1.0 / (N_SAMPLE_PTS as f64 - 1.0);
    }
    thresholds
}

/// `eval_class`: precision at the [`N_SAMPLE_PTS`] recall samples (each the maximum of
/// itself and all later ones; 0 where no threshold was taken) and the number of counted
/// ground truths.
pub(super) fn eval_class(frames: &[KittiFrame], difficulty: Difficulty) -> (Vec<f64>, usize) {
    let mut n_gt = 0;
    let mut scores = Vec::new();
    let mut cleaned = Vec::with_capacity(frames.len());
    for frame in frames {
        let (ignored_gt, ignored_det, frame_gt) = clean_data(frame, difficulty);
        n_gt += frame_gt;
        scores.extend(compute_statistics(frame, &ignored_gt, &ignored_det, None).scores);
        cleaned.push((ignored_gt, ignored_det));
    }
    let thresholds = get_thresholds(&mut scores, n_gt);
    let mut precision = vec![0.0; N_SAMPLE_PTS];
    // The devkit writes past its 41 entries if more thresholds were taken (only float
    // rounding of the recall steps could do that); those are dropped here.
    for (t, &threshold) in thresholds.iter().enumerate().take(N_SAMPLE_PTS) {
        let (mut tp, mut fp) = (0, 0);
        for (frame, (ignored_gt, ignored_det)) in frames.iter().zip(&cleaned) {
            let stat = compute_statistics(frame, ignored_gt, ignored_det, Some(threshold));
            tp += stat.tp;
            fp += stat.fp;
        }
        // The devkit divides unguarded: 0/0 (the threshold's detection taken by an
        // ignored ground truth in this pass, and nothing else counted) is NaN there and
        // turns its AP into nan; it is precision 0 here.
        precision[t] = if tp + fp == 0 {
            0.0
        } else {
            tp as f64 / (tp + fp) as f64
        };
    }
    for t in (0..thresholds.len().min(N_SAMPLE_PTS).saturating_sub(1)).rev() {
        precision[t] = precision[t].max(precision[t + 1]);
    }
    (precision, n_gt)
}
