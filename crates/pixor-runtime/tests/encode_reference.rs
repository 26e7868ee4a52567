//! The training tool's target encoding (`tools/pixor_train/targets.py`, numpy) against the
//! Rust [`Encoder`], whose inverse is the decoder: the same covered cells and the same six
//! targets for random boxes, both cell anchors, two normalizations and two resolutions. This
//! keeps training and deployment on one set of conventions. Also runs the tool's own check
//! of its augmentation (`tools/pixor_train/self_test.py`).

use std::f64::consts::PI;

mod common;

use common::test_config;
use pixor_config::{CellAnchor, DetectorConfig, OutOfRange, Resolution, Roi, REG_CHANNELS};
use pixor_geometry::BevBox;
use pixor_runtime::Encoder;
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::TestRunner;

/// Both sides compute in float64 and round to float32; their sin, cos and ln may differ
/// by an ulp of float64, which can move the float32 result by one ulp (~1.2e-7 relative).
const TARGET_TOLERANCE: f32 = 4e-7;
const BOXES_PER_CONFIG: usize = 150;

const ROI: Roi = Roi {
    x: [0.0, 70.4],
    y: [-40.0, 40.0],
    z: [-2.5, 1.0],
};
const PH_MEAN: [f32; REG_CHANNELS] = [0.008, 0.001, 0.202, 0.2, 0.43, 1.368];
const PH_STD: [f32; REG_CHANNELS] = [0.866, 0.5, 0.954, 0.668, 0.09, 0.111];

fn config(anchor: CellAnchor, xy: f32, normalized: bool) -> DetectorConfig {
    let config = test_config(
        ROI,
        Resolution { xy, z: 0.1 },
        35,
        OutOfRange::Channels,
        anchor,
    );
    let (target_mean, target_std) = if normalized {
        (PH_MEAN, PH_STD)
    } else {
        ([0.0; 6], [1.0; 6])
    };
    DetectorConfig {
        target_mean,
        target_std,
        ..config
    }
}

/// Boxes anywhere in the ROI and a little past it, any heading, pedestrian to truck.
fn random_boxes(runner: &mut TestRunner) -> Vec<BevBox> {
    let strategy = (
        -2.0..72.0f64,
        -42.0..42.0f64,
        -3.0 * PI..3.0 * PI,
        0.3..3.0f64,
        0.3..12.0f64,
    )
        .prop_map(|(x, y, yaw, w, l)| BevBox::new(x, y, yaw, w, l));
    (0..BOXES_PER_CONFIG)
        .map(|_| strategy.new_tree(runner).unwrap().current())
        .collect()
}

#[derive(serde::Deserialize)]
struct Encoded {
    cells: Vec<(usize, usize)>,
    targets: Vec<[f32; REG_CHANNELS]>,
}

#[test]
fn the_training_tool_encodes_targets_as_the_runtime_does() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let mut runner = TestRunner::deterministic();
    let work = tempfile::tempdir().unwrap();
    let mut compared = 0;
    for anchor in [CellAnchor::Center, CellAnchor::Corner] {
        for (xy, normalized) in [(0.1, true), (0.2, false), (0.2, true)] {
            let config = config(anchor, xy, normalized);
            let boxes = random_boxes(&mut runner);
            let request = serde_json::json!({
                "config": serde_json::from_str::<serde_json::Value>(&config.to_json()).unwrap(),
                "boxes": boxes.iter().map(|b| [b.x, b.y, b.yaw, b.w, b.l]).collect::<Vec<_>>(),
            });
            let path = work.path().join("request.json");
            std::fs::write(&path, request.to_string()).unwrap();
            let stdout =
                pixor_testkit::run_tool(&python, "pixor_train/targets.py", &[path.as_os_str()]);
            let python_side: Vec<Encoded> = serde_json::from_str(&stdout).unwrap();
            let encoder = Encoder::new(&config);
            assert_eq!(python_side.len(), boxes.len());
            for (bbox, theirs) in boxes.iter().zip(&python_side) {
                let label = format!("{anchor:?}, {xy} m, normalized {normalized}, {bbox:?}");
                assert_eq!(
                    encoder.cells_covered(bbox),
                    theirs.cells,
                    "{label}: covered cells"
                );
                for (&(row, col), their_targets) in theirs.cells.iter().zip(&theirs.targets) {
                    let ours = encoder.encode(bbox, row, col).unwrap();
                    for k in 0..REG_CHANNELS {
                        let tolerance = TARGET_TOLERANCE * ours[k].abs().max(1.0);
                        assert!(
                            (ours[k] - their_targets[k]).abs() <= tolerance,
                            "{label}: cell ({row}, {col}) channel {k}: rust {} python {}",
                            ours[k],
                            their_targets[k]
                        );
                    }
                    compared += 1;
                }
            }
        }
    }
    // Boxes of 0.3 m can cover no 0.4 m cell; most cover several.
    assert!(compared > 1000, "only {compared} cell targets compared");
}

#[test]
fn the_training_tools_augmentation_moves_points_and_boxes_together() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let stdout = pixor_testkit::run_tool(&python, "pixor_train/self_test.py", &[]);
    assert!(stdout.contains("augmentation ok"), "{stdout}");
}
