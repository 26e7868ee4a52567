//! NMS: `pixor_geometry::nms` against the shapely greedy NMS on the same candidates.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use pixor_geometry::BevBox;
use pixor_runtime::{Backend, Detector, DetectorOptions};
use rand::{Rng, SeedableRng};

use crate::frames::one_frame;
use crate::reference;
use crate::stats::{ratio, verdict, Summary};

#[derive(clap::Args)]
pub struct NmsArgs {
    /// Model whose top-k candidates on a real frame to suppress (e.g. the paper profile
    /// exported with --random-bn-stats, so that scores vary); its NMS threshold is used.
    #[arg(long)]
    model: PathBuf,
    /// The real frame; default: the first sweep in the shared KITTI velodyne/ folder.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Candidates in the dense-cluster set.
    #[arg(long, default_value_t = 2000)]
    cluster_candidates: usize,
    /// Clusters they are spread over.
    #[arg(long, default_value_t = 20)]
    clusters: usize,
    /// Seed of the cluster set.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// IoU threshold; default: the model's.
    #[arg(long)]
    nms_iou: Option<f64>,
    /// Timed Rust calls per candidate set.
    #[arg(long, default_value_t = 200)]
    runs: usize,
    /// Timed shapely calls per candidate set.
    #[arg(long, default_value_t = 3)]
    reference_runs: usize,
    /// Network threads for finding the real frame's candidates.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Python interpreter with shapely; default: the workspace .venv.
    #[arg(long)]
    python: Option<PathBuf>,
}

struct CandidateSet {
    name: String,
    boxes: Vec<BevBox>,
    scores: Vec<f32>,
}

impl CandidateSet {
    /// Rows x, y, yaw, w, l, score as float64 (each score an exact float32).
    fn write_npy(&self, path: &Path) -> anyhow::Result<()> {
        let rows: Vec<f64> = self
            .boxes
            .iter()
            .zip(&self.scores)
            .flat_map(|(b, &s)| [b.x, b.y, b.yaw, b.w, b.l, f64::from(s)])
            .collect();
        let array = ndarray::Array2::from_shape_vec((self.boxes.len(), 6), rows)?;
        ndarray_npy::write_npy(path, &array).with_context(|| format!("writing {}", path.display()))
    }
}

/// The real frame's candidates: every cell scores above 0, so NMS gets the model's top k.
fn frame_candidates(args: &NmsArgs) -> anyhow::Result<CandidateSet> {
    let frame = one_frame(args.frame.as_deref())?;
    let options = DetectorOptions::default()
        .with_threads(args.threads)
        .with_backend(Backend::Tract)
        .with_score_threshold(0.0);
    let mut detector = Detector::load(&args.model, &options)?;
    detector
        .detect(&frame.points)
        .with_context(|| frame.path.display().to_string())?;
    let candidates = detector.last_candidates();
    Ok(CandidateSet {
        name: format!("frame {} top-{}", frame.name, candidates.len()),
        boxes: candidates.iter().map(|c| c.bbox).collect(),
        scores: candidates.iter().map(|c| c.score).collect(),
    })
}

/// Car-sized boxes scattered around a few centres: heavily overlapping within a cluster.
fn cluster_candidates(args: &NmsArgs) -> CandidateSet {
    let mut rng = rand::rngs::StdRng::seed_from_u64(args.seed);
    let clusters = args.clusters.max(1);
    let centres: Vec<(f64, f64, f64)> = (0..clusters)
        .map(|_| {
            (
                rng.gen_range(5.0..65.0),
                rng.gen_range(-35.0..35.0),
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        })
        .collect();
    let (mut boxes, mut scores) = (Vec::new(), Vec::new());
    for i in 0..args.cluster_candidates {
        let (cx, cy, cyaw) = centres[i % clusters];
        boxes.push(BevBox {
            x: cx + rng.gen_range(-1.0..1.0),
            y: cy + rng.gen_range(-1.0..1.0),
            yaw: cyaw + rng.gen_range(-0.3..0.3),
            w: 1.6 * rng.gen_range(0.9..1.1),
            l: 3.9 * rng.gen_range(0.9..1.1),
        });
        scores.push(rng.gen_range(0.0f32..1.0));
    }
    CandidateSet {
        name: format!(
            "{} in {clusters} clusters (seed {})",
            args.cluster_candidates, args.seed
        ),
        boxes,
        scores,
    }
}

pub fn run(args: NmsArgs) -> anyhow::Result<()> {
    if args.runs == 0 || args.reference_runs == 0 {
        bail!("--runs and --reference-runs must be at least 1");
    }
    let threshold = match args.nms_iou {
        Some(t) => t,
        None => f64::from(crate::frames::model_config(&args.model)?.nms_iou),
    };
    let sets = [frame_candidates(&args)?, cluster_candidates(&args)];
    let dir = tempfile::tempdir().context("creating a temporary folder for the candidates")?;
    let mut py_args: Vec<OsString> = vec![
        "--threshold".into(),
        threshold.to_string().into(),
        "--repeats".into(),
        args.reference_runs.to_string().into(),
    ];
    for (i, set) in sets.iter().enumerate() {
        let path = dir.path().join(format!("set{i}.npy"));
        set.write_npy(&path)?;
        py_args.push(path.into_os_string());
    }
    let python = reference::python(args.python.as_deref())?;
    let shapely = reference::run(&python, "nms", &py_args)?;
    if shapely.len() != sets.len() {
        bail!(
            "the shapely reference timed {} candidate sets, not {}",
            shapely.len(),
            sets.len()
        );
    }

    println!("NMS at IoU {}: pixor_geometry::nms ({} calls) against shapely greedy NMS ({} calls), 1 thread each", threshold as f32, args.runs, args.reference_runs);
    println!("medians in ms [p10–p90]");
    println!(
        "{:<36} {:>6} {:>6} {:>24} {:>24} {:>13}",
        "candidates", "count", "kept", "shapely", "rust", "shapely/rust"
    );
    let mut worst = f64::INFINITY;
    let mut all_same = true;
    for (set, reference) in sets.iter().zip(&shapely) {
        let mut kept = Vec::new();
        let mut times: Vec<Duration> = Vec::with_capacity(args.runs);
        for pass in 0..args.runs + 1 {
            let start = Instant::now();
            kept = pixor_geometry::nms(&set.boxes, &set.scores, threshold)?;
            let elapsed = start.elapsed();
            if pass > 0 {
                times.push(elapsed);
            }
        }
        // Not fatal: an IoU within rounding of the threshold may legitimately split the two.
        if reference.kept.as_ref() != Some(&kept) {
            all_same = false;
            eprintln!(
                "warning: {}: Rust kept {} boxes, shapely {:?}: not the same indices",
                set.name,
                kept.len(),
                reference.kept.as_ref().map(Vec::len)
            );
        }
        let r = Summary::of_durations(&times).context("no Rust timings")?;
        let s = Summary::of_ms(&reference.ms()).context("no shapely timings")?;
        worst = worst.min(s.median_ms / r.median_ms);
        println!(
            "{:<36} {:>6} {:>6} {:>24} {:>24} {:>13}",
            set.name,
            set.boxes.len(),
            kept.len(),
            s.cell(),
            r.cell(),
            ratio(s.median_ms, r.median_ms)
        );
    }
    if all_same {
        println!("kept indices identical to shapely's on every set");
    }
    println!(
        "goal ≥200× shapely: {} (lowest ratio {worst:.0}×)",
        verdict(worst >= 200.0)
    );
    Ok(())
}
