//! The PIXOR paper's metric: BEV AP on Car by range (0–30, 30–50, 50–70, 0–70 m), at IoU
//! 0.7 and averaged over IoU 0.5:0.05:0.95, with one-to-one greedy matching by score.

use pixor_geometry::BevBox;

use crate::curve::{Outcome, PrCurve};
use crate::image_plane::{centre_in_image, image_box, DontCareRegions};
use crate::overlaps::{Overlaps, PairBudget};
use crate::EvalError;
use crate::Frame;

/// IoU thresholds of AP_avg: 0.5, 0.55, ..., 0.95 (written out so none is off by rounding).
pub const IOU_THRESHOLDS: [f64; 10] = [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95];

/// The paper's headline threshold.
pub const HEADLINE_IOU: f64 = 0.7;

/// Share of a detection's image box inside a DontCare region above which an unmatched
/// detection is ignored: the devkit's criterion for DontCare areas (its Car overlap 0.7).
pub const DONTCARE_OVERLAP: f64 = 0.7;

/// Classes whose boxes neither count as ground truth nor make a detection false.
const IGNORED_CLASSES: [&str; 3] = ["Van", "Truck", "Tram"];

/// A distance band, `min <= d < max` metres from the sensor in the BEV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBin {
    /// The bin's name in the paper's table and in the JSON report, e.g. `30-50`.
    pub name: &'static str,
    /// Lower bound (included), metres.
    pub min: f64,
    /// Upper bound (excluded), metres.
    pub max: f64,
}

impl RangeBin {
    /// Whether `distance` lies in `[min, max)`; false for NaN.
    pub fn contains(&self, distance: f64) -> bool {
        (self.min..self.max).contains(&distance)
    }
}

/// The paper's bins, in its table order.
pub const RANGE_BINS: [RangeBin; 4] = [
    RangeBin {
        name: "0-30",
        min: 0.0,
        max: 30.0,
    },
    RangeBin {
        name: "30-50",
        min: 30.0,
        max: 50.0,
    },
    RangeBin {
        name: "50-70",
        min: 50.0,
        max: 70.0,
    },
    RangeBin {
        name: "0-70",
        min: 0.0,
        max: 70.0,
    },
];

/// The evaluated region of the LiDAR ground plane, closed intervals in metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Roi {
    /// `[min, max]` along LiDAR x (forward), metres.
    pub x: [f64; 2],
    /// `[min, max]` along LiDAR y (left), metres.
    pub y: [f64; 2],
}

impl Roi {
    /// The region of the paper's KITTI configuration (`models/*.toml`): 70 m ahead, ±40 m.
    pub const PAPER: Roi = Roi {
        x: [0.0, 70.0],
        y: [-40.0, 40.0],
    };

    /// Whether the ground point (x, y) lies in the region, bounds included; false for NaN.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.x[0]..=self.x[1]).contains(&x) && (self.y[0]..=self.y[1]).contains(&y)
    }
}

/// The metric of one range bin.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeResult {
    /// The bin evaluated.
    pub bin: RangeBin,
    /// Car ground truths counted in this bin (the recall denominator).
    pub ground_truth: usize,
    /// One curve per [`IOU_THRESHOLDS`] entry; `None` when the bin has no ground truth.
    pub curves: Vec<Option<PrCurve>>,
}

impl RangeResult {
    /// AP at one of the [`IOU_THRESHOLDS`] (matched to within 1e-9); `None` for any other
    /// threshold and when the bin has no ground truth.
    pub fn ap_at(&self, threshold: f64) -> Option<f64> {
        let index = IOU_THRESHOLDS
            .iter()
            .position(|t| (t - threshold).abs() < 1e-9)?;
        self.curves[index].as_ref().map(PrCurve::average_precision)
    }

    /// Mean AP over [`IOU_THRESHOLDS`]; `None` when the bin has no ground truth.
    pub fn ap_avg(&self) -> Option<f64> {
        let aps: Option<Vec<f64>> = self
            .curves
            .iter()
            .map(|c| c.as_ref().map(PrCurve::average_precision))
            .collect();
        aps.map(|aps| aps.iter().sum::<f64>() / aps.len() as f64)
    }
}

/// A ground truth seen by the paper metric, in the LiDAR frame.
struct GroundTruth {
    bev: BevBox,
    distance: f64,
    /// A Car inside the ROI whose centre is in the image; everything else is ignored.
    counted: bool,
}

struct Detection {
    bev: BevBox,
    score: f64,
    distance: f64,
    in_dontcare: bool,
}

/// One frame reduced to what the metric reads, with its overlapping pairs.
struct PreparedFrame {
    ground_truth: Vec<GroundTruth>,
    /// Sorted by descending score (ties keep file order).
    detections: Vec<Detection>,
    /// Row d: the ground truths detection d overlaps by more than the lowest of
    /// [`IOU_THRESHOLDS`]. Every comparison is strict, so no other pair can matter.
    overlaps: Overlaps,
}

