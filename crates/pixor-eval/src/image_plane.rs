//! Where boxes fall in image 2: the tests that tie BEV detections to what KITTI labels.

use pixor_kitti::{Calib, LidarBox};

use crate::Prediction;

/// Whether the 3D box centre projects into image 2: KITTI labels nothing else.
pub fn centre_in_image(b: &LidarBox, calib: &Calib, image_size: (u32, u32)) -> bool {
    let Some([u, v]) = calib.project_rect(calib.velo_to_rect([b.x, b.y, b.z])) else {
        return false;
    };
    (0.0..f64::from(image_size.0)).contains(&u) && (0.0..f64::from(image_size.1)).contains(&v)
}

/// The prediction's image 2 box: the file's for KITTI results, else its 3D box projected.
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

/// Intersection of two image boxes over the area of the first (0 when disjoint).
pub fn overlap_of_first(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = a[2].min(b[2]) - a[0].max(b[0]);
    let h = a[3].min(b[3]) - a[1].max(b[1]);
    if w <= 0.0 || h <= 0.0 {
        return 0.0;
    }
    w * h / ((a[2] - a[0]) * (a[3] - a[1]))
}
