//! `pixor verify`: each frame through tract and onnxruntime, checked stage by stage.
//!
//! The voxel grid is checked against the numpy reference, the network maps of tract
//! against onnxruntime's on the same tensor, and the final boxes of both pipelines
//! against each other ([`pixor_verify`] holds the checks and their tolerances).

mod reference;
mod report;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use pixor_runtime::{
    Backend, Candidate, Detection, Detector, DetectorOptions, FrameResult, NetworkOutput,
};
use pixor_verify::{
    compare_detections, compare_map, compare_voxels, BoxSets, Decisions, ScoredBox,
};

use super::detect::{check_unique_frames, expand_inputs, frame_name};
use super::runtime_args::{KernelArgs, OrtArgs};
use reference::VoxelReference;
use report::{FrameReport, NetworkReport, Stage, Tolerances, VerifyReport};

#[derive(clap::Args)]
pub struct VerifyArgs {
    /// Model written by `pixor export`; default: the built-in one (models/pixor-sim.onnx).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Velodyne `.bin` files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    ort: OrtArgs,
    #[command(flatten)]
    kernels: KernelArgs,
    /// Python with numpy for the voxelizer reference; default $PIXOR_PYTHON, else python3.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Override the model's score threshold (both pipelines).
    #[arg(long)]
    score_threshold: Option<f32>,
    /// Override the model's NMS IoU threshold (both pipelines).
    #[arg(long)]
    nms_iou: Option<f32>,
    /// Check tract on the exported graph as it is, on tract's own kernels.
    #[arg(long)]
    plain_graph: bool,
    /// Threads for each runtime.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
    /// Write the report as JSON to FILE (`-` or no value: stdout, instead of the table).
    #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = "-")]
    json: Option<PathBuf>,
    /// Perturb the Rust side of one stage after it ran, to show the check catches it.
    #[arg(long, value_enum, hide = true)]
    inject_fault: Option<Stage>,
}

struct Pipelines {
    tract: Detector,
    ort: Detector,
    reference: VoxelReference,
    fault: Option<Stage>,
}

fn scored(detections: &[Detection]) -> Vec<ScoredBox> {
    detections
        .iter()
        .map(|d| ScoredBox::new(d.bev_box(), d.score as f64))
        .collect()
}

