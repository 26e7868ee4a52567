//! Encoding ground-truth boxes as regression targets: the inverse of [`crate::pipeline::decode`].
//!
//! Training needs, for an output cell and the box it should predict, the six values the
//! network must emit there so that [`Decoder::decode_cell`](crate::pipeline::decode::Decoder::decode_cell)
//! gives that box back: `cos θ, sin θ, dx, dy, log w, log l`, each normalized as
//! `(v − target_mean) / target_std`. `(dx, dy)` is the box centre minus the cell's
//! reference point: its centre or its lower corner, as the config's
//! [`CellAnchor`] says, on the grid of output cells (`resolution.xy × output_stride`
//! metres) that starts at the ROI's minimum x and y. Row r is along y, column c along x.
//!
//! The arithmetic is f64 and the targets are stored as f32, the network's type; a
//! round trip is exact up to that last rounding (well under a micrometre and a
//! microradian for KITTI-sized boxes and normalizations).

use crate::pipeline::output_map::OutputMap;
use pixor_config::{DetectorConfig, REG_CHANNELS};
use pixor_geometry::BevBox;

/// Why a box has no regression target at a cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The cell is not on the output map.
    #[error("encode: cell (row {row}, column {col}) is outside the {height}x{width} output map")]
    CellOutsideMap {
        /// The row asked for.
        row: usize,
        /// The column asked for.
        col: usize,
        /// Rows of the output map.
        height: usize,
        /// Columns of the output map.
        width: usize,
    },
    #[error("encode: {0:?} has no regression target (a non-finite field or a size that is not positive)")]
    /// A non-finite field, or a size that is not positive.
    InvalidBox(BevBox),
    #[error("encode: the targets of {0:?} overflow float32 under this normalization")]
    /// A target beyond float32 under the model's normalization.
    Overflow(BevBox),
}

/// The encoding constants of a model: the same output map (cell reference points and
/// normalization) that [`crate::pipeline::decode::Decoder`] reads, computed once from the config.
#[derive(Debug, Clone)]
pub struct Encoder {
    map: OutputMap,
}

impl Encoder {
    /// The encoder for `config`, which should be valid ([`DetectorConfig::validate`]):
    /// a zero `target_std` would make every target infinite ([`EncodeError::Overflow`]).
    pub fn new(config: &DetectorConfig) -> Self {
        Encoder {
            map: OutputMap::new(config),
        }
    }

    /// The output map's size, (rows, columns).
    pub fn output_hw(&self) -> (usize, usize) {
        (self.map.height, self.map.width)
    }

    /// The cell index [`Decoder::decode_cell`](crate::pipeline::decode::Decoder::decode_cell)
    /// takes for (row, col): row × width + column.
    pub fn cell_index(&self, row: usize, col: usize) -> usize {
        row * self.map.width + col
    }

    /// The point (x, y) in metres that cell (row, col)'s offsets are measured from.
    pub fn cell_reference(&self, row: usize, col: usize) -> [f64; 2] {
        self.map.cell_reference(row, col)
    }

    /// The six normalized regression targets that make cell (row, col) decode to `bbox`.
    ///
    /// Any cell of the map is accepted, including ones the box does not cover (training
    /// decides which cells are positive, e.g. from [`Self::cells_covered`]). The yaw is
    /// encoded by its cosine and sine, so θ and θ + 2π give the same targets.
    pub fn encode(
        &self,
        bbox: &BevBox,
        row: usize,
        col: usize,
    ) -> Result<[f32; REG_CHANNELS], EncodeError> {
        if row >= self.map.height || col >= self.map.width {
            return Err(EncodeError::CellOutsideMap {
                row,
                col,
                height: self.map.height,
                width: self.map.width,
            });
        }
        let finite = [bbox.x, bbox.y, bbox.yaw, bbox.w, bbox.l]
            .iter()
            .all(|v| v.is_finite());
        if !(finite && bbox.w > 0.0 && bbox.l > 0.0) {
            return Err(EncodeError::InvalidBox(*bbox));
        }
        let [ref_x, ref_y] = self.cell_reference(row, col);
        let (sin, cos) = bbox.yaw.sin_cos();
        let values = [
            cos,
            sin,
            bbox.x - ref_x,
            bbox.y - ref_y,
            bbox.w.ln(),
            bbox.l.ln(),
        ];
        let targets: [f32; REG_CHANNELS] =
            std::array::from_fn(|i| ((values[i] - self.map.mean[i]) / self.map.std[i]) as f32);
        if targets.iter().all(|t| t.is_finite()) {
            Ok(targets)
        } else {
            Err(EncodeError::Overflow(*bbox))
        }
    }

