//! `pixor-bench`: side-by-side benchmarks of the PIXOR runtime against the strongest
//! reference available on the same machine, each printing the ratio measured in one run.
//!
//! * `voxelize`: the Rust voxelizer (reused buffer, as a `Detector` runs it) against the
//!   numpy reference `tools/voxelize_reference.py`, timed in-process by
//!   `tools/bench_reference.py`, and against merely zeroing a tensor of the input's size.
//! * `nms`: `pixor_geometry::nms` against the shapely greedy NMS of
//!   `tools/nms_reference.py` on a real frame's top-k candidates and on dense clusters.
//! * `network`: tract against onnxruntime on the same model and input, per thread count.
//! * `memory`: the peak resident set of the release `pixor detect`, from `wait4`.
//!
//! Each comparison checks that both sides computed the same thing (voxel statistics,
//! kept indices, output maps) before it reports a ratio. Results go to BENCHMARKS.md.

mod frames;
mod memory;
mod network;
mod nms;
mod profile;
mod reference;
mod stats;
mod voxelize;

use clap::{Parser, Subcommand};

// The allocator the `pixor` binary ships with, so that tract is measured as users run
// it: under glibc every fresh activation of tens of MB is mapped anew each frame.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "pixor-bench",
    about = "Side-by-side benchmarks of the PIXOR runtime against its references"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Voxelizer against numpy and against zeroing the tensor.
    Voxelize(voxelize::VoxelizeArgs),
    /// Greedy NMS against shapely.
    Nms(nms::NmsArgs),
    /// tract against onnxruntime, per thread count.
    Network(network::NetworkArgs),
    /// Peak resident memory of `pixor detect`.
    Memory(memory::MemoryArgs),
    /// Where tract's time goes, node by node (plain graph).
    Profile(profile::ProfileArgs),
}

fn main() -> std::process::ExitCode {
    let result = match Cli::parse().command {
        Command::Voxelize(args) => voxelize::run(args),
        Command::Nms(args) => nms::run(args),
        Command::Network(args) => network::run(args),
        Command::Memory(args) => memory::run(args),
        Command::Profile(args) => profile::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pixor-bench: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
