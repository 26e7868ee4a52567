//! KITTI's official bird's-eye-view AP for Car (IoU 0.7), Easy/Moderate/Hard, at 11 and
//! 40 recall points: a port of the devkit's `evaluate_object.cpp` (`cleanData`,
//! `computeStatistics`, `getThresholds`, `eval_class`), in the camera frame like it.

use pixor_geometry::BevBox;
use pixor_kitti::Label;

use crate::curve::{kitti_ap_r11, kitti_ap_r40};
use crate::image_plane::DontCareRegions;
use crate::overlaps::{Overlaps, PairBudget};
use crate::EvalError;
use crate::Frame;

mod devkit;

use devkit::eval_class;
#[cfg(test)]
pub(crate) use devkit::{get_thresholds, N_SAMPLE_PTS};

/// The devkit's difficulty levels, in its order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Difficulty {
    /// Boxes at least 40 px high, fully visible, truncated at most 15 %.
    Easy,
    /// Boxes at least 25 px high, at most partly occluded, truncated at most 30 %.
    Moderate,
    /// Boxes at least 25 px high, at most largely occluded, truncated at most 50 %.
    Hard,
}

impl Difficulty {
    /// Every level, in the order of [`KittiResult`]'s arrays.
    pub const ALL: [Difficulty; 3] = [Difficulty::Easy, Difficulty::Moderate, Difficulty::Hard];

    /// Minimum 2D box height (px), maximum occlusion level and maximum truncation.
    pub(super) fn limits(self) -> (f64, i32, f64) {
        match self {
            Difficulty::Easy => (40.0, 0, 0.15),
            Difficulty::Moderate => (25.0, 1, 0.3),
            Difficulty::Hard => (25.0, 2, 0.5),
        }
    }
}

/// The devkit's BEV overlap for Car (`MIN_OVERLAP[GROUND][CAR]`); a match needs more.
pub const MIN_OVERLAP: f64 = 0.7;

/// Options where this port may leave the devkit's behaviour.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KittiOptions {
    /// Ignore unassigned detections whose image box lies more than [`MIN_OVERLAP`] inside a
    /// DontCare region, as the devkit does for its 2D metric. The devkit's BEV metric
    /// measures that overlap with the DontCare's degenerate ground box (size -1 at
    /// -1000 m), which is always 0, so `false` reproduces the official numbers.
    pub dontcare_image_overlap: bool,
}

/// Easy, Moderate, Hard results.
#[derive(Debug, Clone, PartialEq)]
pub struct KittiResult {
    /// Per difficulty; `None` where no ground truth qualifies (the devkit prints 0).
    pub r11: [Option<f64>; 3],
    /// The same at the 40 recall points of R40.
    pub r40: [Option<f64>; 3],
    /// Ground truths that count for recall, per difficulty.
    pub ground_truth: [usize; 3],
}

/// One object for the devkit: its type, image box and camera-plane (x, z) box.
struct Object {
    kind: String,
    bbox: [f64; 4],
    bev: BevBox,
}

impl Object {
    fn from_label(label: &Label) -> Object {
        // The devkit's polygon: corners R(ry)·(±l/2, ±w/2) about (x, z), with
        // R = [[cos, sin], [-sin, cos]], which is a box of heading -ry in that plane.
        let bev = BevBox::new(
            label.location[0],
            label.location[2],
            -label.rotation_y,
            label.w,
            label.l,
        );
        Object {
            kind: label.kind.clone(),
            bbox: label.bbox,
            bev,
        }
    }

    fn is(&self, kind: &str) -> bool {
        self.kind.eq_ignore_ascii_case(kind)
    }
}

struct KittiFrame<'a> {
    gt: Vec<Object>,
    gt_labels: &'a [Label],
    det: Vec<Object>,
    scores: Vec<f64>,
    /// Row g: the detections whose BEV IoU with ground truth g exceeds [`MIN_OVERLAP`],
    /// the only ones the devkit's assignment considers.
    overlaps: Overlaps,
    /// Per detection: its image box lies more than [`MIN_OVERLAP`] inside a DontCare
    /// region; all false unless [`KittiOptions::dontcare_image_overlap`].
    in_dontcare: Vec<bool>,
}

/// Evaluates Car BEV AP at every difficulty.
///
/// The only error is [`EvalError::Invalid`], when more than 2^25 detection–ground truth
/// pairs over all frames overlap by IoU above [`MIN_OVERLAP`] (boxes stacked by the
/// thousand): the pairs are kept in memory, so their number is bounded. Each difficulty
/// runs the devkit's assignment over all frames once for recall and once per sampled
/// threshold (up to 41 times), each run reading only those pairs.
pub fn evaluate_kitti(frames: &[Frame], options: &KittiOptions) -> Result<KittiResult, EvalError> {
    let mut budget = PairBudget::new();
    let prepared: Vec<KittiFrame> = frames
        .iter()
        .map(|f| prepare(f, options, &mut budget))
        .collect::<Result<_, _>>()?;
    let mut result = KittiResult {
        r11: [None; 3],
        r40: [None; 3],
        ground_truth: [0; 3],
    };
    for (k, difficulty) in Difficulty::ALL.into_iter().enumerate() {
        let (precision, n_gt) = eval_class(&prepared, difficulty);
        result.ground_truth[k] = n_gt;
        if n_gt > 0 {
            result.r11[k] = Some(kitti_ap_r11(&precision));
            result.r40[k] = Some(kitti_ap_r40(&precision));
        }
    }
    Ok(result)
}

/// The camera-frame objects of a frame. A JSON detection gets the label
/// `pixor detect --format kitti` would write for it (its 3D box projected); one that
/// misses the image is left out, as it would be from such a file.
fn prepare<'a>(
    frame: &'a Frame,
    options: &KittiOptions,
    budget: &mut PairBudget,
) -> Result<KittiFrame<'a>, EvalError> {
    let gt: Vec<Object> = frame.ground_truth.iter().map(Object::from_label).collect();
    let mut det = Vec::new();
    let mut scores = Vec::new();
    for p in &frame.predictions {
        let label = match &p.label {
            Some(label) => Some(label.clone()),
            None => frame
                .calib
                .lidar_to_label(&p.lidar, &p.kind, Some(p.score), frame.image_size),
        };
        if let Some(label) = label {
            det.push(Object::from_label(&label));
            scores.push(p.score);
        }
    }
    let overlaps = Overlaps::above(
        &gt.iter().map(|g| g.bev).collect::<Vec<_>>(),
        &det.iter().map(|d| d.bev).collect::<Vec<_>>(),
        MIN_OVERLAP,
        budget,
    )
    .map_err(|e| {
        e.in_frame(
            "KITTI metric",
            &frame.name,
            det.len(),
            gt.len(),
            MIN_OVERLAP,
        )
    })?;
    let in_dontcare = if options.dontcare_image_overlap {
        let regions = gt
            .iter()
            .filter(|g| g.is("DontCare"))
            .map(|g| g.bbox)
            .collect();
        let regions = DontCareRegions::new(regions);
        det.iter()
            .map(|d| regions.cover(&d.bbox, MIN_OVERLAP))
            .collect()
    } else {
        vec![false; det.len()]
    };
    Ok(KittiFrame {
        gt,
        gt_labels: &frame.ground_truth,
        det,
        scores,
        overlaps,
        in_dontcare,
    })
}