/// Evaluates every bin of [`RANGE_BINS`] at every threshold of [`IOU_THRESHOLDS`], one
/// result per bin in that order.
///
/// The only error is [`EvalError::Invalid`], when more than 2^25 detection–ground truth
/// pairs over all frames overlap by IoU above the lowest threshold (boxes stacked by the
/// thousand): the pairs are kept in memory, so their number is bounded. Each bin and
/// threshold matches all frames anew (40 runs), each run reading only those pairs.
pub fn evaluate_paper(frames: &[Frame], roi: &Roi) -> Result<Vec<RangeResult>, EvalError> {
    let mut budget = PairBudget::new();
    let prepared: Vec<PreparedFrame> = frames
        .iter()
        .map(|f| prepare(f, roi, &mut budget))
        .collect::<Result<_, _>>()?;
    Ok(RANGE_BINS
        .iter()
        .map(|bin| {
            let ground_truth = prepared
                .iter()
                .flat_map(|f| &f.ground_truth)
                .filter(|g| g.counted && bin.contains(g.distance))
                .count();
            let curves = IOU_THRESHOLDS
                .iter()
                .map(|&threshold| {
                    let outcomes: Vec<Outcome> = prepared
                        .iter()
                        .flat_map(|f| match_frame(f, bin, threshold))
                        .collect();
                    PrCurve::from_outcomes(&outcomes, ground_truth)
                })
                .collect();
            RangeResult {
                bin: *bin,
                ground_truth,
                curves,
            }
        })
        .collect())
}

/// Greedy one-to-one matching in one bin: each detection, best score first, takes the
/// unmatched counted ground truth of this bin it overlaps most, if above `threshold`.
/// A detection left over is ignored when it overlaps a ground truth not counted here
/// (another class, another bin, outside the ROI) or lies in a DontCare area; else false.
fn match_frame(frame: &PreparedFrame, bin: &RangeBin, threshold: f64) -> Vec<Outcome> {
    let counted = |g: usize| {
        let truth = &frame.ground_truth[g];
        truth.counted && bin.contains(truth.distance)
    };
    let mut matched = vec![false; frame.ground_truth.len()];
    let mut outcomes = Vec::new();
    for (d, detection) in frame.detections.iter().enumerate() {
        if !bin.contains(detection.distance) {
            continue;
        }
        // Ground truths ascending, as a dense row would be scanned: of equal IoUs the
        // last wins (`max_by`), the same one as before the rows were sparse.
        let overlaps = frame.overlaps.row(d);
        let best = overlaps
            .iter()
            .filter(|&&(g, iou)| counted(g) && !matched[g] && iou > threshold)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some(&(g, _)) = best {
            matched[g] = true;
            outcomes.push(Outcome {
                score: detection.score,
                true_positive: true,
            });
            continue;
        }
        let on_ignored = overlaps
            .iter()
            .any(|&(g, iou)| !counted(g) && iou > threshold);
        if !on_ignored && !detection.in_dontcare {
            outcomes.push(Outcome {
                score: detection.score,
                true_positive: false,
            });
        }
    }
    outcomes
}

fn prepare(frame: &Frame, roi: &Roi, budget: &mut PairBudget) -> Result<PreparedFrame, EvalError> {
    let calib = &frame.calib;
    let mut ground_truth = Vec::new();
    let mut dontcare_boxes = Vec::new();
    for label in &frame.ground_truth {
        let is_car = label.kind.eq_ignore_ascii_case("Car");
        if label.kind.eq_ignore_ascii_case("DontCare") {
            dontcare_boxes.push(label.bbox);
        } else if is_car
            || IGNORED_CLASSES
                .iter()
                .any(|c| label.kind.eq_ignore_ascii_case(c))
        {
            let b = calib.label_to_lidar(label);
            let bev = BevBox::new(b.x, b.y, b.yaw, b.w, b.l);
            let counted =
                is_car && roi.contains(b.x, b.y) && centre_in_image(&b, calib, frame.image_size);
            ground_truth.push(GroundTruth {
                bev,
                distance: b.x.hypot(b.y),
                counted,
            });
        }
    }
    let dontcare = DontCareRegions::new(dontcare_boxes);
    let mut detections: Vec<Detection> = frame
        .predictions
        .iter()
        .filter(|p| p.kind.eq_ignore_ascii_case("Car"))
        .filter(|p| {
            roi.contains(p.bev.x, p.bev.y) && centre_in_image(&p.lidar, calib, frame.image_size)
        })
        .map(|p| Detection {
            bev: p.bev,
            score: p.score,
            distance: p.bev.x.hypot(p.bev.y),
            in_dontcare: image_box(p, calib, frame.image_size)
                .is_some_and(|b| dontcare.cover(&b, DONTCARE_OVERLAP)),
        })
        .collect();
    detections.sort_by(|a, b| b.score.total_cmp(&a.score));
    let lowest_threshold = IOU_THRESHOLDS.iter().copied().fold(f64::INFINITY, f64::min);
    let overlaps = Overlaps::above(
        &detections.iter().map(|d| d.bev).collect::<Vec<_>>(),
        &ground_truth.iter().map(|g| g.bev).collect::<Vec<_>>(),
        lowest_threshold,
        budget,
    )
    .map_err(|e| {
        e.in_frame(
            "paper metric",
            &frame.name,
            detections.len(),
            ground_truth.len(),
            lowest_threshold,
        )
    })?;
    Ok(PreparedFrame {
        ground_truth,
        detections,
        overlaps,
    })
}
