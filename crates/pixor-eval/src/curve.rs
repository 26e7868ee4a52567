//! Precision–recall curves and the three ways this crate turns one into an AP: the area
//! under the monotone curve (all points), and KITTI's 11- and 40-point samplings.

/// One scored decision after matching: a true or a false positive (ignored detections
/// are left out before a curve is built).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The detection's confidence; curves rank outcomes by it, highest first.
    pub score: f64,
    /// Whether the detection was matched to a counted ground truth.
    pub true_positive: bool,
}

/// A precision–recall curve: one point per distinct score, in descending score order.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct PrCurve {
    /// Recall at each operating point, non-decreasing, in 0..=1.
    pub recall: Vec<f64>,
    /// Precision at each operating point (raw, not the envelope), in 0..=1.
    pub precision: Vec<f64>,
}

impl PrCurve {
    /// The curve of `outcomes` against `ground_truth` positives.
    ///
    /// Detections with equal scores are one operating point (the curve is evaluated only
    /// where the score threshold can separate detections), so the result does not depend
    /// on the order of ties. `None` when there is no ground truth: recall is undefined.
    /// Copies and sorts `outcomes`: O(n log n) time, O(n) memory.
    pub fn from_outcomes(outcomes: &[Outcome], ground_truth: usize) -> Option<PrCurve> {
        if ground_truth == 0 {
            return None;
        }
        let mut sorted = outcomes.to_vec();
        sorted.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut curve = PrCurve::default();
        let (mut tp, mut fp) = (0usize, 0usize);
        for (i, outcome) in sorted.iter().enumerate() {
            if outcome.true_positive {
                tp += 1;
            } else {
                fp += 1;
            }
            let last_of_tie = sorted
                .get(i + 1)
                .is_none_or(|next| next.score != outcome.score);
            if last_of_tie {
                curve.recall.push(tp as f64 / ground_truth as f64);
                curve.precision.push(tp as f64 / (tp + fp) as f64);
            }
        }
        Some(curve)
    }

    /// The area under the curve with precision made monotone (each point takes the best
    /// precision at its recall or beyond), summed over every recall step: the PASCAL VOC
    /// 2010+ "all points" AP. An empty curve (no detections) has AP 0. O(n), one
    /// allocation for the envelope.
    pub fn average_precision(&self) -> f64 {
        let monotone = monotone_precision(&self.precision);
        let mut previous_recall = 0.0;
        let mut area = 0.0;
        for (recall, precision) in self.recall.iter().zip(monotone) {
            area += (recall - previous_recall) * precision;
            previous_recall = *recall;
        }
        area
    }
}

/// `p[i] = max(p[i..])`: the precision envelope, as a new vector of the same length; O(n).
pub fn monotone_precision(precision: &[f64]) -> Vec<f64> {
    let mut out = precision.to_vec();
    for i in (0..out.len().saturating_sub(1)).rev() {
        out[i] = out[i].max(out[i + 1]);
    }
    out
}

/// KITTI's 11-point AP as its devkit computes it: from the precision at the 41 recall
/// samples 0, 1/40, ..., 1, the mean of every fourth (recall 0, 0.1, ..., 1).
///
/// Debug builds panic unless there are exactly 41 samples; release builds sum every
/// fourth of whatever is given and divide by 11.
pub fn kitti_ap_r11(precision_at_samples: &[f64]) -> f64 {
    debug_assert_eq!(precision_at_samples.len(), 41);
    precision_at_samples.iter().step_by(4).sum::<f64>() / 11.0
}

/// KITTI's 40-point AP (Simonelli et al., ICCV 2019) from the precision at the same 41
/// recall samples: the mean of all but the one at recall 0.
///
/// Debug builds panic unless there are exactly 41 samples; release builds divide the sum
/// of all but the first by 40, and panic on an empty slice.
pub fn kitti_ap_r40(precision_at_samples: &[f64]) -> f64 {
    debug_assert_eq!(precision_at_samples.len(), 41);
    precision_at_samples[1..].iter().sum::<f64>() / 40.0
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXACT: f64 = 1e-12;

    fn outcomes(list: &[(f64, bool)]) -> Vec<Outcome> {
        list.iter()
            .map(|&(score, true_positive)| Outcome {
                score,
                true_positive,
            })
            .collect()
    }

    #[test]
    fn all_point_ap_of_a_hand_built_curve() {
        // 4 ground truths; ranked TP, FP, TP, TP: recall .25 .25 .5 .75, precision
        // 1 .5 .667 .75 -> envelope 1 .75 .75 .75 -> AP = .25 + .25*.75 + .25*.75 = .625.
        let curve = PrCurve::from_outcomes(
            &outcomes(&[(0.9, true), (0.8, false), (0.7, true), (0.6, true)]),
            4,
        )
        .unwrap();
        assert!(
            (curve.average_precision() - 0.625).abs() < EXACT,
            "{}",
            curve.average_precision()
        );
    }

    #[test]
    fn ties_are_one_operating_point() {
        // A TP and an FP at the same score: whichever comes first, one point at
        // recall 1, precision 1/2, so AP 0.5.
        for order in [[(0.5, true), (0.5, false)], [(0.5, false), (0.5, true)]] {
            let curve = PrCurve::from_outcomes(&outcomes(&order), 1).unwrap();
            assert_eq!(
                (curve.recall.clone(), curve.precision.clone()),
                (vec![1.0], vec![0.5])
            );
            assert!((curve.average_precision() - 0.5).abs() < EXACT);
        }
    }

    #[test]
    fn no_ground_truth_has_no_curve_and_no_detections_ap_zero() {
        assert!(PrCurve::from_outcomes(&outcomes(&[(0.9, false)]), 0).is_none());
        assert_eq!(
            PrCurve::from_outcomes(&[], 3).unwrap().average_precision(),
            0.0
        );
    }

    #[test]
    fn kitti_samplings_of_a_hand_built_envelope() {
        // Precision 1 up to recall 0.5, then 0.5 up to recall 1, at the devkit's 41
        // samples: R11 takes recall 0, 0.1, ..., 1: (6*1 + 5*0.5)/11; R40 = (20*1 + 20*0.5)/40.
        let r41: Vec<f64> = (0..41).map(|i| if i <= 20 { 1.0 } else { 0.5 }).collect();
        assert!((kitti_ap_r11(&r41) - 8.5 / 11.0).abs() < EXACT);
        assert!((kitti_ap_r40(&r41) - 0.75).abs() < EXACT);
        // Only every fourth sample counts for R11.
        let odd: Vec<f64> = (0..41)
            .map(|i| if i % 4 == 0 { 0.0 } else { 1.0 })
            .collect();
        assert_eq!(kitti_ap_r11(&odd), 0.0);
    }
}
