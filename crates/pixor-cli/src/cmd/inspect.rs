//! `pixor inspect`: what an exported model contains, and how this machine's runtime runs it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pixor_builder::{inspect, onnx_read, Stages};
use pixor_runtime::{DetectorOptions, Kernels};
use serde::Serialize;

use super::runtime_args::KernelArgs;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// An ONNX model written by `pixor export`; default: the built-in one (models/pixor-sim.onnx).
    model: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Omit the per-layer table from the text report.
    #[arg(long)]
    summary_only: bool,
    #[command(flatten)]
    kernels: KernelArgs,
}

/// How the runtime runs the model here (on tract, the graph optimized).
#[derive(Serialize)]
struct RuntimeReport {
    /// The kernel path it runs, resolved.
    kernels: &'static str,
    /// Every path this CPU runs, fastest first.
    available: Vec<&'static str>,
    sparse_stem_layers: usize,
    fused_convs: usize,
    fused_deconvs: usize,
}

impl RuntimeReport {
    fn line(&self) -> String {
        format!(
            "runtime here: {} kernels (this CPU runs {}); first {} convolution(s) sparse, \
             {} convolution unit(s) and {} transposed convolution(s) on the runtime's kernels\n",
            self.kernels,
            self.available.join(", "),
            self.sparse_stem_layers,
            self.fused_convs,
            self.fused_deconvs
        )
    }
}

#[derive(Serialize)]
struct Report<'a> {
    #[serde(flatten)]
    summary: &'a inspect::ModelSummary,
    /// The stages the graph holds (`pixor.stages`): `network`, or a self-contained
    /// export's `preprocess,network,decode` (the summary describes the network).
    stages: String,
    runtime: Runtime,
}

/// How the runtime runs the model, or why it cannot.
#[derive(Serialize)]
#[serde(untagged)]
enum Runtime {
    Loaded(RuntimeReport),
    Unavailable { error: String },
}

pub fn run(args: InspectArgs) -> anyhow::Result<ExitCode> {
    let (bytes, name) = match &args.model {
        Some(path) => (
            std::fs::read(path).map_err(|e| pixor_builder::BuildError::file(path, e))?,
            path.as_path(),
        ),
        None => (
            crate::default_model::BYTES.to_vec(),
            Path::new(crate::default_model::NAME),
        ),
    };
    let mut proto = onnx_read::decode(&bytes, name)?;
    let stages = Stages::from_metadata(
        proto
            .metadata_props
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str())),
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", name.display()))?;
    if !stages.is_network_only() {
        // A self-contained export: describe its network, as the runtime takes it out.
        let (_, network) = pixor_runtime::network_of(&bytes, &name.display().to_string())?;
        proto = onnx_read::decode(&network, name)?;
    }
    let (graph, config) = onnx_read::from_model_proto(&proto, name)?;
    let summary = inspect::summarize(&graph, &config);
    let options = DetectorOptions::default().with_kernels(args.kernels.kernels()?);
    // A model the runtime cannot load is still described; the report says why.
    let runtime = crate::default_model::load_detector(args.model.as_deref(), &options)
        .map(|detector| {
            let derived = detector.graph_summary();
            RuntimeReport {
                kernels: detector.kernels().name(),
                available: Kernels::available().iter().map(|k| k.name()).collect(),
                sparse_stem_layers: derived.sparse_stem_layers,
                fused_convs: derived.fused_convs,
                fused_deconvs: derived.fused_deconvs,
            }
        })
        .map_err(|e| e.to_string());
    if args.json {
        let runtime = match runtime {
            Ok(r) => Runtime::Loaded(r),
            Err(error) => Runtime::Unavailable { error },
        };
        let report = Report {
            summary: &summary,
            stages: stages.to_string(),
            runtime,
        };
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let runtime = match &runtime {
            Ok(r) => r.line(),
            Err(e) => format!("runtime here: cannot load it: {e}\n"),
        };
        let stages = if stages.is_network_only() {
            String::new()
        } else {
            format!("stages       {stages} (a self-contained export; the network above)\n")
        };
        print!("{}{stages}{runtime}", summary.to_text(!args.summary_only));
    }
    Ok(ExitCode::SUCCESS)
}
