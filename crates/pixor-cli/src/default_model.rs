//! The default detector built into the binary: `models/pixor-sim.onnx`, trained on simulated
//! scenes (models/README.md), used when `pixor detect` is given no `--model`.
//!
//! Embedded rather than looked up beside the executable so that an installed `pixor` finds
//! cars with nothing else on disk; at about 3 MB it costs little.

/// How errors and reports name the built-in model.
pub const NAME: &str = "models/pixor-sim.onnx (built in)";

pub const BYTES: &[u8] = include_bytes!("../../../models/pixor-sim.onnx");
