//! `pixor eval` against `tools/eval_reference.py` on noisy predictions over the shared
//! KITTI frames: shifted, turned and resized boxes (IoUs across every threshold),
//! duplicates, misses, detections on Vans and strays, with scores in no helpful order.

mod eval_support;

use std::path::Path;

use eval_support::{eval, frames};
use pixor_kitti::LidarBox;

/// Both sides sum the same handful of ratios; only summation order may differ.
const AP_TOLERANCE: f64 = 1e-12;

/// A small deterministic generator (SplitMix64, top 53 bits), so the scene is fixed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-spread, spread].
    fn around(&mut self, spread: f64) -> f64 {
        (2.0 * self.next() - 1.0) * spread
    }
}

/// KITTI result files with perturbed copies of Car and Van labels and stray boxes.
fn write_noisy_predictions(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let mut rng = Rng(20_181_108);
    for frame in frames() {
        let mut lines = String::new();
        // `squeeze`: an image box too short for any difficulty (the devkit ignores it).
        let mut push = |b: &LidarBox, kind: &str, score: f64, squeeze: bool| {
            if let Some(mut label) = frame.calib.lidar_to_label(b, kind, Some(score), frame.size) {
                if squeeze {
                    label.bbox[3] = label.bbox[1] + 20.0;
                }
                lines += &(label.to_line() + "\n");
            }
        };
        for label in frame
            .labels
            .iter()
            .filter(|l| l.kind == "Car" || l.kind == "Van")
        {
            let truth = frame.calib.label_to_lidar(label);
            let copies = match rng.next() {
                r if r < 0.2 => 0,
                r if r < 0.8 => 1,
                _ => 2,
            };
            for _ in 0..copies {
                let b = LidarBox {
                    x: truth.x + rng.around(0.35),
                    y: truth.y + rng.around(0.25),
                    yaw: truth.yaw + rng.around(0.08),
                    w: truth.w * (1.0 + rng.around(0.06)),
                    l: truth.l * (1.0 + rng.around(0.06)),
                    ..truth
                };
                let squeeze = rng.next() < 0.3;
                push(&b, "Car", rng.next(), squeeze);
            }
        }
        for _ in 0..2 {
            let x = 3.0 + 65.0 * rng.next();
            let stray = LidarBox {
                x,
                y: rng.around(0.8 * x),
                z: -0.95,
                w: 1.7,
                l: 4.0,
                h: 1.5,
                yaw: rng.around(3.0),
            };
            let kind = if rng.next() < 0.2 {
                "Pedestrian"
            } else {
                "Car"
            };
            push(&stray, kind, rng.next(), false);
        }
        for area in frame.labels.iter().filter(|l| l.kind == "DontCare") {
            let b = inside_image_box(&frame.calib, area.bbox, 30.0 + 20.0 * rng.next());
            push(&b, "Car", rng.next(), false);
        }
        std::fs::write(dir.join(format!("{}.txt", frame.name)), lines).unwrap();
    }
}

/// A 0.4 m cube at `depth` metres whose image lies around the centre of `bbox`.
fn inside_image_box(calib: &pixor_kitti::Calib, bbox: [f64; 4], depth: f64) -> LidarBox {
    let p = calib.p2;
    let (u, v) = ((bbox[0] + bbox[2]) / 2.0, (bbox[1] + bbox[3]) / 2.0);
    // Invert P2 = K [I | t] for a point at camera depth `depth` (P2's third row is (0, 0, 1, 0)).
    let y = (v * depth - p[1][3] - p[1][2] * depth) / p[1][1];
    let x = (u * depth - p[0][3] - p[0][1] * y - p[0][2] * depth) / p[0][0];
    let c = calib.rect_to_velo([x, y, depth]);
    LidarBox {
        x: c[0],
        y: c[1],
        z: c[2],
        w: 0.4,
        l: 0.4,
        h: 0.4,
        yaw: 0.0,
    }
}

#[test]
fn eval_matches_the_python_reference_on_noisy_predictions() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let pred = dir.path().join("noisy");
    write_noisy_predictions(&pred);
    let (_, ours) = eval(&pred, &[]);
    let kitti = pixor_testkit::kitti_dir();
    let args = [
        "--pred".into(),
        pred.into_os_string(),
        "--gt".into(),
        kitti.join("label_2").into_os_string(),
        "--calib".into(),
        kitti.join("calib").into_os_string(),
        "--image-sizes".into(),
        kitti.join("image_2_sizes.csv").into_os_string(),
    ];
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    let reference: serde_json::Value = serde_json::from_str(&pixor_testkit::run_tool(
        &python,
        "eval_reference.py",
        &args,
    ))
    .unwrap();
    let mut compared = 0;
    let mut strictly_between = 0;
    for (iou, bins) in reference["ap_by_iou"].as_object().unwrap() {
        for (bin, expected) in bins.as_object().unwrap() {
            let got = &ours["ap_by_iou"][iou][bin];
            match (got.as_f64(), expected.as_f64()) {
                (Some(g), Some(e)) => {
                    assert!(
                        (g - e).abs() < AP_TOLERANCE,
                        "AP at IoU {iou}, {bin}: ours {g}, reference {e}"
                    );
                    strictly_between += usize::from(g > 0.0 && g < 1.0);
                }
                (None, None) => {}
                _ => panic!("AP at IoU {iou}, {bin}: ours {got}, reference {expected}"),
            }
            compared += 1;
        }
    }
    assert_eq!(compared, 40, "10 thresholds x 4 bins");
    assert!(
        strictly_between >= 10,
        "the scene should make most APs fractional ({strictly_between} were)"
    );
    for table in ["r11", "r40"] {
        for difficulty in ["easy", "moderate", "hard"] {
            let got = ours["kitti_bev"][table][difficulty].as_f64().unwrap();
            let expected = reference["kitti_bev"][table][difficulty].as_f64().unwrap();
            assert!(
                (got - expected).abs() < AP_TOLERANCE,
                "KITTI {table} {difficulty}: ours {got}, reference {expected}"
            );
        }
    }
}
