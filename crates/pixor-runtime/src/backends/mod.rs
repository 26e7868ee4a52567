//! Which runtime computes the network: tract always, onnxruntime with the `ort` feature.

#[cfg(feature = "ort")]
pub mod onnxruntime;
pub mod tract;

use std::path::{Path, PathBuf};

use pixor_config::DetectorConfig;
use tract_onnx::pb;
use tract_onnx::prelude::Tensor;

use crate::backends::tract::{Network, NetworkOutput};
use crate::graph::sparse_stem::SparseStem;
use crate::pipeline::voxelize::VoxelColumns;
use crate::RuntimeError;

/// The runtime a [`crate::Detector`] runs its network on.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Backend {
    /// tract, pure Rust, the deployment default.
    #[default]
    Tract,
    /// onnxruntime from a shared library: `library`, or `$ORT_DYLIB_PATH` when `None`.
    /// Needs the crate's `ort` feature.
    Onnxruntime { library: Option<PathBuf> },
}

impl Backend {
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Tract => "tract",
            Backend::Onnxruntime { .. } => "onnxruntime",
        }
    }
}

/// A loaded network on one of the backends.
pub(crate) enum Runner {
    /// tract, with the first convolutions computed sparsely ahead of it when the graph
    /// allows ([`SparseStem`]); the stem's output tensor is reused frame after frame.
    Tract {
        network: Network,
        stem: Option<Box<(SparseStem, Option<Tensor>)>>,
        fused_conv_units: usize,
    },
    #[cfg(feature = "ort")]
    Onnxruntime(crate::backends::onnxruntime::OrtNetwork),
}

impl Runner {
    pub(crate) fn new(
        backend: &Backend,
        model: (&pb::ModelProto, &[u8]),
        config: &DetectorConfig,
        threads: usize,
        plain_graph: bool,
        path: &Path,
    ) -> Result<Self, RuntimeError> {
        match backend {
            Backend::Tract => {
                let stem = if plain_graph {
                    None
                } else {
                    SparseStem::from_model(model.0, config)
                };
                let start = stem.as_ref().map(|s| (s.output_name(), s.output_shape()));
                let replaced = if plain_graph {
                    crate::graph::model::Replacements::default()
                } else {
                    crate::graph::model::Replacements::find(model.0)
                };
                let (plan, fused_conv_units) =
                    crate::graph::model::tract_plan(model.0, config, path, start, &replaced)?;
                let network = Network::new(plan, threads);
                let stem = match stem {
                    Some(mut stem) => {
                        stem.allocate().map_err(|e| RuntimeError::Model {
                            path: path.display().to_string(),
                            reason: format!("cannot allocate the sparse first convolution's buffers for {:?}: {e}", stem.output_shape()),
                        })?;
                        Some(Box::new((stem, None)))
                    }
                    None => None,
                };
                Ok(Runner::Tract {
                    network,
                    stem,
                    fused_conv_units,
                })
            }
            #[cfg(feature = "ort")]
            Backend::Onnxruntime { library } => {
                let library = crate::backends::onnxruntime::library_path(library.as_deref())?;
                let network = crate::backends::onnxruntime::OrtNetwork::new(
                    model.1,
                    &config.input_shape,
                    threads,
                    &library,
                )
                .map_err(|e| match e {
                    RuntimeError::Network(reason) => RuntimeError::Model {
                        path: path.display().to_string(),
                        reason,
                    },
                    other => other,
                })?;
                Ok(Runner::Onnxruntime(network))
            }
            #[cfg(not(feature = "ort"))]
            Backend::Onnxruntime { .. } => {
                let _ = model;
                Err(RuntimeError::Options(
                    "this build has no onnxruntime backend (pixor-runtime's cargo feature `ort`)"
                        .into(),
                ))
            }
        }
    }

    /// How many of the graph's first layers run sparsely outside it (0: none).
    pub(crate) fn sparse_stem_layers(&self) -> usize {
        match self {
            Runner::Tract {
                stem: Some(stem), ..
            } => stem.0.layers(),
            _ => 0,
        }
    }

    /// How many convolution units run as the runtime's fused nodes (0: none).
    pub(crate) fn fused_conv_units(&self) -> usize {
        match self {
            Runner::Tract {
                fused_conv_units, ..
            } => *fused_conv_units,
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(_) => 0,
        }
    }

    /// Whether this network reads the voxelizer's columns ([`Self::run_columns`]) rather
    /// than a dense input tensor ([`Self::run_dense`]): tract with a sparse stem.
    pub(crate) fn reads_columns(&self) -> bool {
        matches!(self, Runner::Tract { stem: Some(_), .. })
    }

    /// Runs on the dense `input`, handing it back for reuse.
    pub(crate) fn run_dense(
        &mut self,
        input: Tensor,
    ) -> Result<(Tensor, NetworkOutput), RuntimeError> {
        match self {
            Runner::Tract {
                network,
                stem: None,
                ..
            } => network.run(input),
            Runner::Tract { stem: Some(_), .. } => Err(RuntimeError::Network(
                "this network's sparse stem reads voxel columns, not a dense tensor".into(),
            )),
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(network) => {
                let output = network.run(crate::backends::tract::plain_f32(&input))?;
                Ok((input, output))
            }
        }
    }

    /// Runs on the voxelized `columns` (only when [`Self::reads_columns`]).
    pub(crate) fn run_columns(
        &mut self,
        columns: &VoxelColumns,
    ) -> Result<NetworkOutput, RuntimeError> {
        let Runner::Tract {
            network,
            stem: Some(stem),
            ..
        } = self
        else {
            return Err(RuntimeError::Network(
                "this network reads a dense tensor, not voxel columns".into(),
            ));
        };
        let (stem, buffer) = &mut **stem;
        let fresh = buffer.is_none();
        let mut out = match buffer.take() {
            Some(t) => t,
            None => Tensor::zero::<f32>(&stem.output_shape())
                .map_err(|e| RuntimeError::Network(format!("stem output: {e:#}")))?,
        };
        {
            let mut view = out
                .try_as_plain_ram_mut()
                .map_err(|e| RuntimeError::Network(format!("{e:#}")))?;
            let slice = view
                .as_slice_mut::<f32>()
                .map_err(|e| RuntimeError::Network(format!("{e:#}")))?;
            stem.run(columns, slice, fresh);
        }
        let (out, output) = network.run(out)?;
        *buffer = Some(out);
        Ok(output)
    }
}
