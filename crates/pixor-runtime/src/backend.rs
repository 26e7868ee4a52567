//! Which runtime computes the network: tract always, onnxruntime with the `ort` feature.

use std::path::{Path, PathBuf};

use pixor_config::DetectorConfig;
use tract_onnx::pb;
use tract_onnx::prelude::Tensor;

use crate::network::{Network, NetworkOutput};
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
    Tract(Network),
    #[cfg(feature = "ort")]
    Onnxruntime(crate::onnxruntime::OrtNetwork),
}

impl Runner {
    pub(crate) fn new(
        backend: &Backend,
        model: (&pb::ModelProto, &[u8]),
        config: &DetectorConfig,
        threads: usize,
        path: &Path,
    ) -> Result<Self, RuntimeError> {
        match backend {
            Backend::Tract => Ok(Runner::Tract(Network::new(crate::model::tract_plan(model.0, config, path)?, threads))),
            #[cfg(feature = "ort")]
            Backend::Onnxruntime { library } => {
                let library = crate::onnxruntime::library_path(library.as_deref())?;
                let network = crate::onnxruntime::OrtNetwork::new(model.1, &config.input_shape, threads, &library).map_err(|e| match e {
                    RuntimeError::Network(reason) => RuntimeError::Model { path: path.display().to_string(), reason },
                    other => other,
                })?;
                Ok(Runner::Onnxruntime(network))
            }
            #[cfg(not(feature = "ort"))]
            Backend::Onnxruntime { .. } => {
                let _ = model;
                Err(RuntimeError::Options("this build has no onnxruntime backend (pixor-runtime's cargo feature `ort`)".into()))
            }
        }
    }

    /// Runs on `input`, handing it back for reuse.
    pub(crate) fn run(&mut self, input: Tensor) -> Result<(Tensor, NetworkOutput), RuntimeError> {
        match self {
            Runner::Tract(network) => network.run(input),
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(network) => {
                let output = network.run(crate::network::plain_f32(&input))?;
                Ok((input, output))
            }
        }
    }
}
