//! The deploy half of the PIXOR toolchain: what a program embeds to detect cars.
//!
//! A [`Detector`] loads an ONNX model written by `pixor export` and reads everything
//! else it needs from the model's `pixor.config` metadata ([`DetectorConfig`]). Per
//! frame it voxelizes the sweep ([`Voxelizer`]), runs the network, reads boxes off the
//! cells that score above the threshold ([`Decoder`]) and keeps the best by exact
//! oriented-box NMS (`pixor_geometry`):
//!
//! ```
//! use pixor_runtime::{Detector, DetectorOptions};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/golden/pixor-tiny.onnx");
//! // The repository's tiny test model; `pixor export` writes real ones.
//! let mut detector = Detector::load(model, &DetectorOptions::default().with_threads(2))?;
//! // Points are [x, y, z, reflectance] in the LiDAR frame, as a KITTI .bin holds them.
//! let points = vec![[4.0, 0.5, -1.0, 0.3], [4.1, 0.6, -0.5, 0.2], [30.0, 2.0, 0.0, 0.9]];
//! let frame = detector.detect(&points)?;
//! for car in &frame.detections {
//!     println!("car at ({:.2}, {:.2}) m, yaw {:.3}, score {:.2}", car.x, car.y, car.yaw, car.score);
//! }
//! assert_eq!(frame.voxel_stats.points, 3);
//! assert_eq!(frame.voxel_stats.outside_grid, 1, "x = 30 m is beyond the tiny model's ROI");
//! # Ok(())
//! # }
//! ```
//!
//! `examples/` holds whole programs: a sweep from a file, a model from `pixor export`.
//!
//! # Backends, kernels and the graph
//!
//! The network runs on tract (pure Rust, the default) or, with the `ort` cargo feature,
//! on onnxruntime loaded at run time from a shared library ([`Backend`]). On tract the
//! runtime derives faster computations from the graph at load time
//! ([`GraphMode::Optimized`]): the first convolutions run sparsely on the occupied cells
//! only, the convolution units and the FPN's transposed convolutions on the runtime's
//! own kernels. [`Kernels`] chooses their instruction set (the best the CPU has, or one
//! forced); the ONNX file itself stays the standard network, and
//! [`GraphMode::AsExported`] runs it as it is. Every choice is an option
//! ([`DetectorOptions`]): the runtime reads no environment variable, except
//! onnxruntime's library path ([`ORT_LIBRARY_VARIABLE`]) behind the `ort` feature.
//!
//! # Threads
//!
//! A detector runs every stage on one rayon pool: `threads` workers of its own
//! ([`Threads::Count`]) or the caller's pool ([`Threads::Pool`]).
//!
//! # Errors
//!
//! Every failure is a [`RuntimeError`], whose variants carry typed errors with the facts
//! as fields ([`ModelError`], [`OptionsError`], [`VoxelizeError`], [`NetworkError`],
//! [`DecodeError`]) and print as one line naming the model, option or map involved.
//!
//! This crate knows nothing of the builder: a deployment ships the runtime and a
//! `.onnx` file, nothing else.

#![deny(missing_docs)]

mod backends;
mod detector;
mod error;
mod graph;
mod kernels;
mod options;
mod pipeline;
mod profile;

pub use backends::{Backend, NetworkOutput, ORT_LIBRARY_VARIABLE};
pub use detector::{Detection, Detector, FrameResult, GraphSummary, StageTimings};
pub use error::{
    one_line, DecodeError, ModelError, ModelErrorKind, NetworkError, OptionsError, RuntimeError,
};
pub use options::{DetectorOptions, GraphMode, Kernels, Threads, UnknownKernels};
pub use pipeline::decode::{Candidate, Decoder};
pub use pipeline::encode::{EncodeError, Encoder};
pub use pipeline::voxelize::{
    BevTensor, OccupiedColumn, VoxelColumns, VoxelStats, VoxelizeError, Voxelizer,
};
pub use pixor_config::DetectorConfig;
pub use pixor_geometry::BevBox;
pub use profile::{NetworkProfile, NodeTimes};

/// Reads a model's `pixor.config` and checks the graph's declared input and outputs
/// against it, without building a network: what a program needs to prepare inputs for
/// a model (or refuse it) before loading it. `name` names the model in errors.
pub fn read_model_config(bytes: &[u8], name: &str) -> Result<DetectorConfig, ModelError> {
    graph::model::check_bytes(bytes)
        .map(|m| m.config)
        .map_err(|kind| ModelError::new(name, kind))
}

/// The network alone of any export, checked as [`read_model_config`] checks it: the
/// stages a self-contained export held besides the network (`pixor export
/// --with-preprocess`, `--with-decode`), and the network's ONNX bytes (`bytes` themselves
/// for a plain export). What another runtime is given to run the network stage alone.
pub fn network_of<'a>(
    bytes: &'a [u8],
    name: &str,
) -> Result<(pixor_config::Stages, std::borrow::Cow<'a, [u8]>), ModelError> {
    let checked = graph::model::check_bytes(bytes).map_err(|kind| ModelError::new(name, kind))?;
    let network = match checked.network_bytes {
        Some(b) => std::borrow::Cow::Owned(b),
        None => std::borrow::Cow::Borrowed(bytes),
    };
    Ok((checked.stages, network))
}