    /// The cells of the output map whose reference point lies inside `bbox` (borders
    /// included), row by row: the cells a box covers on this model's grid. Empty for an
    /// invalid box or one off the map.
    pub fn cells_covered(&self, bbox: &BevBox) -> Vec<(usize, usize)> {
        let valid = [bbox.x, bbox.y, bbox.yaw, bbox.w, bbox.l]
            .iter()
            .all(|v| v.is_finite());
        if !(valid && bbox.w >= 0.0 && bbox.l >= 0.0) {
            return Vec::new();
        }
        let (sin, cos) = bbox.yaw.sin_cos();
        let (half_l, half_w) = (0.5 * bbox.l, 0.5 * bbox.w);
        let inside = |[x, y]: [f64; 2]| {
            let (dx, dy) = (x - bbox.x, y - bbox.y);
            (dx * cos + dy * sin).abs() <= half_l && (dy * cos - dx * sin).abs() <= half_w
        };
        // Only the cells under the box's axis-aligned bounding square can qualify (one
        // cell of slack each side; the clamp also tames boxes far off the map).
        let reach = bbox.circumradius();
        let candidates = |centre: f64, origin: f64, cells: usize| {
            let clamp = |k: f64| k.clamp(0.0, cells as f64) as usize;
            let first = ((centre - reach - origin) / self.map.cell_size).floor();
            let last = ((centre + reach - origin) / self.map.cell_size).ceil();
            clamp(first)..clamp(last + 1.0)
        };
        let mut cells = Vec::new();
        for row in candidates(bbox.y, self.map.origin[1], self.map.height) {
            for col in candidates(bbox.x, self.map.origin[0], self.map.width) {
                if inside(self.cell_reference(row, col)) {
                    cells.push((row, col));
                }
            }
        }
        cells
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixor_config::CellAnchor;

    /// The decoder tests' 2 × 3 map of 0.4 m cells over x ∈ [0, 1.2), y ∈ [−0.4, 0.4).
    fn config(anchor: CellAnchor) -> DetectorConfig {
        crate::pipeline::decode::tiny_test_config(anchor)
    }

    #[test]
    fn targets_are_computed_by_hand_for_both_anchors() {
        // Heading +y, centre (0.7, 0.0), w = e, l = e³, in cell (row 1, column 1).
        let bbox = BevBox::new(
            0.7,
            0.0,
            std::f64::consts::FRAC_PI_2,
            1f64.exp(),
            3f64.exp(),
        );
        // Centre anchor: reference (0.6, 0.2), so dx = 0.1 → 0.05 and dy = −0.2 → −0.1;
        // log w = 1 → (1 − 1) / 0.5 = 0, log l = 3 → (3 − 2) / 0.5 = 2.
        let t = Encoder::new(&config(CellAnchor::Center))
            .encode(&bbox, 1, 1)
            .unwrap();
        let want = [0.0, 1.0, 0.05, -0.1, 0.0, 2.0];
        assert!(
            t.iter().zip(want).all(|(t, w)| (t - w).abs() < 1e-6),
            "{t:?}"
        );
        // Corner anchor: reference (0.4, 0.0), so dx = 0.3 → 0.15 and dy = 0.
        let t = Encoder::new(&config(CellAnchor::Corner))
            .encode(&bbox, 1, 1)
            .unwrap();
        let want = [0.0, 1.0, 0.15, 0.0, 0.0, 2.0];
        assert!(
            t.iter().zip(want).all(|(t, w)| (t - w).abs() < 1e-6),
            "{t:?}"
        );
    }

    #[test]
    fn cells_off_the_map_and_invalid_boxes_are_errors() {
        let encoder = Encoder::new(&config(CellAnchor::Center));
        let car = BevBox::new(0.5, 0.0, 0.0, 1.6, 3.9);
        let err = encoder.encode(&car, 2, 0).unwrap_err();
        assert_eq!(
            err,
            EncodeError::CellOutsideMap {
                row: 2,
                col: 0,
                height: 2,
                width: 3
            }
        );
        assert!(err.to_string().contains("2x3"), "{err}");
        assert!(matches!(
            encoder.encode(&car, 0, 3),
            Err(EncodeError::CellOutsideMap { .. })
        ));
        for bad in [
            BevBox { w: 0.0, ..car },
            BevBox { l: -1.0, ..car },
            BevBox {
                yaw: f64::NAN,
                ..car
            },
        ] {
            assert!(
                matches!(encoder.encode(&bad, 0, 0), Err(EncodeError::InvalidBox(_))),
                "{bad:?}"
            );
        }
        assert!(encoder
            .cells_covered(&BevBox {
                x: f64::INFINITY,
                ..car
            })
            .is_empty());
    }

    #[test]
    fn a_box_covers_the_cells_whose_reference_point_it_contains() {
        // Centre anchor references: x ∈ {0.2, 0.6, 1.0}, y ∈ {−0.2, 0.2}. A 0.5 × 0.5
        // box at (0.6, 0.2) contains only (0.6, 0.2); rotated 45° it still does.
        let encoder = Encoder::new(&config(CellAnchor::Center));
        for yaw in [0.0, std::f64::consts::FRAC_PI_4] {
            assert_eq!(
                encoder.cells_covered(&BevBox::new(0.6, 0.2, yaw, 0.5, 0.5)),
                [(1, 1)]
            );
        }
        // A long box along x through y = −0.2 covers the whole first row.
        assert_eq!(
            encoder.cells_covered(&BevBox::new(0.6, -0.2, 0.0, 0.2, 1.0)),
            [(0, 0), (0, 1), (0, 2)]
        );
        // Off the map entirely.
        assert!(encoder
            .cells_covered(&BevBox::new(-5.0, 0.0, 0.0, 1.0, 1.0))
            .is_empty());
    }
}
