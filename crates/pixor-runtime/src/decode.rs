//! Decoding the network's maps into scored oriented boxes, as the model's config says.

use pixor_config::{CellAnchor, DetectorConfig, REG_CHANNELS};
use pixor_geometry::BevBox;

/// A box read off one output cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Row-major index of the output cell: row × width + column.
    pub cell: usize,
    pub score: f32,
    pub bbox: BevBox,
}

/// The decoding constants of a model, computed once.
#[derive(Debug, Clone)]
pub struct Decoder {
    height: usize,
    width: usize,
    /// Reference point of cell (0, 0) and the output cell size, metres.
    origin: [f64; 2],
    cell_size: f64,
    mean: [f64; REG_CHANNELS],
    std: [f64; REG_CHANNELS],
    top_k: usize,
}

impl Decoder {
    pub fn new(config: &DetectorConfig) -> Self {
        let (height, width) = config.output_hw();
        let cell_size = config.resolution.xy as f64 * config.output_stride as f64;
        let offset = match config.cell_anchor {
            CellAnchor::Center => 0.5 * cell_size,
            CellAnchor::Corner => 0.0,
        };
        Decoder {
            height,
            width,
            origin: [config.roi.x[0] as f64 + offset, config.roi.y[0] as f64 + offset],
            cell_size,
            mean: config.target_mean.map(f64::from),
            std: config.target_std.map(f64::from),
            top_k: config.pre_nms_top_k,
        }
    }

    pub fn cells(&self) -> usize {
        self.height * self.width
    }

    /// The box of output cell `cell` from its six regression values:
    /// de-normalize (v·std + mean), θ = atan2(sin, cos), centre = the cell's reference
    /// point + (dx, dy), w and l = exp. Computed in f64.
    pub fn decode_cell(&self, cell: usize, reg: [f32; REG_CHANNELS]) -> BevBox {
        let v: [f64; REG_CHANNELS] = std::array::from_fn(|i| reg[i] as f64 * self.std[i] + self.mean[i]);
        let (row, col) = (cell / self.width, cell % self.width);
        BevBox {
            x: self.origin[0] + col as f64 * self.cell_size + v[2],
            y: self.origin[1] + row as f64 * self.cell_size + v[3],
            yaw: v[1].atan2(v[0]),
            w: v[4].exp(),
            l: v[5].exp(),
        }
    }

    /// Candidates of the cells scoring above `threshold`, the `pre_nms_top_k` best,
    /// by descending score with ties by ascending cell index. `cls` is (1, 1, H, W),
    /// `reg` (1, 6, H, W). NaN scores never pass the threshold.
    pub fn decode(&self, cls: &[f32], reg: &[f32], threshold: f32, out: &mut Vec<Candidate>) {
        out.clear();
        let n = self.cells();
        if cls.len() < n || reg.len() < REG_CHANNELS * n {
            return;
        }
        let mut passing: Vec<(usize, f32)> = cls[..n].iter().copied().enumerate().filter(|&(_, s)| s > threshold).collect();
        let by_rank = |a: &(usize, f32), b: &(usize, f32)| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0));
        if passing.len() > self.top_k {
            passing.select_nth_unstable_by(self.top_k - 1, by_rank);
            passing.truncate(self.top_k);
        }
        passing.sort_unstable_by(by_rank);
        out.extend(passing.into_iter().map(|(cell, score)| {
            let values = std::array::from_fn(|c| reg[c * n + cell]);
            Candidate { cell, score, bbox: self.decode_cell(cell, values) }
        }));
    }
}
