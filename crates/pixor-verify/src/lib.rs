//! Stage-by-stage comparison of a PIXOR pipeline against a reference pipeline.
//!
//! Each stage has its own check and its own named tolerance:
//!
//! * [`voxels`]: the BEV input tensor must equal the reference bit for bit; the cells
//!   that differ are listed.
//! * [`maps`]: a network output map (`cls`, `reg`) may differ from the reference by
//!   [`maps::ATOL`] + [`maps::RTOL`] × the reference map's largest magnitude.
//! * [`detections`]: the two final box sets must match one to one at
//!   IoU ≥ [`detections::MATCH_IOU`], with score and centre differences within
//!   [`detections::SCORE_TOL`] and [`detections::CENTRE_TOL_M`]; a box on one side
//!   only must be one whose fate a score difference within tolerance decides (at the
//!   threshold, or tied in NMS with an overlapping box the other side kept, having
//!   been among the other side's candidates), and is counted as ambiguous.
//!
//! Every report is plain data (serde) with an `ok` verdict, so a front end prints it
//! as a table or as JSON. This crate knows nothing of runtimes or files: it compares
//! slices and boxes that its callers computed.

#![deny(missing_docs)]

pub mod detections;
pub mod maps;
pub mod voxels;

pub use detections::{compare_detections, BoxSets, Decisions, DetectionsReport, ScoredBox};
pub use maps::{compare_map, MapReport};
pub use voxels::{compare_voxels, compare_voxels_allowing, VoxelReport};
