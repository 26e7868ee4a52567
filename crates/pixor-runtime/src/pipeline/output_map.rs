//! The output map's conventions, shared by decoding and encoding: where each cell's
//! offsets are measured from, and how the regression targets are normalized.

use pixor_config::{CellAnchor, DetectorConfig, REG_CHANNELS};

/// The output map of a model, computed once from its config.
#[derive(Debug, Clone)]
pub(crate) struct OutputMap {
    pub(crate) height: usize,
    pub(crate) width: usize,
    /// Reference point of cell (0, 0) and the output cell size, metres.
    pub(crate) origin: [f64; 2],
    pub(crate) cell_size: f64,
    pub(crate) mean: [f64; REG_CHANNELS],
    pub(crate) std: [f64; REG_CHANNELS],
}

impl OutputMap {
    pub(crate) fn new(config: &DetectorConfig) -> Self {
        let (height, width) = config.output_hw();
        let cell_size = config.resolution.xy as f64 * config.output_stride as f64;
        let offset = match config.cell_anchor {
            CellAnchor::Center => 0.5 * cell_size,
            CellAnchor::Corner => 0.0,
        };
        OutputMap {
            height,
            width,
            origin: [
                config.roi.x[0] as f64 + offset,
                config.roi.y[0] as f64 + offset,
            ],
            cell_size,
            mean: config.target_mean.map(f64::from),
            std: config.target_std.map(f64::from),
        }
    }

    /// The point (x, y) in metres that cell (row, col)'s offsets are measured from.
    pub(crate) fn cell_reference(&self, row: usize, col: usize) -> [f64; 2] {
        [
            self.origin[0] + col as f64 * self.cell_size,
            self.origin[1] + row as f64 * self.cell_size,
        ]
    }
}
