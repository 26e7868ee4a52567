//! `pixor detect`: sweeps in, oriented car boxes out, one file per frame.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use super::runtime_args::{BackendName, KernelArgs, OrtArgs};
use anyhow::{bail, Context};
use pixor_kitti::{BevCar, Calib, CarPrior};
use pixor_runtime::{Detection, Detector, DetectorOptions, FrameResult, GraphMode, NetworkOutput};

mod inputs;
mod interrupt;
mod summary;

pub use inputs::{check_unique_frames, expand_inputs, frame_name};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `<frame>.json`: a list of {x, y, yaw, w, l, score} in the LiDAR frame.
    Json,
    /// `<frame>.txt`: KITTI label lines in the camera frame (needs --calib-dir).
    Kitti,
}

#[derive(clap::Args)]
pub struct DetectArgs {
    /// Model written by `pixor export`; without it, the built-in default
    /// (models/pixor-sim.onnx, trained on simulated scenes).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Velodyne `.bin` files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Folder of KITTI calib files `<frame>.txt` (required for, and read only by, --format kitti).
    #[arg(long)]
    calib_dir: Option<PathBuf>,
    /// CSV of image sizes (`frame,width,height,...`) for clipping KITTI 2D boxes;
    /// 1242×375 where a frame is not listed.
    #[arg(long)]
    image_sizes: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "detections")]
    out: PathBuf,
    #[arg(long, value_enum, default_value_t = Format::Json)]
    format: Format,
    /// Override the model's score threshold.
    #[arg(long)]
    score_threshold: Option<f32>,
    /// Override the model's NMS IoU threshold.
    #[arg(long)]
    nms_iou: Option<f32>,
    /// Threads for every stage: voxelizer, sparse first convolutions and network.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
    /// The runtime that computes the network; every other stage is the same Rust code.
    #[arg(long, value_enum, default_value_t = BackendName::Tract)]
    backend: BackendName,
    #[command(flatten)]
    ort: OrtArgs,
    #[command(flatten)]
    kernels: KernelArgs,
    /// Run the exported graph as it is, on tract's own kernels: no sparse first
    /// convolutions, no fused units.
    #[arg(long)]
    plain_graph: bool,
    /// Write each frame's network input and outputs as `<frame>.{bev,cls,reg}.npy`, and
    /// the decoder's candidates (the boxes NMS chose among, best first) as
    /// `<frame>.candidates.npy`: K × 6 float64, score, x, y, yaw, w, l.
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Print the per-stage timing table (median over frames).
    #[arg(long)]
    timings: bool,
    /// Skip frames whose output file already exists: a rerun finishes a batch that failed or
    /// was interrupted (Ctrl-C stops after the current frame, exit code 130).
    #[arg(long)]
    skip_existing: bool,
}

fn write_npy<T: ndarray_npy::WritableElement>(
    path: &Path,
    shape: &[usize],
    data: &[T],
) -> anyhow::Result<()> {
    let view = ndarray::ArrayViewD::from_shape(ndarray::IxDyn(shape), data)
        .with_context(|| format!("{}: tensor shape {shape:?}", path.display()))?;
    let mut bytes = Vec::new();
    ndarray_npy::WriteNpyExt::write_npy(&view, &mut bytes)
        .with_context(|| path.display().to_string())?;
    Ok(interrupt::write_file(path, &bytes)?)
}

pub fn to_json(detections: &[Detection]) -> String {
    serde_json::to_string_pretty(detections).expect("detections serialize")
}

fn to_kitti(detections: &[Detection], calib: &Calib, image_size: (u32, u32)) -> String {
    let cars = detections.iter().map(|d| BevCar {
        x: d.x,
        y: d.y,
        yaw: d.yaw,
        w: d.w,
        l: d.l,
        score: d.score as f64,
    });
    pixor_kitti::car_result_lines(cars, calib, &CarPrior::default(), image_size)
}

struct Batch<'a> {
    args: &'a DetectArgs,
    detector: Detector,
    image_sizes: std::collections::HashMap<String, (u32, u32)>,
    timings: Vec<pixor_runtime::StageTimings>,
}

