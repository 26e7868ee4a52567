//! `pixor inspect`: what an exported model contains.

use std::path::PathBuf;
use std::process::ExitCode;

use pixor_builder::{inspect, onnx_read};

#[derive(clap::Args)]
pub struct InspectArgs {
    /// An ONNX model written by `pixor export`.
    model: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Omit the per-layer table from the text report.
    #[arg(long)]
    summary_only: bool,
}

pub fn run(args: InspectArgs) -> anyhow::Result<ExitCode> {
    let (graph, config) = onnx_read::read(&args.model)?;
    let summary = inspect::summarize(&graph, &config);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.to_text(!args.summary_only));
    }
    Ok(ExitCode::SUCCESS)
}
