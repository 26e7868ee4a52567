//! `pixor export`: profile (+ weights) → ONNX with the detector configuration.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use pixor_builder::{onnx_read, weights, Network, Profile, Stages};

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("stages").multiple(true)))]
pub struct ExportArgs {
    /// Architecture profile (a TOML file in models/).
    #[arg(long, required_unless_present = "from_model")]
    config: Option<PathBuf>,
    /// A plain export (e.g. models/pixor-sim.onnx) to add --with-preprocess and/or
    /// --with-decode to, its weights and metadata kept as they are.
    #[arg(
        long,
        value_name = "ONNX",
        conflicts_with_all = ["config", "weights", "seed", "fold_bn", "save_weights", "random_bn_stats"],
        requires = "stages"
    )]
    from_model: Option<PathBuf>,
    /// Where to write the ONNX model.
    #[arg(long)]
    out: PathBuf,
    /// Trained weights (safetensors, PyTorch state-dict names); seeded random otherwise.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Seed of the random initialization [default: 0].
    #[arg(long)]
    seed: Option<u64>,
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
    /// Put the voxelizer inside the graph: input `points` (N, 4) float32, bit for bit the
    /// runtime's BEV tensor (see README, "Self-contained models").
    #[arg(long, group = "stages")]
    with_preprocess: bool,
    /// Put the decoder inside the graph: outputs `scores` (K) and `boxes` (K, 5: x, y,
    /// yaw, w, l), the K = pre_nms_top_k best cells; oriented NMS stays outside.
    #[arg(long, group = "stages")]
    with_decode: bool,
}

/// `--from-model`: the plain export at `path` with `stages` added, written to `out`.
fn add_stages_to(path: &Path, stages: Stages, out: &Path) -> anyhow::Result<ExitCode> {
    use prost::Message;
    let bytes = std::fs::read(path).with_context(|| path.display().to_string())?;
    let mut model = onnx_read::decode(&bytes, path)?;
    let config = onnx_read::read_config(&model, path)?;
    pixor_builder::stages::add_stages(&mut model, &config, stages)
        .map_err(|reason| anyhow::anyhow!("{}: {reason}", path.display()))?;
    pixor_builder::write_atomically(out, &model.encode_to_vec())?;
    eprintln!(
        "wrote {} ({}, stages {stages})",
        out.display(),
        config.profile
    );
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let stages = Stages {
        preprocess: args.with_preprocess,
        decode: args.with_decode,
    };
    if let Some(path) = &args.from_model {
        return add_stages_to(path, stages, &args.out);
    }
    let config_path = args.config.as_deref().expect("clap requires --config here");
    let profile = Profile::load(config_path)?;
    let mut net = Network::from_profile(&profile, args.seed.unwrap_or(0))
        .with_context(|| format!("{}", config_path.display()))?;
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
    net.write_onnx_with(&args.out, stages)?;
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
    if !stages.is_network_only() {
        eprintln!("stages {stages}");
    }
    Ok(ExitCode::SUCCESS)
}
