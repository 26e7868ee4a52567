//! KITTI object-benchmark formats and the camera ↔ LiDAR box conversion PIXOR needs.
//!
//! - [`read_velodyne`]: a sweep as [`Point`]s (x, y, z, reflectance, LiDAR frame).
//! - [`Calib`]: the calib file, with `velo_to_rect`, its exact inverse and the P2 projection.
//! - [`Label`]: `label_2` lines (ground truth, or results with a score), read and written.
//! - [`LidarBox`]: a LiDAR-frame 3D box; [`Calib::label_to_lidar`] and
//!   [`Calib::lidar_to_label`] convert between it and a label, the latter also computing
//!   the image 2 box, truncation and alpha that KITTI's evaluation reads.
//! - [`CarPrior`] supplies the height and ground level that a BEV detection lacks.
//! - [`read_image_sizes`]: image 2 sizes, for clipping projected boxes.
//! - [`car_result_lines`]: result files from bird's-eye-view detections ([`BevCar`]).
//!
//! Geometry is f64 throughout; only the stored point values are f32, as in the files.

#![deny(missing_docs)]

mod boxes;
mod calib;
mod error;
mod image_sizes;
mod label;
mod projection;
mod results;
mod velodyne;

pub use boxes::{normalize_angle, CarPrior, LidarBox, OCCLUDED_UNKNOWN};
pub use calib::{Calib, MIN_DEPTH};
pub use error::KittiError;
pub use image_sizes::{parse_image_sizes, read_image_sizes, DEFAULT_IMAGE_SIZE};
pub use label::{read_labels, Label, LABEL_FIELDS};
pub use projection::ImageBox;
pub use results::{car_result_lines, BevCar};
pub use velodyne::{parse_velodyne, read_velodyne, Point, POINT_RECORD_BYTES};
