//! Decoding the network's maps into scored oriented boxes, as the model's config says.

use pixor_config::{DetectorConfig, REG_CHANNELS};

use crate::error::DecodeError;
use crate::pipeline::output_map::OutputMap;
use pixor_geometry::BevBox;

/// A box read off one output cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Row-major index of the output cell: row × width + column.
    pub cell: usize,
    /// The cell's score (the `cls` map's probability).
    pub score: f32,
    /// The box the cell's regression values decode to, in the LiDAR frame.
    pub bbox: BevBox,
}

/// The decoding constants of a model, computed once: what turns the network's maps into
/// scored boxes, as `pixor.config` defines them (useful alone where another runtime
/// computed the maps).
#[derive(Debug, Clone)]
pub struct Decoder {
    map: OutputMap,
    top_k: usize,
}

impl Decoder {
    /// The decoder of `config`'s output grid, regression statistics, cell anchor and
    /// `pre_nms_top_k`.
    pub fn new(config: &DetectorConfig) -> Self {
        Decoder {
            map: OutputMap::new(config),
            top_k: config.pre_nms_top_k,
        }
    }

    /// Cells of the output grid, `H/4 × W/4`.
    pub fn cells(&self) -> usize {
        self.map.height * self.map.width
    }

    /// The box of output cell `cell` from its six regression values:
    /// de-normalize (v·std + mean), θ = atan2(sin, cos), centre = the cell's reference
    /// point + (dx, dy), w and l = exp. Computed in f64.
    pub fn decode_cell(&self, cell: usize, reg: [f32; REG_CHANNELS]) -> BevBox {
        let v: [f64; REG_CHANNELS] =
            std::array::from_fn(|i| reg[i] as f64 * self.map.std[i] + self.map.mean[i]);
        let (row, col) = (cell / self.map.width, cell % self.map.width);
        let [ref_x, ref_y] = self.map.cell_reference(row, col);
        BevBox {
            x: ref_x + v[2],
            y: ref_y + v[3],
            yaw: v[1].atan2(v[0]),
            w: v[4].exp(),
            l: v[5].exp(),
        }
    }

    /// Candidates of the cells scoring above `threshold`, the `pre_nms_top_k` best,
    /// by descending score with ties by ascending cell index, into `out` (cleared first).
    /// `cls` is (1, 1, H, W), `reg` (1, 6, H, W) of the output grid: maps of other
    /// lengths are refused ([`DecodeError::MapLength`]). NaN scores never pass the
    /// threshold; cells whose box is not finite are dropped. Costs a pass over `cls` and
    /// a partial sort of the passing cells.
    pub fn decode(
        &self,
        cls: &[f32],
        reg: &[f32],
        threshold: f32,
        out: &mut Vec<Candidate>,
    ) -> Result<(), DecodeError> {
        out.clear();
        let n = self.cells();
        for (map, values, expected) in [("cls", cls, n), ("reg", reg, REG_CHANNELS * n)] {
            if values.len() != expected {
                return Err(DecodeError::MapLength {
                    map,
                    actual: values.len(),
                    expected,
                    height: self.map.height,
                    width: self.map.width,
                });
            }
        }
        let mut passing: Vec<(usize, f32)> = cls[..n]
            .iter()
            .copied()
            .enumerate()
            .filter(|&(_, s)| s > threshold)
            .collect();
        let by_rank = |a: &(usize, f32), b: &(usize, f32)| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0));
        if passing.len() > self.top_k {
            passing.select_nth_unstable_by(self.top_k - 1, by_rank);
            passing.truncate(self.top_k);
        }
        passing.sort_unstable_by(by_rank);
        // A non-finite box (NaN in reg, exp overflow) is no detection: dropped here.
        out.extend(passing.into_iter().filter_map(|(cell, score)| {
            let values = std::array::from_fn(|c| reg[c * n + cell]);
            let bbox = self.decode_cell(cell, values);
            let finite = [bbox.x, bbox.y, bbox.yaw, bbox.w, bbox.l]
                .iter()
                .all(|v| v.is_finite());
            finite.then_some(Candidate { cell, score, bbox })
        }));
        Ok(())
    }
}

