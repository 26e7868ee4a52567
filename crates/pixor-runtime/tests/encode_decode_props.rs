//! Property tests (proptest): decoding the targets [`Encoder`] writes for a box gives the
//! box back, on every cell it covers, for both cell anchors and for the identity and
//! philip-huang's normalizations; and [`Encoder::cells_covered`] is exactly the cells
//! whose reference point the box contains (checked by brute force over the map).

use std::f64::consts::PI;

mod common;

use common::test_config;
use pixor_config::{CellAnchor, DetectorConfig, OutOfRange, Resolution, Roi, REG_CHANNELS};
use pixor_geometry::BevBox;
use pixor_runtime::Decoder;
use pixor_runtime::Encoder;
use proptest::prelude::*;

/// Round-trip tolerances. The targets are float32: |dx| of a few metres over a std near
/// 1 rounds to ~2e-7 m, a normalized cosine to ~1e-7 rad.
const POSITION_TOLERANCE: f64 = 1e-6;
const YAW_TOLERANCE: f64 = 1e-6;
/// Relative, for w and l: exp of a log rounded at ~1e-7 over std 0.09 is ~1e-8 relative;
/// 1e-6 m on a 10 m box is 1e-7.
const SIZE_TOLERANCE: f64 = 1e-6;

/// KITTI's ROI (800 × 700 input, stride 4: 200 × 175 output cells of 0.4 m).
const ROI: Roi = Roi {
    x: [0.0, 70.0],
    y: [-40.0, 40.0],
    z: [-2.5, 1.0],
};
/// philip-huang/PIXOR's normalization (models/pixor-ph-kitti.toml).
const PH_MEAN: [f32; REG_CHANNELS] = [0.008, 0.001, 0.202, 0.2, 0.43, 1.368];
const PH_STD: [f32; REG_CHANNELS] = [0.866, 0.5, 0.954, 0.668, 0.09, 0.111];

fn config(anchor: CellAnchor, ph_normalization: bool) -> DetectorConfig {
    let config = test_config(
        ROI,
        Resolution { xy: 0.1, z: 0.1 },
        35,
        OutOfRange::Channels,
        anchor,
    );
    let (target_mean, target_std) = if ph_normalization {
        (PH_MEAN, PH_STD)
    } else {
        ([0.0; 6], [1.0; 6])
    };
    DetectorConfig {
        target_mean,
        target_std,
        pre_nms_top_k: 100,
        ..config
    }
}

/// A box centred in the ROI, any heading (several turns either way), pedestrian to truck.
fn bev_box() -> impl Strategy<Value = BevBox> {
    (
        ROI.x[0] as f64..ROI.x[1] as f64,
        ROI.y[0] as f64..ROI.y[1] as f64,
        -3.0 * PI..3.0 * PI,
        0.3..3.0f64,
        0.3..12.0f64,
    )
        .prop_map(|(x, y, yaw, w, l)| BevBox::new(x, y, yaw, w, l))
}

fn anchor() -> impl Strategy<Value = CellAnchor> {
    prop_oneof![Just(CellAnchor::Center), Just(CellAnchor::Corner)]
}

/// `a − b` wrapped into (−π, π].
fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI {
        d - 2.0 * PI
    } else {
        d
    }
}

/// Whether `point` is inside the box with these counter-clockwise corners, by at least
/// `margin` metres (a negative margin admits points just outside): the signed distance
/// to each edge's line. Independent of the encoder's own test.
fn inside(corners: &[[f64; 2]; 4], [x, y]: [f64; 2], margin: f64) -> bool {
    (0..4).all(|k| {
        let ([x0, y0], [x1, y1]) = (corners[k], corners[(k + 1) % 4]);
        ((x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)) / (x1 - x0).hypot(y1 - y0) >= margin
    })
}

/// Reference points this close to an edge may be counted either way.
const EDGE_SLACK: f64 = 1e-9;

