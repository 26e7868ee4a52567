//! The compiler half of the PIXOR toolchain.
//!
//! A [`Profile`] (one TOML file in `models/`) describes an architecture and the
//! detector around it; [`arch::build`] turns it into a typed [`Graph`] with named,
//! seeded parameters; [`weights`] imports and exports those parameters as safetensors
//! under PyTorch's state-dict names; [`fold_bn`] is the optional BatchNorm-folding
//! pass; [`onnx_write`] serializes graph and [`DetectorConfig`] as a standard ONNX
//! model that the runtime, or any other runtime, loads with nothing else;
//! [`stages`] adds the voxelizer and the decoder to that graph in standard operators
//! (a self-contained export: points in, decoded boxes out).
//! [`onnx_read`] and [`inspect`] read such a model back for reports.
//!
//! Nothing here runs a network: tract appears only for its ONNX protobuf types.

#![deny(missing_docs)]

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
pub mod stages;
pub mod weights;

use std::path::Path;

pub use ir::{Graph, Shape};
pub use pixor_config::{DetectorConfig, Stages};
pub use profile::Profile;
pub use weights::WeightMismatch;

/// Everything the builder refuses; each error names the file or the node at fault.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// A file that could not be read or written.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// The I/O error.
        reason: String,
    },
    /// A profile that does not parse, or that describes no valid detector or architecture.
    #[error("{path}: invalid profile: {reason}")]
    Profile {
        /// The profile's file.
        path: String,
        /// What is wrong, naming the key or value.
        reason: String,
    },
    /// A node that does not fit: its inputs, parameters or attributes give no valid
    /// shape, its name is taken, or it takes a built network past its size caps.
    #[error("node {node} ({op}): {detail}")]
    Shape {
        /// The node's name.
        node: String,
        /// The ONNX operator it is written as ([`ir::Op::onnx_type`]).
        op: &'static str,
        /// What does not fit, with the shapes involved.
        detail: String,
    },
    /// A weights file that is not safetensors or whose metadata is invalid, or weights
    /// that safetensors cannot serialize.
    #[error("{path}: {reason}")]
    Weights {
        /// The weights file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A weights file whose tensors do not match the graph's parameters.
    #[error("{path}: {n} tensor(s) do not match the graph: {list}", n = mismatches.len(), list = join(mismatches))]
    WeightMismatch {
        /// The weights file.
        path: String,
        /// Every mismatch, not only the first.
        mismatches: Vec<WeightMismatch>,
    },
    /// An ONNX model that does not decode, carries no valid configuration, or holds
    /// something [`onnx_read`] does not understand or that does not fit together.
    #[error("{path}: {reason}")]
    Onnx {
        /// The model's file.
        path: String,
        /// What is wrong, naming the node, attribute or tensor.
        reason: String,
    },
}

fn join(m: &[WeightMismatch]) -> String {
    m.iter()
        .map(|m| m.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

impl BuildError {
    /// A [`BuildError::File`] for the I/O error `e` on `path`.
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
    /// The network itself: nodes, outputs and parameters.
    pub graph: Graph,
    /// The detector configuration the model carries as metadata.
    pub config: DetectorConfig,
}

impl Network {
    /// Builds the network of `profile` with parameters seeded by `seed` ([`arch::build`]),
    /// and its configuration.
    ///
    /// Refuses ([`BuildError::Shape`]) an architecture whose layers do not fit together,
    /// that misses the output stride, or that passes the caps on a built network
    /// ([`graph_builder::MAX_NODES`], [`graph_builder::MAX_PARAMETER_VALUES`]).
    /// Allocates and initializes every parameter.
    pub fn from_profile(profile: &Profile, seed: u64) -> Result<Self, BuildError> {
        Ok(Network {
            graph: arch::build(profile, seed)?,
            config: profile.detector_config(),
        })
    }

    /// Loads trained weights; target statistics recorded in the file replace the profile's.
    ///
    /// Refuses what [`weights::import`] refuses, and ([`BuildError::Weights`]) statistics
    /// that fail the configuration's validation; a refused file changes nothing. Reads the
    /// whole file and works on a copy of the graph until everything checks out.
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

    /// Folds every Conv → BatchNorm pair into one Conv ([`fold_bn::fold_batch_norms`]);
    /// returns how many were folded. An error may leave the graph partly folded.
    pub fn fold_batch_norms(&mut self) -> Result<usize, BuildError> {
        fold_bn::fold_batch_norms(&mut self.graph)
    }

    /// The network as the bytes of an ONNX file ([`onnx_write::to_model_proto`]).
    /// Infallible; holds the parameters twice besides the graph's while encoding.
    pub fn onnx_bytes(&self) -> Vec<u8> {
        onnx_write::to_bytes(&self.graph, &self.config)
    }

    /// As [`Self::onnx_bytes`], with the voxelizer and/or the decoder inside the graph
    /// ([`stages::add_stages`]); `Stages::NETWORK` gives the plain export's bytes.
    /// Refuses ([`BuildError::Shape`], naming the decoder's `TopK`) what `add_stages`
    /// refuses of this network's configuration: a `pre_nms_top_k` above
    /// [`stages::decode::MAX_TOP_K`].
    pub fn onnx_bytes_with(&self, stages: Stages) -> Result<Vec<u8>, BuildError> {
        use prost::Message;
        let mut model = onnx_write::to_model_proto(&self.graph, &self.config);
        stages::add_stages(&mut model, &self.config, stages).map_err(|detail| {
            BuildError::Shape {
                node: format!("{}top_k", pixor_config::DECODE_PREFIX),
                op: "TopK",
                detail,
            }
        })?;
        Ok(model.encode_to_vec())
    }

    /// Writes [`Self::onnx_bytes`] to `path` through [`write_atomically`]; refuses as it
    /// does.
    pub fn write_onnx(&self, path: &Path) -> Result<(), BuildError> {
        write_atomically(path, &self.onnx_bytes())
    }

    /// Writes [`Self::onnx_bytes_with`] to `path` through [`write_atomically`].
    pub fn write_onnx_with(&self, path: &Path, stages: Stages) -> Result<(), BuildError> {
        write_atomically(path, &self.onnx_bytes_with(stages)?)
    }

    /// What `pixor inspect` reports about this network ([`inspect::summarize`]).
    pub fn summary(&self) -> inspect::ModelSummary {
        inspect::summarize(&self.graph, &self.config)
    }
}

/// Writes through a temporary file in the same folder and renames it into place, so
/// a failed or interrupted write never leaves a partial file at `path`.
///
/// Refuses ([`BuildError::File`], naming `path`) any I/O error, after removing the
/// temporary file; the data is synced to disk before the rename.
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