/// The unit tests' 2 × 3 output grid of 0.4 m cells over x ∈ [0, 1.2), y ∈ [−0.4, 0.4)
/// (the decoder's and the encoder's tests use the same cells).
#[cfg(test)]
pub(crate) fn tiny_test_config(anchor: pixor_config::CellAnchor) -> DetectorConfig {
    use pixor_config::{ChannelLayout, OutOfRange, Resolution, Roi, YawConvention, FORMAT_VERSION};
    DetectorConfig {
        format_version: FORMAT_VERSION,
        profile: "tiny".into(),
        roi: Roi {
            x: [0.0, 1.2],
            y: [-0.4, 0.4],
            z: [-2.5, 1.0],
        },
        resolution: Resolution { xy: 0.1, z: 0.1 },
        channels: ChannelLayout {
            height_slices: 35,
            out_of_range: OutOfRange::Drop,
        }
        .names(),
        input_shape: [1, 36, 8, 12],
        output_stride: 4,
        target_mean: [0.0, 0.0, 0.0, 0.0, 1.0, 2.0],
        target_std: [1.0, 1.0, 2.0, 2.0, 0.5, 0.5],
        cell_anchor: anchor,
        yaw_convention: YawConvention::LidarCcwFromX,
        score_threshold: 0.5,
        nms_iou: 0.1,
        pre_nms_top_k: 2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixor_config::CellAnchor;

    fn config(anchor: CellAnchor) -> DetectorConfig {
        tiny_test_config(anchor)
    }

    #[test]
    fn boxes_are_decoded_as_the_contract_says() {
        let cls = [0.1, 0.9, 0.2, 0.7, 0.9, 0.6];
        let mut reg = vec![0.0f32; 36];
        // Cell 4 (row 1, column 1): cos 0, sin 1, dx 0.05 → 0.1 m, dy −0.1 → −0.2 m, log w 0 → e, log l 2 → e³.
        for (c, v) in [0.0, 1.0, 0.05, -0.1, 0.0, 2.0].into_iter().enumerate() {
            reg[c * 6 + 4] = v;
        }
        let mut out = Vec::new();
        Decoder::new(&config(CellAnchor::Center))
            .decode(&cls, &reg, 0.5, &mut out)
            .unwrap();
        // Four cells pass; the two best are cells 1 and 4 (tied at 0.9, lower index first).
        assert_eq!(out.iter().map(|c| c.cell).collect::<Vec<_>>(), [1, 4]);
        let b = out[1].bbox;
        let (cx, cy) = (0.4 * 1.5, -0.4 + 0.4 * 1.5);
        assert!(
            (b.x - (cx + 0.1)).abs() < 1e-6 && (b.y - (cy - 0.2)).abs() < 1e-6,
            "{b:?}"
        );
        assert!((b.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            (b.w - 1f64.exp()).abs() < 1e-6 && (b.l - 3f64.exp()).abs() < 1e-5,
            "{b:?}"
        );

        Decoder::new(&config(CellAnchor::Corner))
            .decode(&cls, &reg, 0.5, &mut out)
            .unwrap();
        let b = out[1].bbox;
        assert!(
            (b.x - (0.4 + 0.1)).abs() < 1e-6 && (b.y - (-0.4 + 0.4 - 0.2)).abs() < 1e-6,
            "{b:?}"
        );
    }

    #[test]
    fn nothing_passes_a_threshold_of_one_and_nan_never_passes() {
        let mut out = Vec::new();
        let d = Decoder::new(&config(CellAnchor::Center));
        d.decode(&[1.0; 6], &[0.0; 36], 1.0, &mut out).unwrap();
        assert!(out.is_empty());
        d.decode(&[f32::NAN; 6], &[0.0; 36], 0.0, &mut out).unwrap();
        assert!(out.is_empty());
    }

    #[test]
    fn maps_of_the_wrong_length_are_an_error_not_an_empty_result() {
        let d = Decoder::new(&config(CellAnchor::Center));
        let mut out = vec![];
        for (cls, reg, map) in [
            (5, 36, "cls"),
            (7, 36, "cls"),
            (6, 35, "reg"),
            (6, 0, "reg"),
        ] {
            let e = d
                .decode(&vec![0.9; cls], &vec![0.0; reg], 0.5, &mut out)
                .unwrap_err();
            let DecodeError::MapLength {
                map: named,
                actual,
                expected,
                height,
                width,
            } = e.clone();
            assert_eq!((named, height, width), (map, 2, 3), "{e}");
            assert_eq!(actual, if map == "cls" { cls } else { reg });
            assert_eq!(expected, if map == "cls" { 6 } else { 36 });
            assert!(e.to_string().contains("2x3"), "{e}");
        }
    }
}
