//! `pixor bench`: the paper's per-stage timing table (voxelize, network, decode+NMS,
//! total) for tract and onnxruntime side by side, with their ratio and peak memory.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use pixor_runtime::{Backend, Detector, DetectorOptions, StageTimings};
use serde_json::{json, Map, Value};

use super::detect::expand_inputs;
use super::runtime_args::{KernelArgs, OrtArgs};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchBackends {
    Tract,
    Ort,
    /// tract and onnxruntime, runs alternating.
    Both,
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Model written by `pixor export`; default: the built-in one (models/pixor-sim.onnx).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Velodyne `.bin` files, or folders of them; read once, before any timing.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Threads for every stage: voxelizer, sparse first convolutions and network.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
    /// Timed passes over the frames.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    runs: u32,
    /// Untimed passes over the frames first.
    #[arg(long, default_value_t = 1)]
    warmup: u32,
    /// Also write the table as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = BenchBackends::Both)]
    backend: BenchBackends,
    #[command(flatten)]
    ort: OrtArgs,
    #[command(flatten)]
    kernels: KernelArgs,
}

type StageOf = fn(&StageTimings) -> Duration;

/// The stages of the table: label, JSON key, and how to read one from a frame's timings.
const STAGES: [(&str, &str, StageOf); 4] = [
    ("voxelize", "voxelize", |t| t.voxelize),
    ("network", "network", |t| t.network),
    ("decode+nms", "nms", |t| t.decode_nms),
    ("total", "total", |t| t.total()),
];

/// Median and spread of one stage, milliseconds.
#[derive(Clone, Copy)]
struct Spread {
    median: f64,
    p10: f64,
    p90: f64,
    min: f64,
    max: f64,
}

impl Spread {
    /// Percentiles interpolate linearly between order statistics (numpy's default).
    fn of(samples: &[Duration]) -> Spread {
        let mut ms: Vec<f64> = samples.iter().map(|d| d.as_secs_f64() * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let pos = q * (ms.len() - 1) as f64;
            let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
            ms[lo] + (ms[hi] - ms[lo]) * (pos - lo as f64)
        };
        Spread {
            median: at(0.5),
            p10: at(0.1),
            p90: at(0.9),
            min: ms[0],
            max: ms[ms.len() - 1],
        }
    }
}

struct BackendRun {
    name: &'static str,
    detector: Detector,
    timings: Vec<StageTimings>,
}

impl BackendRun {
    fn spreads(&self) -> Vec<Spread> {
        STAGES
            .iter()
            .map(|(_, _, stage)| Spread::of(&self.timings.iter().map(stage).collect::<Vec<_>>()))
            .collect()
    }
}

/// Peak resident memory of this process so far (Linux `VmHWM`), MiB; `None` elsewhere.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}

fn fmt_ms(ms: f64) -> String {
    match ms {
        m if m >= 100.0 => format!("{m:.0}"),
        m if m >= 10.0 => format!("{m:.1}"),
        m if m >= 1.0 => format!("{m:.2}"),
        m if m >= 0.1 => format!("{m:.3}"),
        m => format!("{m:.4}"),
    }
}

fn print_table(runs: &[BackendRun], samples: usize, peak: Option<f64>) {
    println!("median ms [p10–p90] over {samples} samples (runs × frames) per stage");
    let mut header = format!("{:<12}", "stage");
    for run in runs {
        header += &format!(" {:>24}", run.name);
    }
    if runs.len() == 2 {
        header += &format!(" {:>10}", "tract/ort");
    }
    println!("{header}");
    let spreads: Vec<Vec<Spread>> = runs.iter().map(BackendRun::spreads).collect();
    for (i, (label, _, _)) in STAGES.iter().enumerate() {
        let mut line = format!("{label:<12}");
        for s in &spreads {
            let s = s[i];
            line += &format!(
                " {:>24}",
                format!("{} [{}–{}]", fmt_ms(s.median), fmt_ms(s.p10), fmt_ms(s.p90))
            );
        }
        if let [a, b] = spreads.as_slice() {
            line += &format!(" {:>9.2}×", a[i].median / b[i].median);
        }
        println!("{line}");
    }
    match peak {
        Some(mib) => println!(
            "peak resident memory: {mib:.1} MiB (VmHWM of this process, the measured backends loaded)"
        ),
        None => println!("peak resident memory: not available on this platform"),
    }
}

