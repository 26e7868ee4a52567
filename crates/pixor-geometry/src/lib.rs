//! Oriented bird's-eye-view boxes, their exact IoU and greedy non-maximum suppression.
//!
//! [`BevBox`] is a box on the ground plane (centre, heading, width, length).
//! [`iou`] and [`intersection_area`] are exact in f64: convex clipping of one
//! rectangle by the other and the shoelace area, after a bounding-circle rejection.
//! [`nms`] is the detector's greedy suppression on top of the same IoU, with the
//! candidate order fixed (descending score, ties by index) so its output can be
//! compared with a reference index for index.
//!
//! The Python references are `tools/iou_reference.py` and `tools/nms_reference.py`
//! (shapely); the integration tests compare against them.

#![deny(missing_docs)]

mod bev_box;
mod clip;
mod iou;
mod nms;

pub use bev_box::BevBox;
pub use iou::{intersection_area, iou};
pub use nms::{nms, NmsError};
