//! KITTI result files from bird's-eye-view detections: what `pixor detect --format kitti` writes.

use crate::{Calib, CarPrior, LidarBox};

/// A car detected in bird's-eye view, in the LiDAR frame, with its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevCar {
    /// Centre along x, metres.
    pub x: f64,
    /// Centre along y, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from +x, along the length.
    pub yaw: f64,
    /// Width, metres.
    pub w: f64,
    /// Length, metres.
    pub l: f64,
    /// The detector's score.
    pub score: f64,
}

/// The result lines (`Car` labels with a score, newline-terminated) of `cars`: each lifted
/// to a 3D box standing on `prior`'s ground, moved into camera coordinates by `calib` and
/// projected into image 2, clipped to `image_size` (width, height). A car that is not in
/// the image (behind the camera, or outside its view) has no line.
pub fn car_result_lines(
    cars: impl IntoIterator<Item = BevCar>,
    calib: &Calib,
    prior: &CarPrior,
    image_size: (u32, u32),
) -> String {
    cars.into_iter()
        .filter_map(|car| {
            let b = LidarBox::from_bev(car.x, car.y, car.yaw, car.w, car.l, prior);
            calib.lidar_to_label(&b, "Car", Some(car.score), image_size)
        })
        .map(|label| label.to_line() + "\n")
        .collect()
}
