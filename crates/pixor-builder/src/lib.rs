//! The compiler half of the PIXOR toolchain.
//!
//! A [`Profile`] (one TOML file in `models/`) describes an architecture and the
//! detector around it; [`arch::build`] turns it into a typed [`Graph`] with named,
//! seeded parameters; [`weights`] imports and exports those parameters as safetensors
//! under PyTorch's state-dict names; [`fold_bn`] is the optional BatchNorm-folding
//! pass; [`onnx_write`] serializes graph and [`DetectorConfig`] as a standard ONNX
//! model that the runtime, or any other runtime, loads with nothing else.
//! [`onnx_read`] and [`inspect`] read such a model back for reports.
//!
//! Nothing here runs a network: tract appears only for its ONNX protobuf types.

pub mod arch;
pub mod bn_stats;
pub mod fold_bn;
pub mod graph_builder;
pub mod inspect;
pub mod ir;
pub mod onnx_read;
pub mod onnx_write;
pub mod params;
pub mod profile;
pub mod weights;

use std::path::Path;

pub use ir::{Graph, Shape};
pub use pixor_config::DetectorConfig;
pub use profile::Profile;
pub use weights::WeightMismatch;

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("{path}: invalid profile: {reason}")]
    Profile { path: String, reason: String },
    #[error("node {node} ({op}): {detail}")]
    Shape {
        node: String,
        op: &'static str,
        detail: String,
    },
    #[error("{path}: {reason}")]
    Weights { path: String, reason: String },
    #[error("{path}: {n} tensor(s) do not match the graph: {list}", n = mismatches.len(), list = join(mismatches))]
    WeightMismatch {
        path: String,
        mismatches: Vec<WeightMismatch>,
    },
    #[error("{path}: {reason}")]
    Onnx { path: String, reason: String },
}

fn join(m: &[WeightMismatch]) -> String {
    m.iter()
        .map(|m| m.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

impl BuildError {
    pub fn file(path: &Path, e: std::io::Error) -> Self {
        BuildError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        }
    }
}

/// A network and its detector configuration: what an export writes.
#[derive(Debug, Clone)]
pub struct Network {
    pub graph: Graph,
    pub config: DetectorConfig,
}

impl Network {
    pub fn from_profile(profile: &Profile, seed: u64) -> Result<Self, BuildError> {
        Ok(Network {
            graph: arch::build(profile, seed)?,
            config: profile.detector_config(),
        })
    }

    /// Loads trained weights; target statistics recorded in the file replace the profile's.
    pub fn import_weights(&mut self, path: &Path) -> Result<(), BuildError> {
        // Applied only once everything checks out: a refused file changes nothing.
        let mut graph = self.graph.clone();
        let meta = weights::import(&mut graph, path)?;
        let mut config = self.config.clone();
        if let Some(mean) = meta.target_mean {
            config.target_mean = mean;
        }
        if let Some(std) = meta.target_std {
            config.target_std = std;
        }
        config.validate().map_err(|e| BuildError::Weights {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        (self.graph, self.config) = (graph, config);
        Ok(())
    }

    pub fn fold_batch_norms(&mut self) -> Result<usize, BuildError> {
        fold_bn::fold_batch_norms(&mut self.graph)
    }

    pub fn onnx_bytes(&self) -> Vec<u8> {
        onnx_write::to_bytes(&self.graph, &self.config)
    }

    pub fn write_onnx(&self, path: &Path) -> Result<(), BuildError> {
        write_atomically(path, &self.onnx_bytes())
    }

    pub fn summary(&self) -> inspect::ModelSummary {
        inspect::summarize(&self.graph, &self.config)
    }
}

/// Writes through a temporary file in the same folder and renames it into place, so
/// a failed or interrupted write never leaves a partial file at `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), BuildError> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        BuildError::file(path, e)
    })
}
