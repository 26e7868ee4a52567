//! The detector configuration an exported PIXOR model carries with it.
//!
//! `pixor export` writes a [`DetectorConfig`] as one JSON value under the ONNX
//! metadata key [`METADATA_KEY`]; the runtime, and any other runtime's user, reads it
//! back to voxelize the point cloud and decode the network's maps exactly as the
//! model expects. This crate is the single definition of that contract: the builder
//! and the runtime both depend on it, and on nothing of each other.
//!
//! Grid arithmetic lives here too ([`axis_cells`], [`cell_index`]) because the
//! voxelizer, its Python reference and the decoder must agree on it bit for bit.

#![deny(missing_docs)]

mod layout;
mod stages;

pub use layout::{ChannelLayout, OutOfRange};
pub use stages::{
    Stages, BEV_NODE, BOXES_OUTPUT, DECODE_PREFIX, POINTS_INPUT, PREPROCESS_PREFIX, SCORES_OUTPUT,
    STAGES_KEY,
};

use serde::{Deserialize, Serialize};

/// The ONNX `metadata_props` key under which the configuration is stored.
pub const METADATA_KEY: &str = "pixor.config";

/// Version of the JSON layout below; bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;

/// Number of regression channels: cos θ, sin θ, dx, dy, log w, log l.
pub const REG_CHANNELS: usize = 6;

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not JSON, or JSON that does not match [`DetectorConfig`]: a missing, mistyped or
    /// unknown field, or an unknown enum value.
    #[error("pixor.config is not valid JSON for this format: {0}")]
    Json(#[from] serde_json::Error),
    /// Well-formed but inconsistent (see [`DetectorConfig::validate`]); the message names
    /// the field and the value that fails.
    #[error("pixor.config: {0}")]
    Invalid(String),
    /// The model's metadata has no [`METADATA_KEY`] entry.
    #[error("no pixor.config in the model's metadata (not exported by `pixor export`?)")]
    Missing,
}

fn invalid(msg: impl Into<String>) -> ConfigError {
    ConfigError::Invalid(msg.into())
}

/// Region of interest in the LiDAR frame, metres, each range half-open `[min, max)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Roi {
    /// `[min, max)` along x (forward).
    pub x: [f32; 2],
    /// `[min, max)` along y (left).
    pub y: [f32; 2],
    /// `[min, max)` along z (up); the height slices divide it.
    pub z: [f32; 2],
}

/// Cell sizes in metres: `xy` for the BEV grid, `z` for the height slices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Resolution {
    /// Side of a BEV grid cell, along both x and y.
    pub xy: f32,
    /// Thickness of a height slice.
    pub z: f32,
}

/// Where, inside an output cell, the regressed offsets (dx, dy) are measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CellAnchor {
    /// The cell's centre (the paper's convention).
    Center,
    /// The cell's lower corner, min x and min y (philip-huang/PIXOR's convention).
    Corner,
}

/// How the yaw is encoded; only one convention exists today, named so that a
/// reader can refuse a model written under another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum YawConvention {
    /// `θ = atan2(reg[1], reg[0])` in the LiDAR frame, counter-clockwise from +x;
    /// the box length l lies along the heading.
    #[serde(rename = "lidar_ccw_from_x")]
    LidarCcwFromX,
}

/// Everything a runtime needs besides the network itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// Version of this JSON layout; only [`FORMAT_VERSION`] is accepted.
    pub format_version: u32,
    /// Name of the architecture profile the model was built from.
    pub profile: String,
    /// The region the input grid covers, cut into cells by [`cell_index`].
    pub roi: Roi,
    /// Cell sizes of the input grid.
    pub resolution: Resolution,
    /// Names of the input channels in order; see [`ChannelLayout`].
    pub channels: Vec<String>,
    /// The network input `bev`, NCHW: (1, channels, y cells, x cells).
    pub input_shape: [usize; 4],
    /// Input cells per output cell along each axis.
    pub output_stride: usize,
    /// Per regression channel, the offset of the targets' normalization: the network
    /// emits `(v - mean) / std`, so decoding computes `v · std + mean`. Finite.
    pub target_mean: [f32; REG_CHANNELS],
    /// Per regression channel, the scale of that normalization. Finite and positive.
    pub target_std: [f32; REG_CHANNELS],
    /// Where the regressed centre offsets are measured from.
    pub cell_anchor: CellAnchor,
    /// How the regressed yaw is encoded.
    pub yaw_convention: YawConvention,
    /// Default detection threshold in `[0, 1]`: a cell whose score is strictly above it
    /// is a candidate.
    pub score_threshold: f32,
    /// Default NMS IoU threshold in `[0, 1]`: a candidate overlapping a kept box by more
    /// is suppressed.
    pub nms_iou: f32,
    /// At most this many candidates, the best scoring, go into NMS; at least 1.
    pub pre_nms_top_k: usize,
}

