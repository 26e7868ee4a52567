//! Calib files: `Calib::parse`, then every transform of a parsed calibration on a few
//! points and one box, which must not panic whatever the (finite, invertible) matrices.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_fuzz::{assert_one_line_naming, trace};
use pixor_kitti::{Calib, CarPrior, Label, LidarBox};

const POINTS: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [10.0, -3.0, 1.0],
    [-5.0, 2.0, -1.7],
    [80.0, 40.0, 3.0],
    [1e6, -1e6, 1e6],
];

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/calib.txt");
    let result = Calib::parse(text, path);
    trace("Calib::parse", &result);
    let calib = match result {
        Ok(calib) => calib,
        Err(e) => return assert_one_line_naming(&e, path),
    };
    for p in POINTS {
        let rect = calib.velo_to_rect(p);
        let _ = calib.rect_to_velo(rect);
        let _ = calib.rect_to_velo(p);
        let _ = calib.project_rect(rect);
        let _ = calib.project_rect(p);
    }
    let car = LidarBox::from_bev(12.0, -1.5, 0.4, 1.7, 4.2, &CarPrior::default());
    if let Some(label) = calib.lidar_to_label(&car, "Car", Some(0.9), (1242, 375)) {
        let _ = calib.label_to_lidar(&label);
    }
    let label = Label {
        kind: "Car".into(),
        truncated: 0.0,
        occluded: 0,
        alpha: 0.0,
        bbox: [0.0; 4],
        h: 1.5,
        w: 1.6,
        l: 3.9,
        location: [1.0, 1.7, 15.0],
        rotation_y: 0.3,
        score: None,
    };
    let _ = calib.project_label_box(&label, (1242, 375));
    let _ = calib.label_to_lidar(&label);
});
