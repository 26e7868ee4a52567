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

mod layout;

pub use layout::{ChannelLayout, OutOfRange};

use serde::{Deserialize, Serialize};

/// The ONNX `metadata_props` key under which the configuration is stored.
pub const METADATA_KEY: &str = "pixor.config";

/// Version of the JSON layout below; bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;

/// Number of regression channels: cos θ, sin θ, dx, dy, log w, log l.
pub const REG_CHANNELS: usize = 6;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("pixor.config is not valid JSON for this format: {0}")]
    Json(#[from] serde_json::Error),
    #[error("pixor.config: {0}")]
    Invalid(String),
    #[error("no pixor.config in the model's metadata (not exported by `pixor export`?)")]
    Missing,
}

fn invalid(msg: impl Into<String>) -> ConfigError {
    ConfigError::Invalid(msg.into())
}

/// Region of interest in the LiDAR frame, metres, each range half-open `[min, max)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Roi {
    pub x: [f32; 2],
    pub y: [f32; 2],
    pub z: [f32; 2],
}

/// Cell sizes in metres: `xy` for the BEV grid, `z` for the height slices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Resolution {
    pub xy: f32,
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
    /// θ = atan2(reg[1], reg[0]) in the LiDAR frame, counter-clockwise from +x;
    /// the box length l lies along the heading.
    #[serde(rename = "lidar_ccw_from_x")]
    LidarCcwFromX,
}

/// Everything a runtime needs besides the network itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    pub format_version: u32,
    /// Name of the architecture profile the model was built from.
    pub profile: String,
    pub roi: Roi,
    pub resolution: Resolution,
    /// Names of the input channels in order; see [`ChannelLayout`].
    pub channels: Vec<String>,
    /// The network input `bev`, NCHW: (1, channels, y cells, x cells).
    pub input_shape: [usize; 4],
    /// Input cells per output cell along each axis.
    pub output_stride: usize,
    pub target_mean: [f32; REG_CHANNELS],
    pub target_std: [f32; REG_CHANNELS],
    pub cell_anchor: CellAnchor,
    pub yaw_convention: YawConvention,
    pub score_threshold: f32,
    pub nms_iou: f32,
    pub pre_nms_top_k: usize,
}

/// Cells along one axis: `round((max - min) / res)`, computed in f32 as the
/// voxelizer contract states.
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

impl DetectorConfig {
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let config: DetectorConfig = serde_json::from_str(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Finds and parses the configuration among a model's metadata entries (ONNX
    /// `metadata_props` as key/value pairs).
    pub fn from_metadata<'a>(
        entries: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Self, ConfigError> {
        let (_, value) = entries
            .into_iter()
            .find(|(k, _)| *k == METADATA_KEY)
            .ok_or(ConfigError::Missing)?;
        Self::from_json(value)
    }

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

    pub fn height_slices(&self) -> usize {
        axis_cells(self.roi.z, self.resolution.z)
    }

    pub fn layout(&self) -> Result<ChannelLayout, ConfigError> {
        ChannelLayout::from_names(&self.channels)
    }

    /// Output map size as (height, width) = (y cells, x cells) / stride.
    pub fn output_hw(&self) -> (usize, usize) {
        (
            self.input_shape[2] / self.output_stride,
            self.input_shape[3] / self.output_stride,
        )
    }

    /// Checks every internal consistency a runtime relies on.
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
