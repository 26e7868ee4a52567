//! The detector `pixor.Detector()` loads when given no model: `models/pixor-sim.onnx`, the
//! one built into the `pixor` binary (crates/pixor-cli/src/default_model.rs), under the
//! same name in errors and reports.
//!
//! Embedded so that an installed wheel detects cars with nothing else on disk; the bytes
//! are also what a pickled default detector carries. `assets/pixor-sim.onnx` is a link to
//! the repository's file, so that a packaged crate carries it too.

/// How errors and reports name the built-in model (the binary's name for it).
pub const NAME: &str = "models/pixor-sim.onnx (built in)";

/// The model file's bytes.
pub const BYTES: &[u8] = include_bytes!("../assets/pixor-sim.onnx");
