//! Architecture profiles: the TOML files in `models/`, parsed and validated.

use std::path::Path;

use pixor_config::{
    CellAnchor, ChannelLayout, DetectorConfig, OutOfRange, Resolution, Roi, YawConvention,
    FORMAT_VERSION,
};
use serde::Deserialize;

use crate::BuildError;

/// An architecture profile, one TOML file of `models/`; [`Profile::load`] and
/// [`Profile::parse`] refuse unknown keys and invalid values. Built by value, it is
/// unchecked.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// The `[detector]` table: the input grid and the decoding defaults.
    pub detector: DetectorSection,
    /// The `[backbone]` table.
    pub backbone: Backbone,
    /// The `[top_down]` table.
    pub top_down: TopDown,
    /// The `[header]` table.
    pub header: Header,
}

/// `out_of_range` as a profile spells it; see [`OutOfRange`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutOfRangeSetting {
    /// `"channels"`: [`OutOfRange::Channels`].
    Channels,
    /// `"drop"`: [`OutOfRange::Drop`].
    Drop,
}

/// The `[detector]` table. Fields become the [`DetectorConfig`] fields of the same
/// names, which document them; `out_of_range` decides the channels.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorSection {
    /// The profile's name, recorded in the model.
    pub profile: String,
    /// The region the input grid covers, metres.
    pub roi: Roi,
    /// Cell sizes of the input grid.
    pub resolution: Resolution,
    /// What happens to points outside the ROI's z range.
    pub out_of_range: OutOfRangeSetting,
    /// Where the regressed centre offsets are measured from.
    pub cell_anchor: CellAnchor,
    /// Mean of each regression target; a weights file's statistics replace it.
    pub target_mean: [f32; 6],
    /// Standard deviation of each regression target; a weights file's replace it.
    pub target_std: [f32; 6],
    /// Default detection threshold.
    pub score_threshold: f32,
    /// Default NMS IoU threshold.
    pub nms_iou: f32,
    /// Default number of candidates that go into NMS.
    pub pre_nms_top_k: usize,
}

/// The `[backbone]` table; its `kind` key picks the variant.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum Backbone {
    /// The paper's: a stem of 3×3 convs, then four stages of bottleneck residual units.
    #[serde(rename = "resnet-bottleneck")]
    Resnet {
        /// Width of each stem conv, all at stride 1.
        stem_channels: Vec<usize>,
        /// Bottleneck units per stage; each stage's first unit has stride 2.
        units: [usize; 4],
        /// Middle (3×3) width of each stage's units.
        middle_channels: [usize; 4],
        /// A unit's output width as a multiple of its middle width.
        expansion: usize,
    },
    /// VGG16's conv stages (channels per conv, per stage) with 2×2 pooling between
    /// stages; the last three stages feed the top-down path.
    #[serde(rename = "vgg")]
    Vgg {
        /// Per stage, the width of each 3×3 conv; at least three stages.
        stages: Vec<Vec<usize>>,
    },
}

/// The FPN-like path: 1×1 lateral convs on the last three backbone stages (deepest
/// first); each upsampling goes to the next lateral's channel count.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopDown {
    /// Width of each lateral conv, deepest first; the last is the width of the map the
    /// header reads.
    pub lateral_channels: [usize; 3],
}

/// How the score and geometry heads share the header's four convs (the paper's header
/// ablation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeaderVariant {
    /// Both heads read the same four convs (the paper's default).
    FullyShared,
    /// Two shared convs, then two per head.
    PartiallyShared,
    /// Four convs per head.
    NonSharing,
}

/// The `[header]` table: four 3×3 conv → BN layers, shared or per head as
/// [`HeaderVariant`] says, then the score and geometry convs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Which convs the heads share; fully shared when absent.
    #[serde(default = "default_variant")]
    pub variant: HeaderVariant,
    /// Width of the shared convs.
    pub channels: usize,
    /// Width of the per-head convs, 64 when absent; chosen so the variants' parameter
    /// counts stay close.
    #[serde(default = "default_branch_channels")]
    pub branch_channels: usize,
    /// ReLU after each header BatchNorm (the paper); philip-huang/PIXOR has none.
    pub relu: bool,
}

fn default_variant() -> HeaderVariant {
    HeaderVariant::FullyShared
}

fn default_branch_channels() -> usize {
    64
}

impl HeaderVariant {
    /// (shared convs, per-head convs), four convs on each head's path.
    pub fn conv_counts(self) -> (usize, usize) {
        match self {
            HeaderVariant::FullyShared => (4, 0),
            HeaderVariant::PartiallyShared => (2, 2),
            HeaderVariant::NonSharing => (0, 4),
        }
    }
}

