//! Evaluation of PIXOR detections against KITTI `label_2`: the paper's metric, KITTI's
//! official BEV AP, a JSON report, a paper-style table and precision–recall plots.
//!
//! - [`read_predictions`]: one frame's detections, `pixor detect` JSON (LiDAR frame) or
//!   KITTI result `.txt` (camera frame, converted with the calib).
//! - [`load_dataset`]: the frames of a ground-truth folder with their calib, image size
//!   and predictions (a frame with no prediction file counts as no detections; a
//!   prediction file with no ground truth is an error).
//! - [`evaluate`]: both metrics, as an [`Evaluation`] that gives the [`Report`] (JSON and
//!   table) and the curves for [`plot_pr_curves`].
//! - [`plot_pr_curves`]: the paper-style figure (IoU 0.5–0.9, one panel per range) as PNG
//!   bytes, drawn with plotters' bitmap backend. Text uses a TrueType font found at run
//!   time ([`find_font`]: `PIXOR_PLOT_FONT`, else DejaVu/Liberation Sans); without one the
//!   plot is drawn without text rather than failing.
//!
//! APs are fractions in 0..1 (the table prints percent); `None`/`null` where a bin or
//! difficulty has no ground truth.
//!
//! Both metrics keep, per frame, only the detection–ground truth pairs whose IoU exceeds
//! the lowest threshold they compare it with (0.5 and 0.7; every comparison is strict, so
//! no other pair can change a result), found through an R-tree of box extents: memory and
//! time follow the pairs that overlap, not detections × ground truths.
//!
//! # The paper's metric ([`evaluate_paper`])
//!
//! Car AP in the BEV (LiDAR frame, exact oriented IoU from pixor-geometry) at IoU 0.7 and
//! averaged over 0.5:0.05:0.95, per range 0–30, 30–50, 50–70 and 0–70 m of distance
//! `hypot(x, y)` from the sensor, bins half-open `[min, max)`. Choices where the paper
//! is silent:
//! - ROI: x 0..70, y -40..40 m (closed), the paper's KITTI configuration. Detections outside
//!   it are dropped; Cars outside it are not counted, but like Van/Truck/Tram they still
//!   absorb the detections that overlap them (neither true nor false positive).
//! - Detections whose 3D box centre (JSON: on [`pixor_kitti::CarPrior`]) projects outside
//!   image 2 of its frame are dropped before matching: KITTI labels nothing else. A Car
//!   label whose centre projects outside (a strongly truncated one) is then not counted
//!   either, only ignored, since no detection of it could be kept.
//! - Each bin is matched on its own: its ground truths are the Cars binned by their own
//!   distance, its detections those binned by theirs; a Car of another bin is an ignored
//!   ground truth there. Matching is greedy one-to-one by descending score, each detection
//!   taking the unmatched counted Car it overlaps most; IoU must exceed the threshold
//!   (strictly, as in the devkit). A duplicate is a false positive. A detection left over
//!   whose image box lies more than 70 % inside a DontCare region is ignored.
//! - AP is the area under the precision envelope over all recall steps; equal scores are
//!   one operating point. A bin with no ground truth has no AP (`null`).
//!
//! # KITTI's official BEV AP ([`evaluate_kitti`])
//!
//! A port of the devkit's `evaluate_object.cpp` for Car in the camera frame's x–z plane:
//! the same cleaning (min height 40/25/25 px, occlusion 0/1/2, truncation 0.15/0.3/0.5,
//! Van ignored, other classes not evaluated), the same ground-truth-driven assignment,
//! score thresholds from `getThresholds`, the precision envelope, R11 with 11 sample
//! points (`N_SAMPLE_PTS = 11`, the original devkit) and R40 with 41 (points 1..40). A
//! JSON detection is evaluated through the label `pixor detect --format kitti` would write
//! (3D box on the car prior, image box projected); a KITTI file's own image box is used
//! as is. As in the devkit, only Van is a neighbour class: a detection on a Truck or Tram
//! is a false positive here, unlike in the paper's metric. Where the C++ devkit and its
//! Python port (`kitti_object_eval_python`) differ we follow the C++: a ground truth is
//! too small when its height is below the minimum (the port: at most), and a detection's
//! height is truncated to whole pixels (the port keeps it fractional).
//! Differences from the devkit:
//! - DontCare: the devkit's BEV metric measures detection–DontCare overlap with the
//!   DontCare's degenerate ground box, which is always 0, so DontCare has no effect; we
//!   reproduce that by default, and [`KittiOptions::dontcare_image_overlap`] applies the
//!   devkit's 2D-metric rule instead.
//! - Recall sampling with fewer counted ground truths than samples (41 for R40, 11 for
//!   R11): the devkit's `getThresholds` then under-reports even perfect detections, so each
//!   sample takes the first true positive reaching its recall (see `get_thresholds`);
//!   from that many ground truths on (any real split) it is the devkit's rule verbatim.
//! - Frames are those of the ground-truth folder (the devkit's offline tools evaluate those
//!   with a result file); a class with no detections gets AP 0 rather than no output;
//!   no counted ground truth gives `None` rather than 0.
//! - IoU is exact in f64 (the devkit uses Boost.Geometry; the Python ports a rotated-IoU
//!   kernel), so overlaps that tie 0.7 to ~1e-12 may fall differently.
//! - OpenPCDet's R11 samples the 41-point thresholds at every fourth point; ours follows
//!   the devkit's 11-point run, which can differ in the last digits.

