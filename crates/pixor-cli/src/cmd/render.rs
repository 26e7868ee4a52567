//! `pixor render`: one sweep's bird's-eye view as a PNG, with detections, ground truth
//! and the camera's field of view.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use pixor_geometry::BevBox;
use pixor_kitti::Calib;
use pixor_render::{BevView, CameraView, GroundTruth, RenderOptions, Scene, Shade};

#[derive(Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ShadeArg {
    /// Height within the ROI's z range.
    #[default]
    Height,
    /// Reflectance.
    Intensity,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Velodyne `.bin` sweep.
    #[arg(long)]
    points: PathBuf,
    /// Detections, drawn red: `pixor detect`'s JSON, or a KITTI result file (needs --calib).
    #[arg(long)]
    pred: Option<PathBuf>,
    /// KITTI `label_2` file, drawn blue (every class but DontCare; Car strongest); needs --calib.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// KITTI calib file: converts labels to the LiDAR frame and greys what the camera does not see.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Image 2 size `WIDTHxHEIGHT` for the field of view (default 1242x375).
    #[arg(long, value_parser = parse_image_size, conflicts_with = "image_sizes")]
    image_size: Option<(u32, u32)>,
    /// CSV of image sizes (`frame,width,height,...`), looked up by the points file's name
    /// (1242x375 for a frame not listed).
    #[arg(long)]
    image_sizes: Option<PathBuf>,
    /// Take the ROI and resolution from a model's `pixor.config` instead of the paper's
    /// (x 0..70 m, y -40..40 m, z -2.5..1 m at 0.1 m).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Draw only detections scoring at least this.
    #[arg(long)]
    min_score: Option<f64>,
    #[arg(long, value_enum, default_value_t)]
    shade: ShadeArg,
    /// Metres between the faint range circles around the sensor; 0 for none.
    #[arg(long, default_value_t = pixor_render::RING_SPACING_M)]
    rings: f64,
    /// PNG to write.
    #[arg(long)]
    out: PathBuf,
}

fn parse_image_size(text: &str) -> Result<(u32, u32), String> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!(
            "`{text}` is not WIDTHxHEIGHT with positive integers, e.g. 1242x375"
        )),
    }
}

fn frame_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The paper's ROI, or the one an exported model was built for.
fn view_of(model: Option<&Path>) -> anyhow::Result<BevView> {
    let Some(path) = model else {
        return Ok(BevView::PAPER);
    };
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let proto = pixor_builder::onnx_read::decode(&bytes, path)?;
    let config = pixor_builder::onnx_read::read_config(&proto, path)?;
    let range = |r: [f32; 2]| [f64::from(r[0]), f64::from(r[1])];
    let roi = config.roi;
    BevView::new(
        range(roi.x),
        range(roi.y),
        range(roi.z),
        f64::from(config.resolution.xy),
    )
    .with_context(|| format!("{}: pixor.config ROI", path.display()))
}

fn image_size_of(args: &RenderArgs) -> anyhow::Result<(u32, u32)> {
    if let Some(size) = args.image_size {
        return Ok(size);
    }
    let Some(csv) = &args.image_sizes else {
        return Ok(pixor_kitti::DEFAULT_IMAGE_SIZE);
    };
    let sizes = pixor_kitti::read_image_sizes(csv)?;
    let frame = frame_name(&args.points);
    // As `pixor detect` and `pixor eval` do for frames the CSV does not list.
    Ok(sizes
        .get(&frame)
        .copied()
        .unwrap_or(pixor_kitti::DEFAULT_IMAGE_SIZE))
}

/// Every labelled object but DontCare, in the LiDAR frame.
fn ground_truth(path: &Path, calib: &Calib) -> anyhow::Result<Vec<GroundTruth>> {
    let labels = pixor_kitti::read_labels(path)?;
    Ok(labels
        .iter()
        .filter(|l| l.kind != "DontCare")
        .map(|label| {
            let b = calib.label_to_lidar(label);
            GroundTruth {
                bev: BevBox::new(b.x, b.y, b.yaw, b.w, b.l),
                is_car: label.kind == "Car",
            }
        })
        .collect())
}

pub fn run(args: RenderArgs) -> anyhow::Result<ExitCode> {
    if let (Some(gt), None) = (&args.gt, &args.calib) {
        bail!(
            "{}: --gt needs --calib (KITTI labels are in the camera frame)",
            gt.display()
        );
    }
    if args
        .out
        .extension()
        .is_none_or(|e| !e.eq_ignore_ascii_case("png"))
    {
        bail!("{}: --out must name a .png file", args.out.display());
    }
    let view = view_of(args.model.as_deref())?;
    let calib = args.calib.as_deref().map(Calib::read).transpose()?;
    let camera = match &calib {
        Some(calib) => Some(CameraView::new(calib.clone(), image_size_of(&args)?)),
        None => None,
    };
    let points = pixor_kitti::read_velodyne(&args.points)?;
    let truth = match (&args.gt, &calib) {
        (Some(gt), Some(calib)) => ground_truth(gt, calib)?,
        _ => Vec::new(),
    };
    let detections: Vec<BevBox> = match &args.pred {
        Some(pred) => pixor_eval::read_predictions(pred, calib.as_ref())?
            .into_iter()
            .filter(|p| args.min_score.is_none_or(|min| p.score >= min))
            .map(|p| p.bev)
            .collect(),
        None => Vec::new(),
    };
    let shade = match args.shade {
        ShadeArg::Height => Shade::Height,
        ShadeArg::Intensity => Shade::Intensity,
    };
    let scene = Scene {
        points: &points,
        detections: &detections,
        ground_truth: &truth,
        camera: camera.as_ref(),
    };
    let options = RenderOptions {
        shade,
        ring_spacing: (args.rings > 0.0).then_some(args.rings),
    };
    let image = pixor_render::render_bev(&scene, &view, &options);
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("{}: encoding the PNG", args.out.display()))?;
    pixor_builder::write_atomically(&args.out, &png)?;
    let (width, height) = image.dimensions();
    eprintln!(
        "{width}x{height} px, {} points, {} detections, {} labels → {}",
        points.len(),
        detections.len(),
        truth.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
