//! `pixor simulate`: KITTI-format scenes from the simulated HDL-64E (pixor-sim), frame by
//! frame in parallel, every file written atomically.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use rayon::prelude::*;
use serde_json::json;

/// Recorded in DIR so that `--resume` only continues a data set of the same seed.
const MANIFEST: &str = "simulation.json";
const IMAGE_SIZES: &str = "image_2_sizes.csv";
const GENERATOR: &str = concat!("pixor-sim ", env!("CARGO_PKG_VERSION"));

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Folder for `velodyne/`, `label_2/`, `calib/`, `image_2_sizes.csv` and `simulation.json`.
    #[arg(long)]
    out: PathBuf,
    /// Frames to make, named 000000, 000001, ...
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    frames: u64,
    /// Data set seed: frame k of seed S is always the same scene and sweep.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (frames and beams in parallel); the output does not depend on it.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
    /// Write into a non-empty --out, replacing frames that exist.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Continue an interrupted run of the same seed: frames whose files all exist are kept.
    #[arg(long)]
    resume: bool,
}

fn frame_paths(out: &Path, name: &str) -> [PathBuf; 3] {
    [
        out.join("velodyne").join(format!("{name}.bin")),
        out.join("calib").join(format!("{name}.txt")),
        out.join("label_2").join(format!("{name}.txt")),
    ]
}

fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    pixor_builder::write_atomically(path, bytes).with_context(|| "writing a simulated frame")
}

/// Refuses a non-empty folder unless told what to do with it; with `--resume`, checks
/// that it holds the same seed.
fn check_out_dir(args: &SimulateArgs) -> anyhow::Result<()> {
    let out = &args.out;
    let non_empty = match std::fs::read_dir(out) {
        Ok(mut entries) => entries.next().is_some(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => bail!("{}: reading the output folder: {e}", out.display()),
    };
    if args.resume {
        let path = out.join(MANIFEST);
        let Ok(text) = std::fs::read_to_string(&path) else {
            if non_empty {
                bail!(
                    "{}: --resume needs the {MANIFEST} of an earlier run",
                    path.display()
                );
            }
            return Ok(());
        };
        let manifest: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        let (seed, generator) = (manifest["seed"].as_u64(), manifest["generator"].as_str());
        if seed != Some(args.seed) || generator != Some(GENERATOR) {
            bail!(
                "{}: made with seed {:?} by {:?}, not seed {} by {GENERATOR}; resuming would mix data sets",
                path.display(),
                seed,
                generator,
                args.seed
            );
        }
    } else if non_empty && !args.force {
        bail!(
            "{}: not empty; pass --force to overwrite its frames or --resume to continue",
            out.display()
        );
    }
    Ok(())
}

/// Points and labelled cars of one written frame, `None` when it was kept from before.
type FrameReport = Option<(usize, usize)>;

fn simulate_one(args: &SimulateArgs, frame: u64) -> anyhow::Result<FrameReport> {
    let name = format!("{frame:06}");
    let paths = frame_paths(&args.out, &name);
    if args.resume && paths.iter().all(|p| p.is_file()) {
        return Ok(None);
    }
    let simulated = pixor_sim::simulate_frame(args.seed, frame);
    let files = simulated.files();
    write(&paths[0], &files.velodyne)?;
    write(&paths[1], files.calib.as_bytes())?;
    write(&paths[2], files.label.as_bytes())?;
    let cars = simulated
        .labels
        .iter()
        .filter(|(_, l)| l.kind == "Car")
        .count();
    Ok(Some((simulated.sweep.points.len(), cars)))
}

pub fn run(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    check_out_dir(&args)?;
    for sub in ["velodyne", "calib", "label_2"] {
        let dir = args.out.join(sub);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: creating the folder", dir.display()))?;
    }
    let manifest = json!({ "generator": GENERATOR, "seed": args.seed, "frames": args.frames });
    write(
        &args.out.join(MANIFEST),
        format!("{manifest:#}\n").as_bytes(),
    )?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(usize::from(args.threads))
        .build()
        .context("starting the worker threads")?;
    let progress = if args.frames > 1 && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(args.frames)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let started = Instant::now();
    let results: Vec<anyhow::Result<FrameReport>> = pool.install(|| {
        (0..args.frames)
            .into_par_iter()
            .map(|frame| {
                let result =
                    simulate_one(&args, frame).with_context(|| format!("frame {frame:06}"));
                progress.inc(1);
                result
            })
            .collect()
    });
    progress.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let names: Vec<String> = (0..args.frames).map(|f| format!("{f:06}")).collect();
    write(
        &args.out.join(IMAGE_SIZES),
        pixor_sim::kitti_files::image_sizes_csv(&names).as_bytes(),
    )?;

    let (mut written, mut kept, mut points, mut cars, mut failed) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    for result in results {
        match result {
            Ok(Some((n, c))) => (written, points, cars) = (written + 1, points + n, cars + c),
            Ok(None) => kept += 1,
            Err(e) => {
                eprintln!("pixor: error: {e:#}");
                failed += 1;
            }
        }
    }
    let per_sweep = points.checked_div(written).unwrap_or(0);
    println!(
        "simulated {written} frames ({kept} kept from before) into {} in {seconds:.1} s ({:.2} frames/s, \
         {per_sweep} points per sweep, {cars} labelled cars)",
        args.out.display(),
        written as f64 / seconds.max(1e-9),
    );
    if failed > 0 {
        eprintln!("pixor: error: {failed} of {} frames failed", args.frames);
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}