#![deny(missing_docs)]

mod curve;
mod dataset;
mod error;
mod image_plane;
mod kitti;
mod overlaps;
mod paper;
mod plot;
mod predictions;
mod report;
mod spatial;
#[cfg(test)]
mod tests;

pub use curve::{kitti_ap_r11, kitti_ap_r40, monotone_precision, Outcome, PrCurve};
pub use dataset::{load_dataset, Dataset, DatasetPaths, Frame};
pub use error::EvalError;
pub use image_plane::{centre_in_image, image_box, overlap_of_first};
pub use kitti::{evaluate_kitti, Difficulty, KittiOptions, KittiResult, MIN_OVERLAP};
pub use paper::{
    evaluate_paper, RangeBin, RangeResult, Roi, DONTCARE_OVERLAP, HEADLINE_IOU, IOU_THRESHOLDS,
    RANGE_BINS,
};
pub use plot::{envelope_steps, find_font, plot_pr_curves, PLOTTED_IOUS};
pub use predictions::{read_predictions, Prediction};
pub use report::{KittiBevReport, PerDifficulty, PerRange, Report};

/// What [`evaluate`] may be told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalSettings {
    /// The region of the paper's metric; [`Roi::PAPER`] by default.
    pub roi: Roi,
    /// Where KITTI's metric may leave the devkit; the devkit's behaviour by default.
    pub kitti: KittiOptions,
}

impl Default for EvalSettings {
    fn default() -> Self {
        EvalSettings {
            roi: Roi::PAPER,
            kitti: KittiOptions::default(),
        }
    }
}

/// Both metrics over one dataset.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The paper's metric, one result per [`RANGE_BINS`] entry (the curves to plot).
    pub ranges: Vec<RangeResult>,
    /// KITTI's official BEV AP.
    pub kitti: KittiResult,
    /// Both, as JSON and table.
    pub report: Report,
}

/// Runs [`evaluate_paper`] and [`evaluate_kitti`] on `dataset` and builds the [`Report`].
///
/// Refuses what they refuse: [`EvalError::Invalid`] when a metric's overlapping
/// detection–ground truth pairs exceed its memory bound. Costs the two metrics together.
pub fn evaluate(dataset: &Dataset, settings: &EvalSettings) -> Result<Evaluation, EvalError> {
    let ranges = evaluate_paper(&dataset.frames, &settings.roi)?;
    let kitti = evaluate_kitti(&dataset.frames, &settings.kitti)?;
    let report = Report::new(
        dataset.frames.len(),
        dataset.frames_without_predictions.clone(),
        settings.roi,
        &ranges,
        &kitti,
        settings.kitti.dontcare_image_overlap,
    );
    Ok(Evaluation {
        ranges,
        kitti,
        report,
    })
}