/// Cells along one axis: `round((max - min) / res)`, computed in f32 as the
/// voxelizer contract states. Unchecked: a negative or NaN quotient gives 0, an
/// overflowing one saturates; [`DetectorConfig::validate`] bounds the result.
pub fn axis_cells(range: [f32; 2], res: f32) -> usize {
    ((range[1] - range[0]) / res).round() as usize
}

/// The cell index of coordinate `v`: `floor((v - min) / res)` in f32, subtract then
/// divide, exactly as written (no reciprocal, no fused multiply-add). Out-of-range
/// values give indices outside `0..n`; NaN gives `None`.
#[inline]
pub fn cell_index(v: f32, min: f32, res: f32) -> Option<i64> {
    let t = ((v - min) / res).floor();
    if t.is_nan() {
        None
    } else {
        // Saturating cast: ±inf and huge values land far outside any grid.
        Some(t as i64)
    }
}

/// Where each cell of one axis begins, as [`cell_index`] draws the line: element `k`
/// (for `k` in `0..=n`) is the smallest f32 `v` with `cell_index(v, min, res) >= k`
/// (+∞ if none is). `v` lies in cell `k` iff `bounds[k] <= v < bounds[k + 1]`: with these
/// a graph finds a point's cell by comparisons alone, which every runtime computes
/// exactly, where a division may be turned into a multiplication by the reciprocal.
/// Costs a binary search over the f32 values per boundary.
pub fn cell_boundaries(min: f32, res: f32, n: usize) -> Vec<f32> {
    // f32 in numeric order as integers: negative values mirrored below zero.
    fn key(v: f32) -> i64 {
        let bits = v.to_bits() as i32 as i64;
        if bits >= 0 {
            bits
        } else {
            -(bits & 0x7fff_ffff)
        }
    }
    fn value(key: i64) -> f32 {
        if key >= 0 {
            f32::from_bits(key as u32)
        } else {
            f32::from_bits((-key) as u32 | 0x8000_0000)
        }
    }
    let at_least = |v: f32, k: i64| cell_index(v, min, res).is_some_and(|i| i >= k);
    (0..=n as i64)
        .map(|k| {
            let (mut lo, mut hi) = (key(f32::MIN), key(f32::MAX));
            if !at_least(f32::MAX, k) {
                return f32::INFINITY;
            }
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if at_least(value(mid), k) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            value(lo)
        })
        .collect()
}

impl DetectorConfig {
    /// Parses and [validates](DetectorConfig::validate) one JSON value.
    ///
    /// Refuses text that does not deserialize, unknown fields included
    /// ([`ConfigError::Json`]), and an inconsistent configuration ([`ConfigError::Invalid`]).
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let config: DetectorConfig = serde_json::from_str(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Finds and parses the configuration among a model's metadata entries (ONNX
    /// `metadata_props` as key/value pairs).
    ///
    /// [`ConfigError::Missing`] without a [`METADATA_KEY`] entry (the first one is read);
    /// otherwise the errors of [`DetectorConfig::from_json`].
    pub fn from_metadata<'a>(
        entries: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Self, ConfigError> {
        let (_, value) = entries
            .into_iter()
            .find(|(k, _)| *k == METADATA_KEY)
            .ok_or(ConfigError::Missing)?;
        Self::from_json(value)
    }

    /// The configuration as one line of JSON, the value [`DetectorConfig::from_json`]
    /// reads. Not validated: an invalid configuration is written as it is.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a DetectorConfig always serializes")
    }