impl Batch<'_> {
    fn output_path(&self, frame: &str) -> PathBuf {
        let ext = match self.args.format {
            Format::Json => "json",
            Format::Kitti => "txt",
        };
        self.args.out.join(format!("{frame}.{ext}"))
    }

    /// One frame: read, detect, write. Errors name the file that caused them.
    fn frame(&mut self, input: &Path) -> anyhow::Result<()> {
        let frame = frame_name(input);
        let out = self.output_path(&frame);
        if self.args.skip_existing && out.exists() {
            return Ok(());
        }
        let calib = match (self.args.format, &self.args.calib_dir) {
            (Format::Kitti, Some(dir)) => Some(Calib::read(&dir.join(format!("{frame}.txt")))?),
            _ => None,
        };
        let points = pixor_kitti::read_velodyne(input)?;
        let (result, maps): (FrameResult, NetworkOutput) = self
            .detector
            .detect_with_maps(&points)
            .with_context(|| input.display().to_string())?;
        self.timings.push(result.timings);
        if let Some(dir) = &self.args.dump {
            let config = self.detector.config();
            let (h, w) = config.output_hw();
            write_npy(
                &dir.join(format!("{frame}.bev.npy")),
                &config.input_shape,
                &self.detector.last_input().unwrap_or_default(),
            )?;
            write_npy(
                &dir.join(format!("{frame}.cls.npy")),
                &[1, 1, h, w],
                maps.cls(),
            )?;
            write_npy(
                &dir.join(format!("{frame}.reg.npy")),
                &[1, 6, h, w],
                maps.reg(),
            )?;
            let candidates = self.detector.last_candidates();
            let rows: Vec<f64> = candidates
                .iter()
                .flat_map(|c| {
                    let b = c.bbox;
                    [c.score as f64, b.x, b.y, b.yaw, b.w, b.l]
                })
                .collect();
            write_npy(
                &dir.join(format!("{frame}.candidates.npy")),
                &[candidates.len(), 6],
                &rows,
            )?;
        }
        let text = match (self.args.format, &calib) {
            (Format::Json, _) => to_json(&result.detections),
            (Format::Kitti, Some(calib)) => {
                let size = self
                    .image_sizes
                    .get(&frame)
                    .copied()
                    .unwrap_or(pixor_kitti::DEFAULT_IMAGE_SIZE);
                to_kitti(&result.detections, calib, size)
            }
            (Format::Kitti, None) => bail!("--format kitti needs --calib-dir"),
        };
        interrupt::write_file(&out, text.as_bytes())?;
        Ok(())
    }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v.get(v.len() / 2).copied().unwrap_or_default()
}

fn print_timings(t: &[pixor_runtime::StageTimings]) {
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    eprintln!("stage          median ms   ({} frames)", t.len());
    eprintln!(
        "voxelize       {:>9.2}",
        ms(median(t.iter().map(|s| s.voxelize).collect()))
    );
    eprintln!(
        "network        {:>9.2}",
        ms(median(t.iter().map(|s| s.network).collect()))
    );
    eprintln!(
        "decode+nms     {:>9.2}",
        ms(median(t.iter().map(|s| s.decode_nms).collect()))
    );
    eprintln!(
        "total          {:>9.2}",
        ms(median(t.iter().map(|s| s.total()).collect()))
    );
}

/// `--plain-graph` as the runtime's option.
pub fn graph_mode(plain_graph: bool) -> GraphMode {
    if plain_graph {
        GraphMode::AsExported
    } else {
        GraphMode::Optimized
    }
}

pub fn run(args: DetectArgs) -> anyhow::Result<ExitCode> {
    if args.format == Format::Kitti && args.calib_dir.is_none() {
        bail!("--format kitti needs --calib-dir (KITTI labels are in the camera frame)");
    }
    let listing = inputs::list_inputs(&args.inputs);
    if listing.files.is_empty() {
        let reasons: Vec<String> = listing.problems.iter().map(summary::one_line).collect();
        bail!("no frames to detect: {}", reasons.join("; "));
    }
    for problem in &listing.problems {
        eprintln!("pixor: error: {}", summary::one_line(problem));
    }
    let files = listing.files;
    check_unique_frames(&files)?;
    let mut options = DetectorOptions::default()
        .with_threads(args.threads as usize)
        .with_backend(args.ort.select(args.backend)?)
        .with_kernels(args.kernels.kernels()?)
        .with_graph(graph_mode(args.plain_graph));
    options.score_threshold = args.score_threshold;
    options.nms_iou = args.nms_iou;
    let detector = crate::default_model::load_detector(args.model.as_deref(), &options)?;
    for dir in std::iter::once(&args.out).chain(args.dump.as_ref()) {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    let image_sizes = match &args.image_sizes {
        Some(p) => pixor_kitti::read_image_sizes(p)?,
        None => Default::default(),
    };
    let mut batch = Batch {
        args: &args,
        detector,
        image_sizes,
        timings: Vec::new(),
    };
    let progress = if files.len() > 1 && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(files.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    interrupt::install();
    let mut outcome = summary::Outcome::new(&files, listing.problems);
    for file in &files {
        if interrupt::requested() {
            break;
        }
        if let Err(e) = batch.frame(file) {
            let failure = summary::Failure::new(file, &e);
            progress.suspend(|| eprintln!("pixor: error: {}", failure.reason));
            outcome.failures.push(failure);
        }
        outcome.attempted += 1;
        progress.inc(1);
    }
    progress.finish_and_clear();
    if args.timings && !batch.timings.is_empty() {
        print_timings(&batch.timings);
    }
    Ok(outcome.report(&args.out))
}