impl Profile {
    /// Reads and parses the profile at `path`; refuses ([`BuildError::File`]) a file
    /// that cannot be read, and what [`Self::parse`] refuses.
    pub fn load(path: &Path) -> Result<Self, BuildError> {
        let text = std::fs::read_to_string(path).map_err(|e| BuildError::file(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses and validates the profile `text`; `path` only names it in errors.
    ///
    /// Refuses ([`BuildError::Profile`]) TOML that does not match the schema, unknown
    /// keys included; more height slices than pixor-config allows cells on an axis
    /// (checked before any is named); a [`DetectorConfig`] that fails its validation;
    /// and empty or zero widths, unit counts or expansion, or fewer than three VGG stages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, BuildError> {
        let profile: Profile = toml::from_str(text).map_err(|e| BuildError::Profile {
            path: path.display().to_string(),
            reason: e.message().to_string(),
        })?;
        // `detector_config` names one channel per height slice: a zero or tiny
        // resolution.z must be refused before it asks for billions of names (or usize::MAX).
        let (z, resolution_z) = (profile.detector.roi.z, profile.detector.resolution.z);
        let height_slices = pixor_config::axis_cells(z, resolution_z);
        if height_slices > MAX_HEIGHT_SLICES {
            return Err(BuildError::Profile {
                path: path.display().to_string(),
                reason: format!(
                    "roi.z {z:?} and resolution.z {resolution_z} give {height_slices} height slices (allowed at most {MAX_HEIGHT_SLICES})"
                ),
            });
        }
        profile
            .detector_config()
            .validate()
            .map_err(|e| BuildError::Profile {
                path: path.display().to_string(),
                reason: e.to_string(),
            })?;
        profile
            .validate_architecture()
            .map_err(|reason| BuildError::Profile {
                path: path.display().to_string(),
                reason,
            })?;
        Ok(profile)
    }

    fn validate_architecture(&self) -> Result<(), String> {
        let positive = |what: &str, v: &[usize]| {
            if v.is_empty() || v.contains(&0) {
                Err(format!("{what} must be non-empty and positive, got {v:?}"))
            } else {
                Ok(())
            }
        };
        match &self.backbone {
            Backbone::Resnet {
                stem_channels,
                units,
                middle_channels,
                expansion,
            } => {
                positive("backbone.stem_channels", stem_channels)?;
                positive("backbone.units", units)?;
                positive("backbone.middle_channels", middle_channels)?;
                positive("backbone.expansion", &[*expansion])?;
            }
            Backbone::Vgg { stages } => {
                if stages.len() < 3 {
                    return Err(format!(
                        "backbone.stages: need at least 3 stages, got {}",
                        stages.len()
                    ));
                }
                for (i, s) in stages.iter().enumerate() {
                    positive(&format!("backbone.stages[{i}]"), s)?;
                }
            }
        }
        positive("top_down.lateral_channels", &self.top_down.lateral_channels)?;
        positive(
            "header.channels",
            &[self.header.channels, self.header.branch_channels],
        )?;
        Ok(())
    }

    /// The input's channel layout: one occupancy channel per height slice of `roi.z`,
    /// the out-of-range channels if asked for, and the reflectance.
    pub fn layout(&self) -> ChannelLayout {
        let height_slices =
            pixor_config::axis_cells(self.detector.roi.z, self.detector.resolution.z);
        let out_of_range = match self.detector.out_of_range {
            OutOfRangeSetting::Channels => OutOfRange::Channels,
            OutOfRangeSetting::Drop => OutOfRange::Drop,
        };
        ChannelLayout {
            height_slices,
            out_of_range,
        }
    }

    /// The metadata the exported model carries. The output stride is the paper's 4
    /// for every backbone here; the builder checks the graph really produces it.
    ///
    /// Not validated. It names one channel per height slice, so on a profile that did
    /// not come through [`Self::parse`] a tiny `resolution.z` can ask for any amount of
    /// memory.
    pub fn detector_config(&self) -> DetectorConfig {
        let d = &self.detector;
        let layout = self.layout();
        let nx = pixor_config::axis_cells(d.roi.x, d.resolution.xy);
        let ny = pixor_config::axis_cells(d.roi.y, d.resolution.xy);
        DetectorConfig {
            format_version: FORMAT_VERSION,
            profile: d.profile.clone(),
            roi: d.roi,
            resolution: d.resolution,
            channels: layout.names(),
            input_shape: [1, layout.channel_count(), ny, nx],
            output_stride: OUTPUT_STRIDE,
            target_mean: d.target_mean,
            target_std: d.target_std,
            cell_anchor: d.cell_anchor,
            yaw_convention: YawConvention::LidarCcwFromX,
            score_threshold: d.score_threshold,
            nms_iou: d.nms_iou,
            pre_nms_top_k: d.pre_nms_top_k,
        }
    }
}

/// Input cells per output cell along each axis, for every network built here.
pub const OUTPUT_STRIDE: usize = 4;

/// The most height slices a profile may give: pixor-config's limit on cells along any axis,
/// so every profile this refuses would fail the configuration's own validation too.
const MAX_HEIGHT_SLICES: usize = 1 << 16;

#[cfg(test)]
mod tests {
    use super::*;

    fn models_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
    }

    #[test]
    fn shipped_profiles_parse_with_the_papers_shapes() {
        let shapes = [
            ("pixor-kitti", [1, 38, 800, 700]),
            ("pixor-ph-kitti", [1, 36, 800, 700]),
            ("pixor-tor4d", [1, 38, 400, 1000]),
        ];
        for (name, shape) in shapes {
            let p = Profile::load(&models_dir().join(format!("{name}.toml"))).unwrap();
            assert_eq!(p.detector_config().input_shape, shape, "{name}");
            assert_eq!(p.detector.profile, name);
        }
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let path = Path::new("models/broken.toml");
        let text = std::fs::read_to_string(models_dir().join("pixor-kitti.toml")).unwrap();
        let err = Profile::parse(
            &text.replace("units = [3, 6, 6, 3]", "units = [3, 6, 6]"),
            path,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("models/broken.toml"), "{err}");
        let err = Profile::parse(&text.replace("xy = 0.1", "xy = -0.1"), path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("models/broken.toml") && err.contains("resolution.xy"),
            "{err}"
        );
        let err = Profile::parse(&format!("{text}\nsurprise = 1\n"), path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("surprise"), "{err}");
    }
}