    /// BEV grid size as (x cells, y cells).
    pub fn grid_xy(&self) -> (usize, usize) {
        (
            axis_cells(self.roi.x, self.resolution.xy),
            axis_cells(self.roi.y, self.resolution.xy),
        )
    }

    /// Height slices: `roi.z` over `resolution.z`, as [`axis_cells`] counts them.
    pub fn height_slices(&self) -> usize {
        axis_cells(self.roi.z, self.resolution.z)
    }

    /// The channel layout [`DetectorConfig::channels`] names; refused as
    /// [`ConfigError::Invalid`] when they name none (see [`ChannelLayout::from_names`]).
    pub fn layout(&self) -> Result<ChannelLayout, ConfigError> {
        ChannelLayout::from_names(&self.channels)
    }

    /// Output map size as (height, width) = (y cells, x cells) / stride, from
    /// `input_shape`. Panics when `output_stride` is 0, which [`DetectorConfig::validate`]
    /// refuses.
    pub fn output_hw(&self) -> (usize, usize) {
        (
            self.input_shape[2] / self.output_stride,
            self.input_shape[3] / self.output_stride,
        )
    }

    /// Checks every internal consistency a runtime relies on, refusing the first that
    /// fails with [`ConfigError::Invalid`]: the format version; finite ROI ranges with
    /// min < max and finite, positive resolutions; 1 to 2^16 cells along each axis;
    /// channel names of a known layout; an input of at most 2^31 floats, so that it stays
    /// allocatable; as many occupancy channels as height slices; `input_shape` matching
    /// all of these; an `output_stride` dividing the grid; finite means and positive
    /// deviations; both thresholds in `[0, 1]`; `pre_nms_top_k` at least 1.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.format_version != FORMAT_VERSION {
            return Err(invalid(format!(
                "format_version {} is not supported (this build reads {FORMAT_VERSION})",
                self.format_version
            )));
        }
        for (axis, r) in [("x", self.roi.x), ("y", self.roi.y), ("z", self.roi.z)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(invalid(format!(
                    "roi.{axis} = {r:?} is not a finite range with min < max"
                )));
            }
        }
        for (name, res) in [("xy", self.resolution.xy), ("z", self.resolution.z)] {
            if !(res.is_finite() && res > 0.0) {
                return Err(invalid(format!(
                    "resolution.{name} = {res} must be positive"
                )));
            }
        }
        const MAX_CELLS_PER_AXIS: usize = 1 << 16;
        let (nx, ny) = self.grid_xy();
        let nz = self.height_slices();
        for (axis, n) in [("x", nx), ("y", ny), ("z", nz)] {
            if n == 0 || n > MAX_CELLS_PER_AXIS {
                return Err(invalid(format!(
                    "the roi and resolution give {n} cells along {axis} (allowed 1..={MAX_CELLS_PER_AXIS})"
                )));
            }
        }
        // The input tensor must stay allocatable: 2^31 floats is 8 GiB already.
        const MAX_INPUT_ELEMENTS: usize = 1 << 31;
        let layout = self.layout()?;
        let elements = layout.channel_count() * nx * ny;
        if elements > MAX_INPUT_ELEMENTS {
            return Err(invalid(format!(
                "the input would hold {elements} floats ({} x {ny} x {nx}), more than {MAX_INPUT_ELEMENTS}",
                layout.channel_count()
            )));
        }
        if layout.height_slices != nz {
            return Err(invalid(format!(
                "channels name {} height slices but roi.z / resolution.z gives {nz}",
                layout.height_slices
            )));
        }
        let expected = [1, layout.channel_count(), ny, nx];
        if self.input_shape != expected {
            return Err(invalid(format!(
                "input_shape {:?} disagrees with the roi, resolution and channels, which give {expected:?}",
                self.input_shape
            )));
        }
        if self.output_stride == 0 || ny % self.output_stride != 0 || nx % self.output_stride != 0 {
            return Err(invalid(format!(
                "output_stride {} does not divide the grid {ny}x{nx}",
                self.output_stride
            )));
        }
        if self.target_std.iter().any(|s| !(s.is_finite() && *s > 0.0))
            || self.target_mean.iter().any(|m| !m.is_finite())
        {
            return Err(invalid(
                "target_mean must be finite and target_std positive",
            ));
        }
        if !(0.0..=1.0).contains(&self.score_threshold) {
            return Err(invalid(format!(
                "score_threshold {} is not in [0, 1]",
                self.score_threshold
            )));
        }
        if !(0.0..=1.0).contains(&self.nms_iou) {
            return Err(invalid(format!(
                "nms_iou {} is not in [0, 1]",
                self.nms_iou
            )));
        }
        if self.pre_nms_top_k == 0 {
            return Err(invalid("pre_nms_top_k must be at least 1"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod boundary_tests {
    use super::*;

    #[test]
    fn each_boundary_is_the_first_value_of_its_cell() {
        for (min, res, n) in [
            (0.0f32, 0.1f32, 704),
            (-40.0, 0.2, 400),
            (-2.5, 0.1, 35),
            (0.3, 0.7, 9),
        ] {
            let b = cell_boundaries(min, res, n);
            assert_eq!(b.len(), n + 1);
            for (k, &v) in b.iter().enumerate() {
                assert_eq!(
                    cell_index(v, min, res),
                    Some(k as i64),
                    "{min} {res} k={k} v={v}"
                );
                assert!(
                    cell_index(v.next_down(), min, res).unwrap() < k as i64,
                    "k={k} v={v}"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn paper() -> DetectorConfig {
        DetectorConfig {
            format_version: FORMAT_VERSION,
            profile: "pixor-kitti".into(),
            roi: Roi {
                x: [0.0, 70.0],
                y: [-40.0, 40.0],
                z: [-2.5, 1.0],
            },
            resolution: Resolution { xy: 0.1, z: 0.1 },
            channels: ChannelLayout {
                height_slices: 35,
                out_of_range: OutOfRange::Channels,
            }
            .names(),
            input_shape: [1, 38, 800, 700],
            output_stride: 4,
            target_mean: [0.0; 6],
            target_std: [1.0; 6],
            cell_anchor: CellAnchor::Center,
            yaw_convention: YawConvention::LidarCcwFromX,
            score_threshold: 0.5,
            nms_iou: 0.1,
            pre_nms_top_k: 1000,
        }
    }

    #[test]
    fn paper_config_round_trips_through_json() {
        let c = paper();
        c.validate().unwrap();
        let back = DetectorConfig::from_json(&c.to_json()).unwrap();
        assert_eq!(back, c);
        assert_eq!(c.grid_xy(), (700, 800));
        assert_eq!(c.output_hw(), (200, 175));
    }

    #[test]
    fn inconsistent_input_shape_is_named() {
        let mut c = paper();
        c.input_shape = [1, 38, 800, 704];
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("[1, 38, 800, 704]") && err.contains("[1, 38, 800, 700]"),
            "{err}"
        );
    }

    #[test]
    fn absurd_grid_is_refused() {
        let mut c = paper();
        c.resolution.xy = 1e-6;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("cells along"));
    }

    #[test]
    fn unknown_fields_are_refused() {
        let mut v: serde_json::Value = serde_json::from_str(&paper().to_json()).unwrap();
        v["surprise"] = 1.into();
        assert!(DetectorConfig::from_json(&v.to_string()).is_err());
    }

    #[test]
    fn cell_index_is_floor_of_subtract_then_divide() {
        assert_eq!(cell_index(0.0, 0.0, 0.1), Some(0));
        assert_eq!(cell_index(-0.0, 0.0, 0.1), Some(0));
        assert_eq!(cell_index(-1e-30, 0.0, 0.1), Some(-1));
        assert_eq!(cell_index(69.99999, 0.0, 0.1), Some(699));
        assert_eq!(cell_index(f32::INFINITY, 0.0, 0.1), Some(i64::MAX));
        assert_eq!(cell_index(f32::NAN, 0.0, 0.1), None);
        // 0.3 / 0.1 in f32 is 2.9999998 under a reciprocal multiply but 3 when divided.
        assert_eq!(
            cell_index(0.3, 0.0, 0.1),
            Some((0.3f32 / 0.1f32).floor() as i64)
        );
    }
}
