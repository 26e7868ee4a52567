//! The deploy half of the PIXOR toolchain: what a program embeds to detect cars.
//!
//! A [`Detector`] loads an ONNX model written by `pixor export` and reads everything
//! else it needs from the model's `pixor.config` metadata ([`model`]). Per frame it
//! voxelizes the sweep ([`voxelize`]), runs the network with tract at a concrete input
//! shape ([`network`]), reads boxes off the cells that score above the threshold
//! ([`decode`]) and keeps the best by exact oriented-box NMS (`pixor_geometry`). On the
//! tract path the first convolutions run sparse ([`sparse_stem`]), reading the
//! voxelizer's occupied columns instead of a dense input tensor, and the other
//! convolution units and the FPN's transposed convolutions on the runtime's own kernels
//! (AVX-512 direct convolutions where the CPU has them), all derived from the graph at
//! load time: the ONNX file stays the standard network.
//!
//! The network can run on onnxruntime instead ([`backend`]), with the `ort` cargo
//! feature: onnxruntime's shared library is loaded at run time, for cross-runtime
//! verification. Without the feature the crate is pure Rust.
//!
//! This crate knows nothing of the builder: a deployment ships the runtime and a
//! `.onnx` file, nothing else.

pub mod backends;
pub mod detector;
pub mod environment;
pub mod graph;
mod kernels;
pub mod pipeline;

#[cfg(feature = "ort")]
pub use backends::onnxruntime;
pub use backends::tract as network;
pub use graph::{model, sparse_stem};
pub use pipeline::{decode, encode, voxelize};

pub use backends::tract::NetworkOutput;
pub use backends::Backend;
pub use detector::{Detection, Detector, DetectorOptions, FrameResult, StageTimings};
pub use pixor_config::DetectorConfig;

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("{path}: {reason}")]
    Model { path: String, reason: String },
    #[error(transparent)]
    Voxelize(#[from] voxelize::VoxelizeError),
    #[error(transparent)]
    Environment(#[from] environment::EnvironmentError),
    #[error("network: {0}")]
    Network(String),
    #[error("{0}")]
    Options(String),
}
