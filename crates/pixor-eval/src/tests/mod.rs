//! Hand-built scenes with known answers for both metrics, and the sparse overlap lists
//! against the dense pairs they replace.

mod kitti_cases;
mod overlaps_cases;
mod paper_cases;
mod plot_cases;
mod predictions_cases;

use pixor_geometry::BevBox;
use pixor_kitti::{Calib, CarPrior, Label, LidarBox};

use crate::{Frame, Prediction};

/// APs here are sums of a few exact fractions.
pub const AP_TOLERANCE: f64 = 1e-12;

/// A wide image: every box used here projects well inside it.
pub const IMAGE_SIZE: (u32, u32) = (2000, 600);

/// A camera 1:1 with the LiDAR (rect x = -y, y = -z, z = x), focal length 500 px,
/// principal point (1000, 300), so the image spans about ±63° around +x.
pub fn camera() -> Calib {
    Calib {
        p2: [
            [500.0, 0.0, 1000.0, 0.0],
            [0.0, 500.0, 300.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        tr_velo_to_cam: [
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
    }
}

/// A 2 m x 4 m box of heading `yaw` standing on the car prior's ground.
pub fn lidar_box(x: f64, y: f64, yaw: f64) -> LidarBox {
    LidarBox::from_bev(x, y, yaw, 2.0, 4.0, &CarPrior::default())
}

/// A fully visible, untruncated ground-truth label of `kind` for a LiDAR box.
pub fn label(kind: &str, b: &LidarBox) -> Label {
    let mut label = camera()
        .lidar_to_label(b, kind, None, IMAGE_SIZE)
        .expect("test boxes are in view");
    label.occluded = 0;
    label.truncated = 0.0;
    label
}

pub fn car(x: f64, y: f64) -> Label {
    label("Car", &lidar_box(x, y, 0.0))
}

/// A DontCare region as KITTI writes it: an image box, no 3D box.
pub fn dontcare(bbox: [f64; 4]) -> Label {
    let line = format!(
        "DontCare -1 -1 -10 {} {} {} {} -1 -1 -1 -1000 -1000 -1000 -10",
        bbox[0], bbox[1], bbox[2], bbox[3]
    );
    Label::parse_line(&line, std::path::Path::new("test"), 1).unwrap()
}

/// A JSON-style detection (no KITTI label of its own).
pub fn detection(b: &LidarBox, score: f64) -> Prediction {
    Prediction {
        bev: BevBox::new(b.x, b.y, b.yaw, b.w, b.l),
        score,
        lidar: *b,
        kind: "Car".into(),
        label: None,
    }
}

/// A detection exactly on a ground-truth label.
pub fn on(gt: &Label, score: f64) -> Prediction {
    detection(&camera().label_to_lidar(gt), score)
}

pub fn frame(ground_truth: Vec<Label>, predictions: Vec<Prediction>) -> Frame {
    Frame {
        name: "test".into(),
        ground_truth,
        predictions,
        calib: camera(),
        image_size: IMAGE_SIZE,
    }
}

pub fn assert_close(got: f64, expected: f64, what: &str) {
    assert!(
        (got - expected).abs() < AP_TOLERANCE,
        "{what}: got {got}, expected {expected}"
    );
}
