//! Where boxes fall in image 2: the tests that tie BEV detections to what KITTI labels.

use std::ops::ControlFlow;

use pixor_kitti::{Calib, LidarBox};
use rstar::{RTree, AABB};

use crate::spatial::COORDINATE_LIMIT;
use crate::Prediction;

/// Whether the 3D box centre projects into image 2 of `image_size` (width, height)
/// pixels, half-open on both axes: KITTI labels nothing else. False when the centre's
/// depth is at most [`pixor_kitti::MIN_DEPTH`].
pub fn centre_in_image(b: &LidarBox, calib: &Calib, image_size: (u32, u32)) -> bool {
    let Some([u, v]) = calib.project_rect(calib.velo_to_rect([b.x, b.y, b.z])) else {
        return false;
    };
    (0.0..f64::from(image_size.0)).contains(&u) && (0.0..f64::from(image_size.1)).contains(&v)
}

/// The prediction's image 2 box `[left, top, right, bottom]` in pixels: the file's for
/// KITTI results, else its 3D box projected and clipped to `image_size`. `None` for a
/// JSON detection whose box misses the image or whose centre is behind the camera.
pub fn image_box(
    prediction: &Prediction,
    calib: &Calib,
    image_size: (u32, u32),
) -> Option<[f64; 4]> {
    match &prediction.label {
        Some(label) => Some(label.bbox),
        None => calib
            .lidar_to_label(&prediction.lidar, "Car", Some(prediction.score), image_size)
            .map(|l| l.bbox),
    }
}

/// Intersection of two image boxes `[left, top, right, bottom]` over the area of the
/// first: 0 when they are disjoint, touch, or either is empty.
pub fn overlap_of_first(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = a[2].min(b[2]) - a[0].max(b[0]);
    let h = a[3].min(b[3]) - a[1].max(b[1]);
    if w <= 0.0 || h <= 0.0 {
        return 0.0;
    }
    w * h / ((a[2] - a[0]) * (a[3] - a[1]))
}

/// A frame's DontCare regions (image boxes), indexed so that asking whether a detection
/// lies in one costs about the regions that could hold it, not all of them.
///
/// More than a share `s` of box `a` inside region `r` needs their overlap to exceed `s`
/// of `a`'s width and of its height, so `r0 < a2 - s·W`, `r2 > a0 + s·W`, and the same in
/// y: with each region a point `(r0, r1, r2, r3)`, a box query in four dimensions finds
/// just those, where a query by overlap alone would also find every small region inside.
pub(crate) struct DontCareRegions {
    tree: RTree<[f64; 4]>,
    /// Regions with a NaN or a coordinate beyond `±COORDINATE_LIMIT`, which the tree
    /// cannot order or hold as they are: always checked.
    unordered: Vec<[f64; 4]>,
}

impl DontCareRegions {
    pub(crate) fn new(mut boxes: Vec<[f64; 4]>) -> DontCareRegions {
        // A region repeated covers no more than once (a file of one line repeated is the
        // likeliest huge one), and each copy would be checked against every detection.
        boxes.sort_unstable_by_key(|b| b.map(f64::to_bits));
        boxes.dedup_by_key(|b| b.map(f64::to_bits));
        let (points, unordered) = boxes
            .into_iter()
            .partition(|b| b.iter().all(|v| v.abs() < COORDINATE_LIMIT));
        DontCareRegions {
            tree: RTree::bulk_load(points),
            unordered,
        }
    }

    /// Whether more than `share` of `image_box`'s area lies inside one region
    /// ([`overlap_of_first`] above `share`, which must not be negative).
    pub(crate) fn cover(&self, image_box: &[f64; 4], share: f64) -> bool {
        assert!(
            share >= 0.0,
            "a negative share would count regions apart from the box"
        );
        let covers = |region: &[f64; 4]| overlap_of_first(image_box, region) > share;
        if self.unordered.iter().any(covers) {
            return true;
        }
        let [a0, a1, a2, a3] = *image_box;
        let (width, height) = (a2 - a0, a3 - a1);
        let plain = [a0, a1, a2, a3, width, height]
            .iter()
            .all(|v| v.is_finite());
        if !(plain && width > 0.0 && height > 0.0) {
            // Nothing to narrow the search with; such a box is rare, so ask every region.
            return self.tree.iter().any(covers);
        }
        // Widened so that rounding in these bounds cannot shut out a region that covers.
        let slack_x = 1e-9 * (a0.abs() + a2.abs() + width);
        let slack_y = 1e-9 * (a1.abs() + a3.abs() + height);
        let lower = [
            -COORDINATE_LIMIT,
            -COORDINATE_LIMIT,
            a0 + share * width - slack_x,
            a1 + share * height - slack_y,
        ];
        let upper = [
            a2 - share * width + slack_x,
            a3 - share * height + slack_y,
            COORDINATE_LIMIT,
            COORDINATE_LIMIT,
        ];
        let query = AABB::from_corners(lower.map(clamped), upper.map(clamped));
        // The tree's internal iteration, not its iterator, which costs more per region.
        let found = self.tree.locate_in_envelope_int(query, |region| {
            if covers(region) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        found.is_break()
    }
}

fn clamped(v: f64) -> f64 {
    v.clamp(-COORDINATE_LIMIT, COORDINATE_LIMIT)
}
