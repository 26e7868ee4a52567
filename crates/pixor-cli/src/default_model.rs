//! The default detector built into the binary: `models/pixor-sim.onnx`, trained on simulated
//! scenes (models/README.md), used when `pixor detect`, `inspect`, `verify` or `bench` is
//! given no model.
//!
//! Embedded rather than looked up beside the executable so that an installed `pixor` finds
//! cars with nothing else on disk; at about 3 MB it costs little. `assets/pixor-sim.onnx`
//! is a link to the repository's file, so that the packaged crate carries it too.

use std::path::Path;

use pixor_runtime::{Detector, DetectorOptions, RuntimeError};

/// How errors and reports name the built-in model.
pub const NAME: &str = "models/pixor-sim.onnx (built in)";

/// The model file's bytes.
pub const BYTES: &[u8] = include_bytes!("../assets/pixor-sim.onnx");

/// The model of a command's `--model PATH`, or the built-in one when it was left out.
pub fn load_detector(
    model: Option<&Path>,
    options: &DetectorOptions,
) -> Result<Detector, RuntimeError> {
    match model {
        Some(path) => Detector::load(path, options),
        None => Detector::from_bytes_named(BYTES, NAME, options),
    }
}

/// How reports name that model.
pub fn display_name(model: Option<&Path>) -> String {
    model.map_or_else(|| NAME.to_string(), |p| p.display().to_string())
}