fn to_json(args: &BenchArgs, files: &[PathBuf], runs: &[BackendRun], peak: Option<f64>) -> Value {
    let mut out = Map::new();
    let spreads: Vec<Vec<Spread>> = runs.iter().map(BackendRun::spreads).collect();
    for name in ["tract", "ort"] {
        let table =
            runs.iter()
                .zip(&spreads)
                .find(|(r, _)| r.name == name)
                .map(|(run, spreads)| {
                    let mut t = Map::new();
                    for ((_, key, _), s) in STAGES.iter().zip(spreads) {
                        for (suffix, v) in [
                            ("", s.median),
                            ("_p10", s.p10),
                            ("_p90", s.p90),
                            ("_min", s.min),
                            ("_max", s.max),
                        ] {
                            t.insert(format!("{key}{suffix}_ms"), json!(v));
                        }
                    }
                    t.insert("samples".into(), json!(run.timings.len()));
                    Value::Object(t)
                });
        out.insert(name.into(), table.unwrap_or(Value::Null));
    }
    let ratio = match spreads.as_slice() {
        [a, b] => json!(STAGES
            .iter()
            .zip(a.iter().zip(b))
            .map(|((_, key, _), (a, b))| (key.to_string(), json!(a.median / b.median)))
            .collect::<Map<_, _>>()),
        _ => Value::Null,
    };
    out.insert("tract_over_ort".into(), ratio);
    out.insert(
        "spread".into(),
        json!("p10/p90 and min/max over runs × frames; the unsuffixed value is the median"),
    );
    out.insert(
        "model".into(),
        json!(crate::default_model::display_name(args.model.as_deref())),
    );
    out.insert("threads".into(), json!(args.threads));
    out.insert("kernels".into(), json!(runs[0].detector.kernels().name()));
    out.insert("runs".into(), json!(args.runs));
    out.insert("warmup".into(), json!(args.warmup));
    out.insert(
        "frames".into(),
        json!(files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()),
    );
    out.insert("peak_rss_mib".into(), json!(peak));
    Value::Object(out)
}

pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    let files = expand_inputs(&args.inputs)?;
    let frames = files
        .iter()
        // The error names the file and the reason; its source would only repeat the reason.
        .map(|f| pixor_kitti::read_velodyne(f).map_err(|e| anyhow::anyhow!("{e}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let backends: Vec<(&'static str, Backend)> = match args.backend {
        BenchBackends::Tract => vec![("tract", Backend::Tract)],
        BenchBackends::Ort => vec![("ort", args.ort.backend()?)],
        BenchBackends::Both => vec![("tract", Backend::Tract), ("ort", args.ort.backend()?)],
    };
    let kernels = args.kernels.kernels()?;
    let mut runs = Vec::new();
    for (name, backend) in backends {
        let options = DetectorOptions::default()
            .with_threads(args.threads as usize)
            .with_backend(backend)
            .with_kernels(kernels);
        let detector = crate::default_model::load_detector(args.model.as_deref(), &options)
            .with_context(|| format!("loading the model on {name}"))?;
        runs.push(BackendRun {
            name,
            detector,
            timings: Vec::new(),
        });
    }
    // Backends alternate pass by pass, so that a burst of load on the machine hits both alike.
    for pass in 0..args.warmup + args.runs {
        for run in &mut runs {
            for (file, points) in files.iter().zip(&frames) {
                let result = run
                    .detector
                    .detect(points)
                    .with_context(|| format!("{}: {}", file.display(), run.name))?;
                if pass >= args.warmup {
                    run.timings.push(result.timings);
                }
            }
        }
    }
    let peak = peak_rss_mib();
    println!(
        "pixor bench: {}, {} frame(s), {} thread(s), {} run(s) after {} warm-up, {} kernels",
        crate::default_model::display_name(args.model.as_deref()),
        files.len(),
        args.threads,
        args.runs,
        args.warmup,
        runs[0].detector.kernels()
    );
    print_table(&runs, runs[0].timings.len(), peak);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&to_json(&args, &files, &runs, peak))?;
        pixor_builder::write_atomically(path, format!("{text}\n").as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
}
