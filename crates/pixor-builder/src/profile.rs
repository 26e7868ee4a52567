//! Architecture profiles: the TOML files in `models/`, parsed and validated.

use std::path::Path;

use pixor_config::{
    CellAnchor, ChannelLayout, DetectorConfig, OutOfRange, Resolution, Roi, YawConvention,
    FORMAT_VERSION,
};
use serde::Deserialize;

use crate::BuildError;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub detector: DetectorSection,
    pub backbone: Backbone,
    pub top_down: TopDown,
    pub header: Header,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutOfRangeSetting {
    Channels,
    Drop,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorSection {
    pub profile: String,
    pub roi: Roi,
    pub resolution: Resolution,
    pub out_of_range: OutOfRangeSetting,
    pub cell_anchor: CellAnchor,
    pub target_mean: [f32; 6],
    pub target_std: [f32; 6],
    pub score_threshold: f32,
    pub nms_iou: f32,
    pub pre_nms_top_k: usize,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum Backbone {
    /// The paper's: a stem of 3×3 convs, then four stages of bottleneck residual units.
    #[serde(rename = "resnet-bottleneck")]
    Resnet {
        stem_channels: Vec<usize>,
        units: [usize; 4],
        middle_channels: [usize; 4],
        expansion: usize,
    },
    /// VGG16's conv stages (channels per conv, per stage) with 2×2 pooling between
    /// stages; the last three stages feed the top-down path.
    #[serde(rename = "vgg")]
    Vgg { stages: Vec<Vec<usize>> },
}

/// The FPN-like path: 1×1 lateral convs on the last three backbone stages (deepest
/// first); each upsampling goes to the next lateral's channel count.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopDown {
    pub lateral_channels: [usize; 3],
}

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

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    #[serde(default = "default_variant")]
    pub variant: HeaderVariant,
    /// Width of the shared convs.
    pub channels: usize,
    /// Width of the per-head convs; chosen so the variants' parameter counts stay close.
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
    /// (shared convs, per-head convs)
    pub fn conv_counts(self) -> (usize, usize) {
        match self {
            HeaderVariant::FullyShared => (4, 0),
            HeaderVariant::PartiallyShared => (2, 2),
            HeaderVariant::NonSharing => (0, 4),
        }
    }
}

impl Profile {
    pub fn load(path: &Path) -> Result<Self, BuildError> {
        let text = std::fs::read_to_string(path).map_err(|e| BuildError::file(path, e))?;
        Self::parse(&text, path)
    }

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
