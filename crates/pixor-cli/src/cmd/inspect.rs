//! `pixor inspect`: what an exported model contains, and how this machine's runtime runs it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pixor_builder::{inspect, onnx_read};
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
    let (graph, config) = match &args.model {
        Some(path) => onnx_read::read(path)?,
        None => {
            let name = Path::new(crate::default_model::NAME);
            onnx_read::from_model_proto(
                &onnx_read::decode(crate::default_model::BYTES, name)?,
                name,
            )?
        }
    };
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
            runtime,
        };
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let runtime = match &runtime {
            Ok(r) => r.line(),
            Err(e) => format!("runtime here: cannot load it: {e}\n"),
        };
        print!("{}{runtime}", summary.to_text(!args.summary_only));
    }
    Ok(ExitCode::SUCCESS)
}
