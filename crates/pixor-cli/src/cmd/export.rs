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
    /// Give every BatchNorm seeded non-trivial statistics, for verification bundles:
    /// fresh BatchNorms are the identity and would hide a wrong folding or input order.
    #[arg(long, value_name = "SEED", conflicts_with = "weights")]
    random_bn_stats: Option<u64>,
}

pub fn run(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let profile = Profile::load(&args.config)?;
    let mut net = Network::from_profile(&profile, args.seed)
        .with_context(|| format!("{}", args.config.display()))?;
    if let Some(w) = &args.weights {
        net.import_weights(w)?;
    }
    if let Some(seed) = args.random_bn_stats {
        net.graph.randomize_batch_norms(seed);
    }
    let unfolded = args.save_weights.as_ref().map(|_| net.graph.clone());
    let folded = if args.fold_bn {
        net.fold_batch_norms()?
    } else {
        0
    };
    net.write_onnx(&args.out)?;
    if let (Some(path), Some(graph)) = (&args.save_weights, &unfolded) {
        weights::export(graph, path)?;
    }
    let s = net.summary();
    eprintln!(
        "wrote {} ({}, input {:?}, {} parameters, {:.1} G MACs{})",
        args.out.display(),
        s.profile,
        s.input.1,
        s.parameters,
        s.macs as f64 / 1e9,
        if args.fold_bn {
            format!(", {folded} BatchNorms folded")
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}
