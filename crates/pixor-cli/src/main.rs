//! `pixor`: the thin command-line front of the toolchain; each subcommand parses its
//! arguments, validates them and calls the library crates.

mod cmd;
mod default_model;

mod error_line;

use clap::{Parser, Subcommand};

// Each frame allocates activations of tens of MB; glibc returns them to the kernel and
// maps them anew every time (about 18,000 page faults per tensor), mimalloc keeps them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "pixor",
    version,
    about = "PIXOR BEV LiDAR detector toolchain: export, inspect, detect"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build a network from an architecture profile and write it as ONNX.
    Export(cmd::export::ExportArgs),
    /// Describe an exported model: layers, shapes, parameters, cost, configuration.
    Inspect(cmd::inspect::InspectArgs),
    /// Detect cars in LiDAR sweeps with an exported model.
    Detect(cmd::detect::DetectArgs),
    /// Evaluate detections against KITTI labels: the paper's BEV AP by range and KITTI's official BEV AP.
    Eval(cmd::eval::EvalArgs),
    /// Check a model stage by stage: voxels against numpy, tract against onnxruntime.
    Verify(cmd::verify::VerifyArgs),
    /// Draw a sweep's bird's-eye view with detections and ground truth as a PNG.
    Render(cmd::render::RenderArgs),
    /// Simulate KITTI-format LiDAR scenes (HDL-64E sweeps, labels, calib) from a seed.
    Simulate(cmd::simulate::SimulateArgs),
    /// Time each stage (voxelize, network, decode+NMS) on tract and onnxruntime side by side.
    Bench(cmd::bench::BenchArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Export(args) => cmd::export::run(args),
        Command::Inspect(args) => cmd::inspect::run(args),
        Command::Detect(args) => cmd::detect::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Verify(args) => cmd::verify::run(args),
        Command::Render(args) => cmd::render::run(args),
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Bench(args) => cmd::bench::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // One line: the context chain joined, naming the file and the reason.
            eprintln!("pixor: error: {}", error_line::one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
