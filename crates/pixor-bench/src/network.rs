//! Network: tract against onnxruntime on the same model and input, at several thread counts.
//!
//! onnxruntime allows one environment per process, so each thread count is measured in
//! a child process (this program again, with `--one-count`), which reports one JSON row.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context};
use pixor_runtime::{Backend, Detector, DetectorOptions, Kernels};

use crate::frames::one_frame;
use crate::stats::{fmt_ms, verdict, Summary};

#[derive(clap::Args)]
pub struct NetworkArgs {
    /// Exported model (e.g. the paper profile).
    #[arg(long)]
    model: PathBuf,
    /// The input frame; default: the first sweep in the shared KITTI velodyne/ folder.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Thread counts to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Timed runs per backend and thread count.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Untimed runs first, per backend and thread count.
    #[arg(long, default_value_t = 1)]
    warmup: usize,
    /// onnxruntime shared library; default: $ORT_DYLIB_PATH or the venv's wheel.
    #[arg(long)]
    ort_lib: Option<PathBuf>,
    /// The runtime's kernel path on the tract side: auto, avx512, avx2, neon or portable
    /// (onnxruntime picks its own from the CPU and cannot be capped).
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<Kernels>())]
    kernels: Kernels,
    /// Measure the single thread count given and print its row as JSON (the child's mode).
    #[arg(long, hide = true)]
    one_count: bool,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Row {
    threads: usize,
    /// The tract side's kernel path, resolved.
    kernels: String,
    frame: String,
    tract: Summary,
    ort: Summary,
    /// Largest absolute difference of the two backends' output maps.
    max_diff: f32,
}

fn load(args: &NetworkArgs, threads: usize, backend: Backend) -> anyhow::Result<Detector> {
    let name = backend.name();
    let options = DetectorOptions::default()
        .with_threads(threads)
        .with_backend(backend)
        .with_kernels(args.kernels);
    Detector::load(&args.model, &options)
        .with_context(|| format!("loading {} on {name}", args.model.display()))
}

/// Both backends at one thread count, runs alternating so that a burst of load on the
/// machine hits both alike.
fn measure(args: &NetworkArgs, threads: usize, library: PathBuf) -> anyhow::Result<Row> {
    let frame = one_frame(args.frame.as_deref())?;
    let mut tract = load(args, threads, Backend::Tract)?;
    let mut ort = load(
        args,
        threads,
        Backend::Onnxruntime {
            library: Some(library),
        },
    )?;
    let (mut tract_times, mut ort_times): (Vec<Duration>, Vec<Duration>) = (Vec::new(), Vec::new());
    let mut max_diff = 0.0f32;
    for pass in 0..args.warmup + args.runs {
        let (t, tract_maps) = tract.detect_with_maps(&frame.points).context("tract")?;
        let (o, ort_maps) = ort.detect_with_maps(&frame.points).context("onnxruntime")?;
        if pass >= args.warmup {
            tract_times.push(t.timings.network);
            ort_times.push(o.timings.network);
        }
        for (a, b) in [
            (tract_maps.cls(), ort_maps.cls()),
            (tract_maps.reg(), ort_maps.reg()),
        ] {
            max_diff = a
                .iter()
                .zip(b)
                .fold(max_diff, |m, (x, y)| m.max((x - y).abs()));
        }
    }
    Ok(Row {
        threads,
        kernels: tract.kernels().name().to_string(),
        frame: frame.name,
        tract: Summary::of_durations(&tract_times).context("no tract timings")?,
        ort: Summary::of_durations(&ort_times).context("no onnxruntime timings")?,
        max_diff,
    })
}

/// This program again, measuring one thread count.
fn measure_in_child(
    args: &NetworkArgs,
    threads: usize,
    library: &std::path::Path,
) -> anyhow::Result<Row> {
    let exe = std::env::current_exe().context("finding this program to run it per thread count")?;
    let mut command = Command::new(exe);
    command
        .arg("network")
        .arg("--model")
        .arg(&args.model)
        .arg("--threads")
        .arg(threads.to_string());
    command
        .arg("--runs")
        .arg(args.runs.to_string())
        .arg("--warmup")
        .arg(args.warmup.to_string());
    command.arg("--kernels").arg(args.kernels.name());
    command.arg("--ort-lib").arg(library).arg("--one-count");
    if let Some(frame) = &args.frame {
        command.arg("--frame").arg(frame);
    }
    let out = command
        .output()
        .context("running the network benchmark's child")?;
    if !out.status.success() {
        bail!(
            "{threads} thread(s): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    serde_json::from_slice(&out.stdout).context("the child's row is not the expected JSON")
}

pub fn run(args: NetworkArgs) -> anyhow::Result<()> {
    if args.runs == 0 || args.threads.is_empty() || args.threads.contains(&0) {
        bail!("--runs must be at least 1 and every --threads count at least 1");
    }
    let library = match &args.ort_lib {
        Some(p) => p.clone(),
        None => pixor_testkit::ort_library()
            .context("onnxruntime's library: pass --ort-lib or set ORT_DYLIB_PATH")?,
    };
    if args.one_count {
        let [threads] = args.threads[..] else {
            bail!("--one-count takes exactly one thread count")
        };
        println!(
            "{}",
            serde_json::to_string(&measure(&args, threads, library)?)?
        );
        return Ok(());
    }
    let rows = args
        .threads
        .iter()
        .map(|&t| measure_in_child(&args, t, &library))
        .collect::<anyhow::Result<Vec<_>>>()?;

    println!(
        "network: {} on frame {} ({} timed runs after {} warm-up, backends alternating, one process per thread count; tract side on the {} kernels)",
        args.model.display(),
        rows[0].frame,
        args.runs,
        args.warmup,
        rows[0].kernels
    );
    println!("medians in ms [min–max]");
    println!(
        "{:>7} {:>26} {:>26} {:>10} {:>14}",
        "threads", "tract", "onnxruntime", "tract/ort", "max |Δ| maps"
    );
    let cell = |s: &Summary| {
        format!(
            "{} [{}–{}]",
            fmt_ms(s.median_ms),
            fmt_ms(s.min_ms),
            fmt_ms(s.max_ms)
        )
    };
    for row in &rows {
        println!(
            "{:>7} {:>26} {:>26} {:>9.2}× {:>14.2e}",
            row.threads,
            cell(&row.tract),
            cell(&row.ort),
            row.tract.median_ms / row.ort.median_ms,
            row.max_diff
        );
    }
    for row in &rows {
        let r = row.tract.median_ms / row.ort.median_ms;
        println!(
            "goal tract at most 0.9× onnxruntime's time at {} thread(s): {} ({r:.2}×)",
            row.threads,
            verdict(r <= 0.9)
        );
    }
    Ok(())
}
