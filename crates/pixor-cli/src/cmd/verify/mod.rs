//! `pixor verify`: each frame through tract and a reference runtime, checked stage by stage.
//!
//! The voxel grid is checked against the numpy reference, the network maps of tract
//! against the reference runtime's on the same tensor, and the final boxes of both
//! pipelines against each other ([`pixor_verify`] holds the checks and their tolerances).
//! The reference is onnxruntime, linked at run time (a second whole pipeline), or a
//! runtime served from its Python package ([`served`]: OpenVINO, or any runtime with an
//! adapter), which runs the network
//! on tract's own tensor, its maps decoded as the runtime decodes. A self-contained
//! export's stages are also run whole in the reference runtime ([`graph_stages`]).

mod graph_stages;
mod reference;
mod report;
mod served;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use pixor_runtime::{Backend, Candidate, Detection, Detector, DetectorOptions};
use pixor_verify::{
    compare_detections, compare_map, compare_voxels, BoxSets, Decisions, ScoredBox,
};

use super::detect::{check_unique_frames, expand_inputs, frame_name};
use super::runtime_args::{KernelArgs, OrtArgs};
use graph_stages::GraphStages;
use reference::VoxelReference;
use report::{FrameReport, NetworkReport, Stage, Tolerances, VerifyReport};
use served::ModelServer;

/// The reference linked from Rust; every other name is a Python adapter's.
const LINKED_REFERENCE: &str = "onnxruntime";

fn adapter_name(value: &str) -> Result<String, String> {
    let ok = !value.is_empty()
        && value.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !value.starts_with(|c: char| c.is_ascii_digit());
    if ok {
        Ok(value.to_string())
    } else {
        Err(format!(
            "{value:?} is not a runtime adapter's name (a Python identifier)"
        ))
    }
}

#[derive(clap::Args)]
pub struct VerifyArgs {
    /// Model written by `pixor export`; default: the built-in one (models/pixor-sim.onnx).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Velodyne `.bin` files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The runtime to hold tract to: onnxruntime (linked, --ort-lib), or a runtime served
    /// from --python by its adapter in tools/pixor_runtimes (openvino) or in --adapters.
    /// A self-contained export's stages run in the reference through its Python adapter
    /// (for onnxruntime too): --python then needs onnx and the runtime's package.
    #[arg(long, default_value = LINKED_REFERENCE, value_parser = adapter_name)]
    reference: String,
    /// A folder of further runtime adapters, `<runtime>.py` each (tools/pixor_runtimes
    /// says what one defines).
    #[arg(long, value_name = "DIR")]
    adapters: Option<PathBuf>,
    #[command(flatten)]
    ort: OrtArgs,
    #[command(flatten)]
    kernels: KernelArgs,
    /// Python with numpy for the voxelizer reference (and the reference runtime's package
    /// where it is served from Python); default $PIXOR_PYTHON, else python3.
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

/// The reference side's network: a whole second pipeline, or a served network.
enum ReferenceNetwork {
    /// onnxruntime through the runtime's own backend: voxelizer, network, decoder, NMS.
    Linked(Box<Detector>),
    /// A runtime served from Python, given tract's input tensor; its maps decoded and
    /// NMS applied by the runtime's decoder with tract's thresholds.
    Served {
        server: Box<ModelServer>,
        input: String,
        candidates: Vec<Candidate>,
    },
}

/// What the reference side made of one frame.
struct ReferenceRun {
    kept: Vec<ScoredBox>,
    candidates: Vec<ScoredBox>,
    cls: Vec<f32>,
    reg: Vec<f32>,
    /// The tensor it voxelized itself, where it did.
    input: Option<Vec<f32>>,
}

impl ReferenceNetwork {
    fn run(
        &mut self,
        points: &[[f32; 4]],
        bev: &[f32],
        tract: &Detector,
    ) -> anyhow::Result<ReferenceRun> {
        match self {
            ReferenceNetwork::Linked(ort) => {
                let (result, maps) = ort.detect_with_maps(points)?;
                let (cls, reg) = maps.into_parts();
                Ok(ReferenceRun {
                    kept: scored(&result.detections),
                    candidates: scored_candidates(ort.last_candidates()),
                    cls,
                    reg,
                    input: ort.last_input().map(|t| t.into_owned()),
                })
            }
            ReferenceNetwork::Served {
                server,
                input,
                candidates,
            } => {
                let shape = tract.config().input_shape;
                let tensor = ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&shape), bev.to_vec())?;
                let mut outputs = server.run(&[(input.as_str(), tensor)])?;
                let mut take = |name: &str| {
                    outputs
                        .remove(name)
                        .map(|a| a.iter().copied().collect::<Vec<f32>>())
                        .with_context(|| format!("no output {name}"))
                };
                let (cls, reg) = (take("cls")?, take("reg")?);
                pixor_runtime::Decoder::new(tract.config()).decode(
                    &cls,
                    &reg,
                    tract.score_threshold(),
                    candidates,
                )?;
                let boxes: Vec<pixor_geometry::BevBox> =
                    candidates.iter().map(|c| c.bbox).collect();
                let scores: Vec<f32> = candidates.iter().map(|c| c.score).collect();
                let kept = pixor_geometry::nms(&boxes, &scores, tract.nms_iou())?;
                let kept = kept
                    .into_iter()
                    .map(|i| ScoredBox::new(candidates[i].bbox, candidates[i].score as f64))
                    .collect();
                Ok(ReferenceRun {
                    kept,
                    candidates: scored_candidates(candidates),
                    cls,
                    reg,
                    input: None,
                })
            }
        }
    }
}

