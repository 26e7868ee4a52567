//! `pixor inspect`: what an exported model contains.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pixor_builder::{inspect, onnx_read};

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
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.to_text(!args.summary_only));
    }
    Ok(ExitCode::SUCCESS)
}
