//! Voxelizer: the Rust `Voxelizer` (reused buffer) against numpy and against zeroing the tensor.

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use pixor_runtime::{Kernels, VoxelStats, Voxelizer};

use crate::frames::{frame_paths, model_config, read_frames};
use crate::reference::{self, NumpySetting, ReferenceItem, ReferenceVoxelStats};
use crate::stats::{fmt_ms, ratio, verdict, Summary};

#[derive(clap::Args)]
pub struct VoxelizeArgs {
    /// Exported model whose grid and channel layout to voxelize into (e.g. the paper profile's).
    #[arg(long)]
    model: PathBuf,
    /// Velodyne `.bin` files; default: every sweep in the shared KITTI velodyne/ folder.
    frames: Vec<PathBuf>,
    /// Timed passes of the Rust voxelizer (and of zeroing) over the frames.
    #[arg(long, default_value_t = 20)]
    runs: usize,
    /// Timed calls of the numpy reference per frame and setting (its default, and without
    /// huge pages), each in its own interpreter after one untimed call, alternating with
    /// blocks of the Rust passes. The faster setting is the reference.
    #[arg(long, default_value_t = 3)]
    reference_runs: usize,
    /// Untimed passes of the Rust side first.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Threads of the Rust voxelizer (its own rayon pool); default: one per core. numpy uses one.
    #[arg(long)]
    threads: Option<usize>,
    /// Python interpreter with numpy; default: the workspace .venv.
    #[arg(long)]
    python: Option<PathBuf>,
    /// The classification's kernel path: auto, avx512, avx2, neon or portable.
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<Kernels>())]
    kernels: Kernels,
}

struct FrameTimes {
    rust: Vec<Duration>,
    columns: Vec<Duration>,
    zero: Vec<Duration>,
    stats: VoxelStats,
}