proptest! {
    #[test]
    fn decoding_the_encoded_targets_gives_the_box_back(
        bbox in bev_box(),
        anchor in anchor(),
        ph_normalization in any::<bool>(),
    ) {
        let config = config(anchor, ph_normalization);
        let (encoder, decoder) = (Encoder::new(&config), Decoder::new(&config));
        prop_assert_eq!(encoder.output_hw(), config.output_hw());
        let cells = encoder.cells_covered(&bbox);
        // A box of 0.3 m may fall between the 0.4 m grid's references; one with w, l
        // ≥ 1.2 m holds a disk of radius 0.6 m, which reaches a reference even from a
        // centre in the ROI's far corner (the last corner anchor is 0.4 m inside).
        if bbox.w >= 1.2 && bbox.l >= 1.2 {
            prop_assert!(!cells.is_empty(), "{:?} covers no cell", bbox);
        }
        for (row, col) in cells {
            let targets = encoder.encode(&bbox, row, col).unwrap();
            let back = decoder.decode_cell(encoder.cell_index(row, col), targets);
            let context = format!("{bbox:?} at cell ({row}, {col}), {anchor:?}: targets {targets:?} decode to {back:?}");
            prop_assert!((back.x - bbox.x).abs() <= POSITION_TOLERANCE, "x: {}", context);
            prop_assert!((back.y - bbox.y).abs() <= POSITION_TOLERANCE, "y: {}", context);
            prop_assert!(angle_difference(back.yaw, bbox.yaw).abs() <= YAW_TOLERANCE, "yaw: {}", context);
            prop_assert!((back.w / bbox.w - 1.0).abs() <= SIZE_TOLERANCE, "w: {}", context);
            prop_assert!((back.l / bbox.l - 1.0).abs() <= SIZE_TOLERANCE, "l: {}", context);
        }
    }

    #[test]
    fn a_box_covers_exactly_the_cells_whose_reference_point_it_contains(
        bbox in bev_box(),
        anchor in anchor(),
    ) {
        let encoder = Encoder::new(&config(anchor, false));
        let covered: std::collections::HashSet<(usize, usize)> = encoder.cells_covered(&bbox).into_iter().collect();
        let corners = bbox.corners();
        let (height, width) = encoder.output_hw();
        for row in 0..height {
            for col in 0..width {
                let reference = encoder.cell_reference(row, col);
                if covered.contains(&(row, col)) {
                    prop_assert!(inside(&corners, reference, -EDGE_SLACK), "{:?} covers ({}, {}) at {:?}", bbox, row, col, reference);
                } else {
                    prop_assert!(!inside(&corners, reference, EDGE_SLACK), "{:?} misses ({}, {}) at {:?}", bbox, row, col, reference);
                }
            }
        }
    }
}

#[test]
fn the_reference_point_follows_the_anchor() {
    // Output cells of 0.4 m from (0, −40): centre anchor (0.2, −39.8), corner (0, −40).
    let centre = Encoder::new(&config(CellAnchor::Center, false));
    let corner = Encoder::new(&config(CellAnchor::Corner, false));
    // The config's resolution is float32: 0.1 is 0.1 + 1.5e-9, so a cell is 0.4 + 6e-9 m.
    let close =
        |[x, y]: [f64; 2], [ex, ey]: [f64; 2]| (x - ex).abs() < 1e-7 && (y - ey).abs() < 1e-7;
    assert!(
        close(centre.cell_reference(0, 0), [0.2, -39.8]),
        "{:?}",
        centre.cell_reference(0, 0)
    );
    assert!(
        close(corner.cell_reference(0, 0), [0.0, -40.0]),
        "{:?}",
        corner.cell_reference(0, 0)
    );
    // Row along y, column along x.
    assert!(
        close(corner.cell_reference(2, 5), [2.0, -39.2]),
        "{:?}",
        corner.cell_reference(2, 5)
    );
    assert_eq!(corner.cell_index(2, 5), 2 * 175 + 5);
}