fn scored_candidates(candidates: &[Candidate]) -> Vec<ScoredBox> {
    candidates
        .iter()
        .map(|c| ScoredBox::new(c.bbox, c.score as f64))
        .collect()
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Pipelines {
    fn run_both(
        &mut self,
        points: &[[f32; 4]],
    ) -> anyhow::Result<((FrameResult, NetworkOutput), (FrameResult, NetworkOutput))> {
        let ours = self.tract.detect_with_maps(points).context("tract")?;
        let reference = self.ort.detect_with_maps(points).context("onnxruntime")?;
        Ok((ours, reference))
    }

    fn frame(&mut self, path: &Path) -> FrameReport {
        let mut report = FrameReport {
            frame: frame_name(path),
            path: path.display().to_string(),
            error: None,
            voxels: None,
            network: None,
            detections: None,
            failed_stages: Vec::new(),
        };
        let points = match pixor_kitti::read_velodyne(path) {
            Ok(p) => p,
            Err(e) => {
                report.error = Some(format!("input: {e}"));
                report.failed_stages.push(Stage::Input);
                return report;
            }
        };
        let ((ours, ours_maps), (theirs, theirs_maps)) = match self.run_both(&points) {
            Ok(r) => r,
            Err(e) => {
                report.error = Some(format!("network: {e:#}"));
                report.failed_stages.push(Stage::Network);
                return report;
            }
        };
        let mut ours_bev = self.tract.last_input().unwrap_or_default();
        // Also checks the columns tract's stem read against the dense tensor onnxruntime read.
        let same_input = same_bits(&ours_bev, &self.ort.last_input().unwrap_or_default());
        let shape = self.tract.config().input_shape;
        match self.reference.voxelize(path) {
            Ok(expected) => {
                if self.fault == Some(Stage::Voxels) {
                    flip_first_occupied(ours_bev.to_mut());
                }
                report.voxels = Some(compare_voxels(&ours_bev, &expected, shape));
            }
            Err(e) => report.error = Some(format!("voxels: {e:#}")),
        }
        let (mut ours_cls, ours_reg) = ours_maps.into_parts();
        if self.fault == Some(Stage::Network) {
            perturb_peak(&mut ours_cls);
        }
        let (cls, reg) = (
            compare_map("cls", &ours_cls, theirs_maps.cls()),
            compare_map("reg", &ours_reg, theirs_maps.reg()),
        );
        let network_ok = same_input && cls.ok && reg.ok;
        report.network = Some(NetworkReport {
            same_input,
            cls,
            reg,
            ok: network_ok,
        });
        let mut ours_boxes = scored(&ours.detections);
        if self.fault == Some(Stage::Detections) {
            shift_first_box(&mut ours_boxes);
        }
        let (score_threshold, nms_iou) = (self.tract.score_threshold(), self.tract.nms_iou());
        let decisions = Decisions {
            score_threshold: score_threshold as f64,
            nms_iou,
            pre_nms_top_k: self.tract.config().pre_nms_top_k,
        };
        let (ours_candidates, theirs_candidates) = (
            scored_candidates(self.tract.last_candidates()),
            scored_candidates(self.ort.last_candidates()),
        );
        let theirs_boxes = scored(&theirs.detections);
        report.detections = Some(compare_detections(
            BoxSets {
                kept: &ours_boxes,
                candidates: &ours_candidates,
            },
            BoxSets {
                kept: &theirs_boxes,
                candidates: &theirs_candidates,
            },
            &decisions,
        ));
        let verdicts = [
            (Stage::Voxels, report.voxels.as_ref().is_some_and(|v| v.ok)),
            (Stage::Network, network_ok),
            (
                Stage::Detections,
                report.detections.as_ref().is_some_and(|d| d.ok),
            ),
        ];
        report.failed_stages = verdicts
            .iter()
            .filter(|(_, ok)| !ok)
            .map(|(s, _)| *s)
            .collect();
        report
    }
}

/// The fault a wrong voxelizer makes: an occupied cell left empty.
fn flip_first_occupied(bev: &mut [f32]) {
    if let Some(v) = bev.iter_mut().find(|v| **v != 0.0) {
        *v = 0.0;
    } else if let Some(v) = bev.first_mut() {
        *v = 1.0;
    }
}

/// A runtime that miscomputes one output by 1% of its scale.
fn perturb_peak(map: &mut [f32]) {
    let scale = map.iter().map(|v| v.abs()).fold(0.0, f32::max);
    if let Some(v) = map.first_mut() {
        *v += 0.01 * scale.max(1.0);
    }
}

/// A pipeline that puts one box half a metre off, or reports a box that is not there.
fn shift_first_box(boxes: &mut Vec<ScoredBox>) {
    match boxes.first_mut() {
        Some(b) => b.bbox.x += 0.5,
        None => boxes.push(ScoredBox::new(
            pixor_geometry::BevBox {
                x: 10.0,
                y: 0.0,
                yaw: 0.0,
                w: 1.6,
                l: 3.9,
            },
            0.5,
        )),
    }
}

pub fn run(args: VerifyArgs) -> anyhow::Result<ExitCode> {
    let files = expand_inputs(&args.inputs)?;
    check_unique_frames(&files)?;
    let kernels = args.kernels.kernels()?;
    let options = |backend: Backend| {
        let mut options = DetectorOptions::default()
            .with_threads(args.threads as usize)
            .with_backend(backend)
            .with_kernels(kernels)
            .with_graph(super::detect::graph_mode(args.plain_graph));
        options.score_threshold = args.score_threshold;
        options.nms_iou = args.nms_iou;
        options
    };
    let model = args.model.as_deref();
    let tract = crate::default_model::load_detector(model, &options(Backend::Tract))?;
    let ort = crate::default_model::load_detector(model, &options(args.ort.backend()?))?;
    let reference = VoxelReference::new(args.python.as_deref(), &tract.config().to_json())?;
    let voxel_reference = format!(
        "tools/voxelize_reference.py on {}",
        reference.python().display()
    );
    let mut pipelines = Pipelines {
        tract,
        ort,
        reference,
        fault: args.inject_fault,
    };
    let frames: Vec<FrameReport> = files.iter().map(|f| pipelines.frame(f)).collect();
    let summary = pipelines.tract.graph_summary();
    let kernels = pipelines.tract.kernels();
    let ours = match (
        summary.sparse_stem_layers,
        summary.fused_convs,
        summary.fused_deconvs,
    ) {
        (0, 0, 0) => format!("tract (the graph as exported; {kernels} kernels)"),
        (stem, convs, deconvs) => format!(
            "tract (first {stem} convolution(s) sparse, {convs} convolution unit(s) and \
             {deconvs} transposed convolution(s) by the runtime's {kernels} kernels)"
        ),
    };
    let ok = frames.iter().all(|f| f.failed_stages.is_empty());
    let report = VerifyReport {
        model: crate::default_model::display_name(model),
        ours,
        reference_runtime: "onnxruntime",
        voxel_reference,
        tolerances: Tolerances::default(),
        frames,
        ok,
    };
    let json = serde_json::to_string_pretty(&report).expect("the report serializes");
    match args.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{json}"),
        Some(p) => {
            print!("{}", report.to_table());
            pixor_builder::write_atomically(p, json.as_bytes())?;
        }
        None => print!("{}", report.to_table()),
    }
    if ok {
        return Ok(ExitCode::SUCCESS);
    }
    let failed: Vec<String> = report
        .frames
        .iter()
        .filter(|f| !f.failed_stages.is_empty())
        .map(|f| {
            format!(
                "{} at {}",
                f.frame,
                f.failed_stages
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join("+")
            )
        })
        .collect();
    eprintln!(
        "pixor: verify failed: {} of {} frame(s): {}",
        failed.len(),
        report.frames.len(),
        failed.join(", ")
    );
    Ok(ExitCode::FAILURE)
}