pub fn run(args: VoxelizeArgs) -> anyhow::Result<()> {
    if args.runs == 0 || args.reference_runs == 0 {
        bail!("--runs and --reference-runs must be at least 1");
    }
    // The Rust passes run inside a pool of their own, as a Detector runs each frame:
    // called from outside a pool, every parallel loop would first hand itself over to one.
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the voxelizer's threads")?;
    let config = model_config(&args.model)?;
    let frames = read_frames(&frame_paths(&args.frames)?)?;
    let mut voxelizer = Voxelizer::new(&config, args.kernels)?;
    let mut bev = voxelizer.tensor()?;
    let mut times: Vec<FrameTimes> = frames
        .iter()
        .map(|_| FrameTimes {
            rust: Vec::new(),
            columns: Vec::new(),
            zero: Vec::new(),
            stats: VoxelStats::default(),
        })
        .collect();
    let config_file = tempfile::NamedTempFile::new().context("creating a temporary config file")?;
    std::fs::write(config_file.path(), config.to_json())
        .with_context(|| config_file.path().display().to_string())?;
    let mut py_args: Vec<OsString> = vec![
        "--config".into(),
        config_file.path().into(),
        "--warmup".into(),
        "1".into(),
        "--repeats".into(),
        "1".into(),
    ];
    py_args.extend(frames.iter().map(|f| f.path.clone().into_os_string()));
    let python = reference::python(args.python.as_deref())?;
    // numpy's speed here depends on whether it asks for huge pages (its default): the
    // reference is whichever setting is faster in this run, the other is printed beside it.
    let settings = [NumpySetting::DEFAULT, NumpySetting::NO_HUGE_PAGES];
    let mut numpy_by_setting: Vec<Vec<ReferenceItem>> =
        settings.iter().map(|_| Vec::new()).collect();
    let mut scratch = vec![1.0f32; voxelizer.tensor_len()];
    // Blocks of Rust passes alternate with numpy calls, so that a change of load on the
    // machine during the run reaches both sides.
    for block in 0..args.reference_runs {
        let passes =
            args.runs * (block + 1) / args.reference_runs - args.runs * block / args.reference_runs;
        let warmup = if block == 0 { args.warmup } else { 0 };
        // Frames in turn, as a Detector sees them: each call clears the previous frame's cells.
        for pass in 0..warmup + passes {
            for (frame, t) in frames.iter().zip(&mut times) {
                let (stats, rust) = pool.install(|| {
                    let start = Instant::now();
                    let stats = voxelizer.voxelize(&frame.points, &mut bev);
                    (stats, start.elapsed())
                });
                t.stats = stats.with_context(|| frame.path.display().to_string())?;
                std::hint::black_box(bev.as_slice());
                if pass >= warmup {
                    t.rust.push(rust);
                }
            }
        }
        // The columns alone, as a Detector whose network starts with the sparse stem runs it.
        for pass in 0..warmup + passes {
            for (frame, t) in frames.iter().zip(&mut times) {
                let (stats, columns) = pool.install(|| {
                    let start = Instant::now();
                    let stats = voxelizer.voxelize_columns(&frame.points);
                    (stats, start.elapsed())
                });
                let stats = stats.with_context(|| frame.path.display().to_string())?;
                std::hint::black_box(voxelizer.columns().len());
                if stats != t.stats {
                    bail!(
                        "frame {}: the columns-only pass counted {stats:?}, the dense one {:?}",
                        frame.name,
                        t.stats
                    );
                }
                if pass >= warmup {
                    t.columns.push(columns);
                }
            }
        }
        // Zeroing a buffer of the same size: the floor of a voxelizer that starts from a clean tensor.
        for pass in 0..warmup + passes {
            for t in &mut times {
                let start = Instant::now();
                scratch.fill(0.0);
                std::hint::black_box(&mut scratch);
                if pass >= warmup {
                    t.zero.push(start.elapsed());
                }
            }
        }
        for (setting, numpy) in settings.iter().zip(&mut numpy_by_setting) {
            let answer = reference::run_with(&python, "voxelize", &py_args, setting)?;
            if answer.len() != frames.len() {
                bail!(
                    "the numpy reference ({}) timed {} frames, not {}",
                    setting.name,
                    answer.len(),
                    frames.len()
                );
            }
            if numpy.is_empty() {
                *numpy = answer;
            } else {
                for (all, one) in numpy.iter_mut().zip(answer) {
                    all.seconds.extend(one.seconds);
                }
            }
        }
    }
    drop(scratch);

    let mut medians = Vec::new();
    for numpy in &numpy_by_setting {
        let calls: Vec<f64> = numpy.iter().flat_map(|item| item.ms()).collect();
        medians.push(
            Summary::of_ms(&calls)
                .context("no numpy timings")?
                .median_ms,
        );
    }
    let fastest = (0..settings.len())
        .min_by(|&a, &b| medians[a].total_cmp(&medians[b]))
        .unwrap_or(0);
    // Both settings answered for the same frames and voxelized them alike.
    for (setting, numpy) in settings.iter().zip(&numpy_by_setting) {
        for (frame, (t, reference)) in frames.iter().zip(times.iter().zip(numpy)) {
            if reference.name != frame.name {
                bail!(
                    "the numpy reference ({}) answered for frame {} where {} was expected",
                    setting.name,
                    reference.name,
                    frame.name
                );
            }
            check_stats(&frame.name, &t.stats, reference.stats.as_ref())
                .with_context(|| setting.name)?;
        }
    }
    let numpy = std::mem::take(&mut numpy_by_setting[fastest]);
    let shape = voxelizer.shape();
    println!(
        "voxelizer: {} grid {}×{}×{} ({:.1} M floats), {} frame(s); Rust {} thread(s), {} classification, reused buffer, {} passes; numpy 1 thread, {} calls a frame in each of two settings, alternating with the Rust passes",
        args.model.display(),
        shape[1],
        shape[2],
        shape[3],
        voxelizer.tensor_len() as f64 / 1e6,
        frames.len(),
        threads,
        voxelizer.kernels(),
        args.runs,
        args.reference_runs,
    );
    let each: Vec<String> = settings
        .iter()
        .zip(&medians)
        .map(|(s, m)| format!("{} {} ms", s.name, fmt_ms(*m)))
        .collect();
    println!(
        "numpy, median a call: {}; the reference below is the faster, {}",
        each.join(", "),
        settings[fastest].name
    );
    println!("rust columns: the occupied columns only, what the tract path's sparse stem reads; rust dense: also the dense tensor, what onnxruntime and --plain-graph read");
    println!("medians in ms [p10–p90]");
    let row = |name: &str, points: &str, n: &Summary, c: &Summary, d: &Summary, z: &Summary| {
        println!(
            "{:<8} {:>7} {:>19} {:>19} {:>19} {:>19} {:>9} {:>9} {:>9}",
            name,
            points,
            n.cell(),
            c.cell(),
            d.cell(),
            z.cell(),
            ratio(n.median_ms, c.median_ms),
            ratio(n.median_ms, d.median_ms),
            ratio(z.median_ms, d.median_ms)
        )
    };
    println!(
        "{:<8} {:>7} {:>19} {:>19} {:>19} {:>19} {:>9} {:>9} {:>9}",
        "frame",
        "points",
        "numpy",
        "rust columns",
        "rust dense",
        "zero tensor",
        "np/cols",
        "np/dense",
        "zero/dns"
    );
    let (mut all_numpy, mut all_columns, mut all_dense, mut all_zero) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for ((frame, t), reference) in frames.iter().zip(&times).zip(&numpy) {
        let n = Summary::of_ms(&reference.ms()).context("no numpy timings")?;
        let c = Summary::of_durations(&t.columns).context("no Rust timings")?;
        let d = Summary::of_durations(&t.rust).context("no Rust timings")?;
        let z = Summary::of_durations(&t.zero).context("no zeroing timings")?;
        row(&frame.name, &frame.points.len().to_string(), &n, &c, &d, &z);
        all_numpy.extend(reference.ms());
        all_columns.extend(t.columns.iter().copied());
        all_dense.extend(t.rust.iter().copied());
        all_zero.extend(t.zero.iter().copied());
    }
    let n = Summary::of_ms(&all_numpy).context("no numpy timings")?;
    let c = Summary::of_durations(&all_columns).context("no Rust timings")?;
    let d = Summary::of_durations(&all_dense).context("no Rust timings")?;
    let z = Summary::of_durations(&all_zero).context("no zeroing timings")?;
    row("all", "", &n, &c, &d, &z);
    println!("voxel statistics equal to the numpy reference's on every frame");
    let (speedup, dense_speedup) = (n.median_ms / c.median_ms, n.median_ms / d.median_ms);
    println!(
        "goal ≥100× numpy: {} (the detector's tract path, columns: {speedup:.0}×; with the dense tensor: {dense_speedup:.0}×)",
        verdict(speedup >= 100.0)
    );
    println!(
        "goal faster than zeroing the tensor: {} (rust dense {} ms, zeroing {} ms)",
        verdict(d.median_ms < z.median_ms),
        fmt_ms(d.median_ms),
        fmt_ms(z.median_ms)
    );
    Ok(())
}

/// Both sides voxelized the same points the same way, as far as their statistics say
/// (the bit-for-bit tensor comparison is the verify command's and the tests' job).
fn check_stats(
    frame: &str,
    rust: &VoxelStats,
    reference: Option<&ReferenceVoxelStats>,
) -> anyhow::Result<()> {
    let Some(reference) = reference else {
        bail!("frame {frame}: the numpy reference reported no statistics")
    };
    let ours = ReferenceVoxelStats {
        points: rust.points,
        non_finite: rust.non_finite,
        outside_grid: rust.outside_grid,
        outside_height: rust.outside_height,
        occupied_columns: rust.occupied_columns,
    };
    if &ours != reference {
        bail!("frame {frame}: Rust voxel statistics {ours:?} differ from numpy's {reference:?}");
    }
    Ok(())
}
