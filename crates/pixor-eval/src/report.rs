//! The results as JSON (fractions in 0..1, `null` where undefined) and as a text table
//! laid out like the paper's (percent).

use std::collections::BTreeMap;

use crate::kitti::KittiResult;
use crate::paper::{RangeResult, Roi, HEADLINE_IOU, IOU_THRESHOLDS};

/// One value per range bin, under the paper's bin names.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PerRange<T> {
    /// 0–30 m.
    #[serde(rename = "0-30")]
    pub near: T,
    /// 30–50 m.
    #[serde(rename = "30-50")]
    pub middle: T,
    /// 50–70 m.
    #[serde(rename = "50-70")]
    pub far: T,
    /// 0–70 m, the other three together.
    #[serde(rename = "0-70")]
    pub all: T,
}

impl<T: Copy> PerRange<T> {
    /// From values in [`crate::RANGE_BINS`] order.
    fn from_bins(values: &[T]) -> PerRange<T> {
        PerRange {
            near: values[0],
            middle: values[1],
            far: values[2],
            all: values[3],
        }
    }

    fn as_array(&self) -> [T; 4] {
        [self.near, self.middle, self.far, self.all]
    }
}

/// One value per KITTI difficulty level.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PerDifficulty<T> {
    /// [`crate::Difficulty::Easy`].
    pub easy: T,
    /// [`crate::Difficulty::Moderate`].
    pub moderate: T,
    /// [`crate::Difficulty::Hard`].
    pub hard: T,
}

impl<T: Copy> PerDifficulty<T> {
    fn from_array(values: [T; 3]) -> PerDifficulty<T> {
        PerDifficulty {
            easy: values[0],
            moderate: values[1],
            hard: values[2],
        }
    }

    fn as_array(&self) -> [T; 3] {
        [self.easy, self.moderate, self.hard]
    }
}

/// KITTI's official BEV AP for Car at IoU 0.7, as [`crate::KittiResult`] gives it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct KittiBevReport {
    /// R11: the mean of every fourth of the devkit's 41 recall samples; `None` where no
    /// ground truth counts.
    pub r11: PerDifficulty<Option<f64>>,
    /// R40: the mean of samples 1..40 of the 41; `None` where no ground truth counts.
    pub r40: PerDifficulty<Option<f64>>,
    /// Ground truths counted for recall at each difficulty.
    pub ground_truth: PerDifficulty<usize>,
    /// Whether DontCare regions were applied in the image plane (see
    /// [`crate::KittiOptions::dontcare_image_overlap`]).
    pub dontcare_image_overlap: bool,
}

/// Everything `pixor eval --json` writes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// Frames evaluated (those with ground truth).
    pub frames: usize,
    /// Frames with ground truth but no prediction file, counted as no detections.
    pub frames_without_predictions: Vec<String>,
    /// The region the paper's metric evaluated.
    pub roi: Roi,
    /// The paper's AP at its headline IoU 0.7; `None` for a bin without ground truth.
    #[serde(rename = "ap_0.7")]
    pub ap_07: PerRange<Option<f64>>,
    /// The paper's AP averaged over IoU 0.5:0.05:0.95; `None` for a bin without ground
    /// truth.
    pub ap_avg: PerRange<Option<f64>>,
    /// AP at each IoU threshold, keyed `"0.50"`, `"0.55"`, ...
    pub ap_by_iou: BTreeMap<String, PerRange<Option<f64>>>,
    /// Car ground truths counted in each range bin.
    pub ground_truth: PerRange<usize>,
    /// KITTI's official BEV AP.
    pub kitti_bev: KittiBevReport,
}

impl Report {
    /// The report of one evaluation: `ranges` as [`crate::evaluate_paper`] returns them
    /// (in [`crate::RANGE_BINS`] order; panics with fewer than four), `kitti` from
    /// [`crate::evaluate_kitti`] and the settings they ran with.
    pub fn new(
        frames: usize,
        frames_without_predictions: Vec<String>,
        roi: Roi,
        ranges: &[RangeResult],
        kitti: &KittiResult,
        dontcare_image_overlap: bool,
    ) -> Report {
        let per_range = |f: &dyn Fn(&RangeResult) -> Option<f64>| {
            PerRange::from_bins(&ranges.iter().map(f).collect::<Vec<_>>())
        };
        let ap_by_iou = IOU_THRESHOLDS
            .iter()
            .map(|&t| (format!("{t:.2}"), per_range(&|r| r.ap_at(t))))
            .collect();
        Report {
            frames,
            frames_without_predictions,
            roi,
            ap_07: per_range(&|r| r.ap_at(HEADLINE_IOU)),
            ap_avg: per_range(&|r| r.ap_avg()),
            ap_by_iou,
            ground_truth: PerRange::from_bins(
                &ranges.iter().map(|r| r.ground_truth).collect::<Vec<_>>(),
            ),
            kitti_bev: KittiBevReport {
                r11: PerDifficulty::from_array(kitti.r11),
                r40: PerDifficulty::from_array(kitti.r40),
                ground_truth: PerDifficulty::from_array(kitti.ground_truth),
                dontcare_image_overlap,
            },
        }
    }

    /// The report as pretty-printed JSON with a final newline: fractions in 0..1, `null`
    /// where undefined.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a report of numbers and strings serializes")
            + "\n"
    }

    /// The paper's table (AP in percent) and KITTI's, as text, `n/a` where undefined,
    /// followed by the frames that had no prediction file.
    pub fn table(&self) -> String {
        let percent =
            |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |v| format!("{:.2}", 100.0 * v));
        let mut out = format!(
            "Car BEV AP (%), {} frame(s), ranges by distance from the sensor (m)\n",
            self.frames
        );
        out += &format!(
            "{:<22}{:>9}{:>9}{:>9}{:>9}\n",
            "", "0-30", "30-50", "50-70", "0-70"
        );
        for (name, row) in [
            ("AP @ IoU 0.7", &self.ap_07),
            ("AP_avg 0.5:0.95", &self.ap_avg),
        ] {
            out += &format!("{name:<22}");
            for v in row.as_array() {
                out += &format!("{:>9}", percent(v));
            }
            out += "\n";
        }
        out += &format!("{:<22}", "ground truth");
        for n in self.ground_truth.as_array() {
            out += &format!("{n:>9}");
        }
        out += "\n\nKITTI official BEV AP (%), Car, IoU 0.7\n";
        out += &format!("{:<22}{:>9}{:>9}{:>9}\n", "", "Easy", "Moderate", "Hard");
        for (name, row) in [
            ("AP R11", &self.kitti_bev.r11),
            ("AP R40", &self.kitti_bev.r40),
        ] {
            out += &format!("{name:<22}");
            for v in row.as_array() {
                out += &format!("{:>9}", percent(v));
            }
            out += "\n";
        }
        out += &format!("{:<22}", "ground truth");
        for n in self.kitti_bev.ground_truth.as_array() {
            out += &format!("{n:>9}");
        }
        out += "\n";
        if !self.frames_without_predictions.is_empty() {
            out += &format!(
                "\n{} frame(s) had no prediction file and count as no detections: {}\n",
                self.frames_without_predictions.len(),
                self.frames_without_predictions.join(", ")
            );
        }
        out
    }
}
