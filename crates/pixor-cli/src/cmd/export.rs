//! `pixor export`: profile (+ weights) → ONNX with the detector configuration.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use pixor_builder::{weights, Network, Profile};

#[derive(clap::Args)]
pub struct ExportArgs {
    /// Architecture profile (a TOML file in models/).
    #[arg(long)]
    config: PathBuf,
    /// Where to write the ONNX model.
    #[arg(long)]
    out: PathBuf,
    /// Trained weights (safetensors, PyTorch state-dict names); seeded random otherwise.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Seed of the random initialization.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fold each BatchNorm into the convolution before it.
    #[arg(long)]
    fold_bn: bool,
    /// Also write the network's weights (before folding) as safetensors.
    #[arg(long)]
    save_weights: Option<PathBuf>,
}

pub fn run(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let profile = Profile::load(&args.config)?;
    let mut net = Network::from_profile(&profile, args.seed).with_context(|| format!("{}", args.config.display()))?;
    if let Some(w) = &args.weights {
        net.import_weights(w)?;
    }
    if let Some(path) = &args.save_weights {
        weights::export(&net.graph, path)?;
    }
    let folded = if args.fold_bn { net.fold_batch_norms()? } else { 0 };
    net.write_onnx(&args.out)?;
    let s = net.summary();
    eprintln!(
        "wrote {} ({}, input {:?}, {} parameters, {:.1} G MACs{})",
        args.out.display(),
        s.profile,
        s.input.1,
        s.parameters,
        s.macs as f64 / 1e9,
        if args.fold_bn { format!(", {folded} BatchNorms folded") } else { String::new() }
    );
    Ok(ExitCode::SUCCESS)
}
