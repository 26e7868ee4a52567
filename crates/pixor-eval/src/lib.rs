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
//! How it differs from KITTI's (below), which has an external evaluator where this one has
//! none: the LiDAR frame and distance bins instead of difficulties (no occlusion,
//! truncation or image-height filter: every Car in the ROI and the image counts);
//! detection-driven greedy matching by score, where KITTI's is ground-truth driven (the
//! highest score for recall, the greatest overlap for precision); Van, Truck and Tram all
//! absorb detections (KITTI: Van only); DontCare applies through the image overlap
//! (KITTI's BEV metric: never); and the area under the whole envelope, every recall step,
//! where KITTI samples 41 recall points with one true positive each, so small sets are not
//! floored.
//!
//! # KITTI's official BEV AP ([`evaluate_kitti`])
//!
//! KITTI's object devkit, `evaluate_object_3d_offline.cpp` as kept in prclibo/kitti_eval
//! (<https://github.com/prclibo/kitti_eval>), for Car in the camera frame's x–z plane,
//! function by function (`cleanData`, `computeStatistics`, `getThresholds`,
//! `eval_class`); the tests hold it to the devkit's own output on committed fixture sets
//! (`tests/devkit/`, made by `tools/kitti_devkit/make_fixtures.sh`) to four decimals of a
//! percent. The definition, per difficulty:
//! - **Cleaning.** Easy / Moderate / Hard: a Car label counts when its occlusion is at
//!   most 0/1/2, its truncation at most 0.15/0.3/0.5 and its image box at least
//!   40/25/25 px high (`y2 - y1`, fractional); a Car that misses a limit, and every Van,
//!   is ignored (it may absorb a detection, which is then neither true nor false); other
//!   labels play no part. A detection is ignored when its image box height, truncated to
//!   whole pixels (`int32_t`), is below the minimum, whatever its class; otherwise only
//!   `Car` detections (any letter case) are evaluated.
//! - **Recall pass.** Each not-ignored ground truth, in file order, takes the unassigned
//!   evaluated detection of highest score (first in file order on ties) among those whose
//!   BEV IoU exceeds 0.7; the scores of the pairs where both count are the true positives.
//! - **Thresholds** (`getThresholds`): those scores, highest first, each taken when its
//!   recall `(i+1)/n_gt` is nearer the next of the 41 recall samples 0, 1/40, ..., 1 than
//!   the following one's (the last always); each taken score moves on by one sample. So one
//!   true positive serves one sample at most: with fewer true positives than 41 the later
//!   samples get no threshold, and a set of few cars scores low even when perfect (4 of 4
//!   found: R40 = 3/40, R11 = 1/11). That is KITTI's definition, kept here for any number
//!   of ground truths; the paper's metric above has no such floor.
//! - **Precision pass**, per threshold: detections scoring below it are dropped; each
//!   ground truth takes the overlapping detection of greatest IoU, preferring a counted
//!   one to an ignored one; true positives, and false positives (evaluated detections left
//!   unassigned), summed over all frames; precision `tp / (tp + fp)`, then each sample
//!   the maximum of itself and every later one, 0 where no threshold was taken.
//! - **AP.** R11: the mean of every fourth of the 41 samples (recall 0, 0.1, ..., 1;
//!   `N_SAMPLE_PTS = 41`, summed `i += 4`, `/ 11`). R40 (KITTI's 2019 update, Simonelli
//!   et al.): the mean of samples 1..40.
//! - **DontCare.** The devkit measures detection–DontCare overlap with the DontCare's
//!   ground box (size -1 at -1000 m), which is always 0 in its BEV metric, so DontCare
//!   changes nothing; [`KittiOptions::dontcare_image_overlap`] applies its 2D metric's
//!   image-box rule instead (then the numbers are not KITTI's).
//!
//! A JSON detection is evaluated through the label `pixor detect --format kitti` would
//! write (3D box on the car prior, image box projected); a KITTI file's own image box is
//! used as is. Where the devkit and its Python port (`kitti_object_eval_python`) differ
//! this follows the devkit (strict minimum height, truncated detection height).
//! Where `pixor eval` leaves the devkit, and why:
//! - Frames are those of the ground-truth folder, a frame without a prediction file
//!   counting as no detections (and listed); the devkit's offline evaluator takes the
//!   frames that have a result file. Give both the same split.
//! - No counted ground truth gives `None` (printed `-`) where the devkit prints 0; a class
//!   with no detection at all gets AP 0 where the devkit prints nothing.
//! - A result line without a score is an error naming the file; the devkit skips it.
//! - IoU is exact in f64 (the devkit uses Boost.Geometry), so overlaps that tie 0.7 to
//!   ~1e-12 may fall differently; the devkit's sums are in float (about 1e-6 of a point;
//!   the reference numbers were made with them in double).
//! - Precision 0/0 (a threshold's detection taken by an ignored ground truth, nothing else
//!   counted) is NaN in the devkit, 0 here.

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