struct Pipelines {
    tract: Detector,
    reference: ReferenceNetwork,
    reference_name: String,
    graph_stages: Option<GraphStages>,
    voxels: VoxelReference,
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
    fn frame(&mut self, path: &Path) -> FrameReport {
        let mut report = FrameReport {
            frame: frame_name(path),
            path: path.display().to_string(),
            error: None,
            voxels: None,
            network: None,
            detections: None,
            graph_stages: None,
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
        let (ours, ours_maps) = match self.tract.detect_with_maps(&points) {
            Ok(r) => r,
            Err(e) => {
                report.error = Some(format!("network: tract: {e:#}"));
                report.failed_stages.push(Stage::Network);
                return report;
            }
        };
        let Pipelines {
            tract,
            reference,
            reference_name,
            graph_stages,
            voxels,
            fault,
        } = self;
        let mut ours_bev = tract.last_input().unwrap_or_default();
        let theirs = match reference.run(&points, &ours_bev, tract) {
            Ok(r) => r,
            Err(e) => {
                report.error = Some(format!("network: {reference_name}: {e:#}"));
                report.failed_stages.push(Stage::Network);
                return report;
            }
        };
        // Also checks the columns tract's stem read against the dense tensor onnxruntime read.
        let same_input = theirs
            .input
            .as_ref()
            .is_none_or(|input| same_bits(&ours_bev, input));
        let shape = tract.config().input_shape;
        let expected = match voxels.voxelize(path) {
            Ok(expected) => {
                if *fault == Some(Stage::Voxels) {
                    flip_first_occupied(ours_bev.to_mut());
                }
                report.voxels = Some(compare_voxels(&ours_bev, &expected, shape));
                Some(expected)
            }
            Err(e) => {
                report.error = Some(format!("voxels: {e:#}"));
                None
            }
        };
        let (mut ours_cls, ours_reg) = ours_maps.into_parts();
        if *fault == Some(Stage::Network) {
            perturb_peak(&mut ours_cls);
        }
        let (cls, reg) = (
            compare_map("cls", &ours_cls, &theirs.cls),
            compare_map("reg", &ours_reg, &theirs.reg),
        );
        let network_ok = same_input && cls.ok && reg.ok;
        report.network = Some(NetworkReport {
            same_input,
            cls,
            reg,
            ok: network_ok,
        });
        let mut ours_boxes = scored(&ours.detections);
        if *fault == Some(Stage::Detections) {
            shift_first_box(&mut ours_boxes);
        }
        let decisions = Decisions {
            score_threshold: tract.score_threshold() as f64,
            nms_iou: tract.nms_iou(),
            pre_nms_top_k: tract.config().pre_nms_top_k,
        };
        let ours_candidates = scored_candidates(tract.last_candidates());
        report.detections = Some(compare_detections(
            BoxSets {
                kept: &ours_boxes,
                candidates: &ours_candidates,
            },
            BoxSets {
                kept: &theirs.kept,
                candidates: &theirs.candidates,
            },
            &decisions,
        ));
        if let Some(stages) = graph_stages {
            report.graph_stages = Some(match &expected {
                Some(expected) => stages.check(
                    &points,
                    &ours_bev,
                    expected,
                    shape,
                    *fault == Some(Stage::GraphStages),
                ),
                None => {
                    graph_stages::StagesReport::failed("no voxelizer reference to compare with")
                }
            });
        }
        let verdicts = [
            (Stage::Voxels, report.voxels.as_ref().is_some_and(|v| v.ok)),
            (Stage::Network, network_ok),
            (
                Stage::Detections,
                report.detections.as_ref().is_some_and(|d| d.ok),
            ),
            (
                Stage::GraphStages,
                report.graph_stages.as_ref().is_none_or(|g| g.ok),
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
    // A missing onnxruntime library is the first thing to say.
    let ort_backend = (args.reference == LINKED_REFERENCE)
        .then(|| args.ort.backend())
        .transpose()?;
    let tract = crate::default_model::load_detector(model, &options(Backend::Tract))?;
    let voxels = VoxelReference::new(args.python.as_deref(), &tract.config().to_json())?;
    let voxel_reference = format!(
        "tools/voxelize_reference.py on {}",
        voxels.python().display()
    );
    let bytes = match model {
        Some(path) => std::fs::read(path).with_context(|| path.display().to_string())?,
        None => crate::default_model::BYTES.to_vec(),
    };
    let name = crate::default_model::display_name(model);
    let (stages, network) = pixor_runtime::network_of(&bytes, &name)?;
    let python = voxels.python().to_path_buf();
    let reference = match ort_backend {
        Some(backend) => ReferenceNetwork::Linked(Box::new(crate::default_model::load_detector(
            model,
            &options(backend),
        )?)),
        None => {
            let server = ModelServer::start(
                &python,
                &args.reference,
                args.adapters.as_deref(),
                &network,
                &[],
                args.threads,
            )
            .with_context(|| format!("{name}: the reference runtime"))?;
            let [input] = server.inputs() else {
                anyhow::bail!(
                    "{name}: the network has {} inputs, expected one",
                    server.inputs().len()
                );
            };
            ReferenceNetwork::Served {
                input: input.clone(),
                server: Box::new(server),
                candidates: Vec::new(),
            }
        }
    };
    let graph_stages = if stages.is_network_only() {
        None
    } else {
        Some(
            GraphStages::start(
                &python,
                (&args.reference, args.adapters.as_deref()),
                &bytes,
                stages,
                tract.config(),
                args.threads,
            )
            .with_context(|| format!("{name}: its stages in {}", args.reference))?,
        )
    };
    let mut pipelines = Pipelines {
        tract,
        reference,
        reference_name: args.reference.clone(),
        graph_stages,
        voxels,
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
        reference_runtime: args.reference.clone(),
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
