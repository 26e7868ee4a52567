//! Exports a profile with trained weights from a safetensors file (PyTorch state-dict
//! names), as `pixor export --weights` does, and reports what it wrote.
//!
//! ```text
//! cargo run -p pixor-builder --example export -- \
//!     tests/golden/pixor-ph-torch.toml tests/golden/pixor-ph-torch.safetensors out/ph.onnx
//! ```
//!
//! A weights file that does not fit the profile is refused, every mismatched tensor
//! named with both shapes, and nothing is written.

use std::path::Path;
use std::process::ExitCode;

use pixor_builder::{Network, Profile};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [profile, weights, out] = args.as_slice() else {
        eprintln!("usage: export PROFILE.toml WEIGHTS.safetensors OUT.onnx");
        return ExitCode::from(2);
    };
    match run(Path::new(profile), Path::new(weights), Path::new(out)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("export: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(profile: &Path, weights: &Path, out: &Path) -> Result<(), pixor_builder::BuildError> {
    let profile = Profile::load(profile)?;
    // Seeded initialization first (the seed only matters for tensors the file lacks,
    // and it lacks none: a missing tensor is refused), then the file's tensors.
    let mut network = Network::from_profile(&profile, 0)?;
    network.import_weights(weights)?;
    // A temporary file renamed into place: never a half-written model.
    network.write_onnx(out)?;
    let summary = network.summary();
    println!(
        "{}: profile {}, {} trainable parameters, input {:?}, {:.2} G multiply-accumulates",
        out.display(),
        summary.profile,
        summary.parameters,
        summary.input.1,
        summary.macs as f64 / 1e9
    );
    Ok(())
}
