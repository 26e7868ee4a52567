//! A self-contained export's own stages, run whole in the reference runtime on the
//! frame's points: its voxelizer's tensor against the numpy reference, its decoded
//! scores and boxes against the runtime's decoder applied to the same run's maps.

use std::path::Path;

use anyhow::Context;
use pixor_config::{DetectorConfig, Stages, BOXES_OUTPUT, POINTS_INPUT, SCORES_OUTPUT};
use pixor_runtime::{Candidate, Decoder};
use pixor_verify::{compare_voxels_allowing, VoxelReport};
use serde::Serialize;

use super::served::ModelServer;

/// Units in the last place of the mean reflectance a runtime without float64 is allowed:
/// its column sums accumulate a float32 rounding per point (README, "Self-contained
/// models", gives what OpenVINO's are).
pub const FLOAT32_RUNTIME_MEAN_ULPS: u32 = 32;
/// Metres (x, y, w, l) and radians (yaw): the graph decodes in float32, the runtime in
/// float64.
pub const DECODE_TOL: f64 = 1e-5;

/// The graph's decoded candidates against the runtime's decoder on the same maps.
#[derive(Debug, Serialize)]
pub struct DecodeReport {
    /// Rows compared: the graph's K.
    pub rows: usize,
    /// Every score equal bit for bit, in the same order.
    pub scores_equal: bool,
    /// Largest difference of x, y, yaw (around the circle), w, l.
    pub max_box_diff: f64,
    pub ok: bool,
}

/// What the stages inside the graph gave on one frame.
#[derive(Debug, Serialize)]
pub struct StagesReport {
    /// The graph's BEV tensor against the numpy reference (with a voxelizer inside).
    pub voxels: Option<VoxelReport>,
    /// With a decoder inside.
    pub decode: Option<DecodeReport>,
    /// Why the graph could not be run or compared.
    pub error: Option<String>,
    pub ok: bool,
}

impl StagesReport {
    pub fn failed(reason: impl Into<String>) -> Self {
        StagesReport {
            voxels: None,
            decode: None,
            error: Some(reason.into()),
            ok: false,
        }
    }
}

/// The whole graph served by the reference runtime, its inner tensors exposed.
pub struct GraphStages {
    server: ModelServer,
    stages: Stages,
    bev: String,
    decoder: Decoder,
    mean_ulps: u32,
    candidates: Vec<Candidate>,
}

fn yaw_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

impl GraphStages {
    /// Serves `model` (a self-contained export holding `stages`) in `runtime` (an
    /// adapter's name, see [`ModelServer::start`]).
    pub fn start(
        python: &Path,
        (runtime, adapters): (&str, Option<&Path>),
        model: &[u8],
        stages: Stages,
        config: &DetectorConfig,
        threads: u16,
    ) -> anyhow::Result<Self> {
        // The network's input keeps its name inside the graph: the plain export's.
        let (_, network) = pixor_runtime::network_of(model, "model")?;
        let plain = pixor_builder::onnx_read::decode(&network, Path::new("model"))?;
        let bev = plain
            .graph
            .as_ref()
            .and_then(|g| g.input.first())
            .map(|i| i.name.clone())
            .context("the network has no input")?;
        let mut expose: Vec<&str> = Vec::new();
        if stages.preprocess {
            expose.push(&bev);
        }
        if stages.decode {
            expose.extend(["cls", "reg"]);
        }
        let server = ModelServer::start(python, runtime, adapters, model, &expose, threads)?;
        let mean_ulps = if server.computes_float64() {
            0
        } else {
            FLOAT32_RUNTIME_MEAN_ULPS
        };
        Ok(GraphStages {
            server,
            stages,
            bev,
            decoder: Decoder::new(config),
            mean_ulps,
            candidates: Vec::new(),
        })
    }

    /// Runs the graph on `points` (or, without a voxelizer inside, on tract's tensor
    /// `bev`) and compares its stages; `expected` is the numpy reference's tensor.
    /// `fault` moves the graph's first box half a metre, to show the check catches it.
    pub fn check(
        &mut self,
        points: &[[f32; 4]],
        bev: &[f32],
        expected: &[f32],
        shape: [usize; 4],
        fault: bool,
    ) -> StagesReport {
        match self.try_check(points, bev, expected, shape, fault) {
            Ok(r) => r,
            Err(e) => StagesReport::failed(format!("{e:#}")),
        }
    }

    fn try_check(
        &mut self,
        points: &[[f32; 4]],
        bev: &[f32],
        expected: &[f32],
        shape: [usize; 4],
        fault: bool,
    ) -> anyhow::Result<StagesReport> {
        let feed = if self.stages.preprocess {
            let flat: Vec<f32> = points.iter().flatten().copied().collect();
            (
                POINTS_INPUT,
                ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[points.len(), 4]), flat)?,
            )
        } else {
            (
                self.bev.as_str(),
                ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&shape), bev.to_vec())?,
            )
        };
        let outputs = self.server.run(&[feed])?;
        let flat = |name: &str| -> anyhow::Result<Vec<f32>> {
            outputs
                .get(name)
                .map(|a| a.iter().copied().collect())
                .with_context(|| format!("the graph gave no {name}"))
        };
        let voxels = if self.stages.preprocess {
            Some(compare_voxels_allowing(
                &flat(&self.bev)?,
                expected,
                shape,
                self.mean_ulps,
            ))
        } else {
            None
        };
        let decode = if self.stages.decode {
            let (cls, reg) = (flat("cls")?, flat("reg")?);
            let (scores, mut boxes) = (flat(SCORES_OUTPUT)?, flat(BOXES_OUTPUT)?);
            if let (true, Some(x)) = (fault, boxes.first_mut()) {
                *x += 0.5;
            }
            self.decoder
                .decode(&cls, &reg, f32::NEG_INFINITY, &mut self.candidates)?;
            let rows = scores.len();
            let scores_equal = self.candidates.len() == rows
                && boxes.len() == 5 * rows
                && self
                    .candidates
                    .iter()
                    .zip(&scores)
                    .all(|(c, s)| c.score.to_bits() == s.to_bits());
            let max_box_diff = if scores_equal {
                self.candidates
                    .iter()
                    .zip(boxes.chunks_exact(5))
                    .map(|(c, b)| {
                        let b = b.iter().map(|&v| v as f64).collect::<Vec<f64>>();
                        [
                            (c.bbox.x - b[0]).abs(),
                            (c.bbox.y - b[1]).abs(),
                            yaw_gap(c.bbox.yaw, b[2]),
                            (c.bbox.w - b[3]).abs(),
                            (c.bbox.l - b[4]).abs(),
                        ]
                        .into_iter()
                        .fold(0.0, f64::max)
                    })
                    .fold(0.0, f64::max)
            } else {
                f64::INFINITY
            };
            Some(DecodeReport {
                rows,
                scores_equal,
                max_box_diff,
                ok: scores_equal && max_box_diff <= DECODE_TOL,
            })
        } else {
            None
        };
        let ok = voxels.as_ref().is_none_or(|v| v.ok) && decode.as_ref().is_none_or(|d| d.ok);
        Ok(StagesReport {
            voxels,
            decode,
            error: None,
            ok,
        })
    }
}
