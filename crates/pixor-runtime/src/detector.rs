//! The embeddable detector: load a model once, then voxelize → network → decode → NMS per frame.

use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use pixor_config::DetectorConfig;
use pixor_geometry::BevBox;
use tract_onnx::prelude::*;

use crate::backends::tract::NetworkOutput;
use crate::backends::{Backend, Runner};
use crate::pipeline::decode::{Candidate, Decoder};
use crate::pipeline::voxelize::{VoxelStats, Voxelizer};
use crate::RuntimeError;

/// One detected car in the LiDAR frame: centre (m), yaw (rad, counter-clockwise from
/// +x, along l), width and length (m), score.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub w: f64,
    pub l: f64,
    pub score: f32,
}

impl Detection {
    pub fn bev_box(&self) -> BevBox {
        BevBox {
            x: self.x,
            y: self.y,
            yaw: self.yaw,
            w: self.w,
            l: self.l,
        }
    }
}

/// Wall time of each stage of one frame, as the paper reports them.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimings {
    pub voxelize: Duration,
    pub network: Duration,
    pub decode_nms: Duration,
}

impl StageTimings {
    pub fn total(&self) -> Duration {
        self.voxelize + self.network + self.decode_nms
    }
}

#[derive(Debug, Clone)]
pub struct FrameResult {
    pub detections: Vec<Detection>,
    pub voxel_stats: VoxelStats,
    pub timings: StageTimings,
    /// Candidates above the threshold before NMS (at most `pre_nms_top_k`).
    pub candidates: usize,
}

/// Overrides of the model's own settings.
#[derive(Debug, Clone, Default)]
pub struct DetectorOptions {
    /// Threads for every stage (voxelizer, sparse stem, network); 0 or 1 means one.
    pub threads: usize,
    pub backend: Backend,
    pub score_threshold: Option<f32>,
    pub nms_iou: Option<f32>,
    /// Run the graph exactly as exported: no stage derived from it (the sparse first
    /// convolution) replaces any of its nodes.
    pub plain_graph: bool,
}

pub struct Detector {
    config: DetectorConfig,
    voxelizer: Voxelizer,
    network: Runner,
    decoder: Decoder,
    /// The network input, written in place frame after frame (when the network reads a
    /// dense tensor; with a sparse stem it reads the voxelizer's columns and this stays `None`).
    bev: Option<Tensor>,
    /// Whether the voxelizer holds a frame's columns (the columns path's `last_input`).
    has_columns: bool,
    score_threshold: f32,
    nms_iou: f64,
    candidates: Vec<Candidate>,
    /// Where the voxelizer and the sparse stem run their parallel loops: `threads` of
    /// them, not rayon's global pool (one per core), so that `threads` means what it says.
    pool: Arc<rayon::ThreadPool>,
}

impl Detector {
    pub fn load(path: &Path, options: &DetectorOptions) -> Result<Self, RuntimeError> {
        let bytes = crate::graph::model::read_bytes(path)?;
        Self::from_bytes(&bytes, path, options)
    }

    /// As [`Self::load`], from the model's bytes; `path` names it in errors.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        options: &DetectorOptions,
    ) -> Result<Self, RuntimeError> {
        // Before the model: a mistyped kernel override is the caller's error, not the file's.
        crate::environment::check()?;
        let (config, proto) = crate::graph::model::check_bytes(bytes, path)?;
        let score_threshold = options.score_threshold.unwrap_or(config.score_threshold);
        let nms_iou = options.nms_iou.unwrap_or(config.nms_iou);
        for (name, v) in [
            ("score threshold", score_threshold),
            ("NMS IoU threshold", nms_iou),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(RuntimeError::Options(format!(
                    "the {name} {v} is not in [0, 1]"
                )));
            }
        }
        // The input tensor must fit in memory, or tract's optimizer itself may fail an
        // allocation for a grid-sized constant, which it does by panicking: probe first.
        let input_floats: usize = config.input_shape.iter().product();
        Vec::<f32>::new()
            .try_reserve_exact(input_floats)
            .map_err(|e| RuntimeError::Model {
                path: path.display().to_string(),
                reason: format!(
                    "cannot allocate the {:?} input tensor ({} MiB): {e}",
                    config.input_shape,
                    input_floats / (1 << 18)
                ),
            })?;
        // The network next: a graph that cannot take the configured input is refused
        // before the voxelizer allocates its per-cell scratch for that grid.
        let network = Runner::new(
            &options.backend,
            (&proto, bytes),
            &config,
            options.threads.max(1),
            options.plain_graph,
            path,
        )?;
        let voxelizer = Voxelizer::new(&config).map_err(|e| RuntimeError::Model {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let decoder = Decoder::new(&config);
        let nms_iou = nms_iou as f64;
        let threads = options.threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("pixor-{i}"))
            .build()
            .map_err(|e| RuntimeError::Options(format!("cannot start {threads} thread(s): {e}")))?;
        Ok(Detector {
            voxelizer,
            network,
            decoder,
            bev: None,
            has_columns: false,
            score_threshold,
            nms_iou,
            candidates: Vec::new(),
            config,
            pool: Arc::new(pool),
        })
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// How many of the graph's first convolutions run sparsely outside it (tract only,
    /// when the graph starts with the pattern and `plain_graph` is off; 0 otherwise).
    pub fn sparse_stem_layers(&self) -> usize {
        self.network.sparse_stem_layers()
    }

    /// How many of the graph's `Conv 1×1 or 3×3 → [BatchNorm] → [Add] → [Relu]` units and
    /// 3×3 stride-2 `ConvTranspose`s run as the runtime's own nodes inside tract's plan
    /// (tract only, `plain_graph` off).
    pub fn fused_conv_units(&self) -> usize {
        self.network.fused_conv_units()
    }

    /// The score threshold and NMS IoU threshold in effect (the model's, or the overrides).
    pub fn thresholds(&self) -> (f32, f64) {
        (self.score_threshold, self.nms_iou)
    }

    /// The last frame's candidates, the boxes NMS chose among, best first.
    pub fn last_candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The input tensor of the last frame (exactly what the network got, or, when the
    /// network reads the voxel columns, the dense tensor they stand for), if any.
    pub fn last_input(&self) -> Option<Cow<'_, [f32]>> {
        if self.network.reads_columns() {
            self.has_columns.then(|| {
                let mut bev = vec![0.0; self.voxelizer.tensor_len()];
                self.voxelizer.columns().write_into(&mut bev);
                Cow::Owned(bev)
            })
        } else {
            self.bev
                .as_ref()
                .map(|t| Cow::Borrowed(crate::backends::tract::plain_f32(t)))
        }
    }

    /// The reused input tensor, or a fresh zero one on the first frame (or after a
    /// failed run took it): the voxelizer accepts a zero buffer in any state.
    fn input_buffer(&mut self) -> Result<Tensor, RuntimeError> {
        match self.bev.take() {
            Some(t) => Ok(t),
            None => Tensor::zero::<f32>(&self.config.input_shape)
                .map_err(|e| RuntimeError::Network(format!("{e:#}"))),
        }
    }

    /// Detects cars in one sweep.
    pub fn detect(&mut self, points: &[[f32; 4]]) -> Result<FrameResult, RuntimeError> {
        self.detect_with_maps(points).map(|(result, _)| result)
    }

    /// As [`Self::detect`], also returning the network's output maps.
    pub fn detect_with_maps(
        &mut self,
        points: &[[f32; 4]],
    ) -> Result<(FrameResult, NetworkOutput), RuntimeError> {
        let pool = Arc::clone(&self.pool);
        pool.install(|| self.detect_in_pool(points))
    }

    fn detect_in_pool(
        &mut self,
        points: &[[f32; 4]],
    ) -> Result<(FrameResult, NetworkOutput), RuntimeError> {
        let t0 = Instant::now();
        let (voxel_stats, t1, maps) = if self.network.reads_columns() {
            self.has_columns = false;
            let stats = self.voxelizer.voxelize_columns(points)?;
            self.has_columns = true;
            let t1 = Instant::now();
            (
                stats,
                t1,
                self.network.run_columns(&self.voxelizer.columns())?,
            )
        } else {
            let mut bev = self.input_buffer()?;
            let stats = {
                let mut view = bev
                    .try_as_plain_ram_mut()
                    .map_err(|e| RuntimeError::Network(format!("{e:#}")))?;
                let slice = view
                    .as_slice_mut::<f32>()
                    .map_err(|e| RuntimeError::Network(format!("{e:#}")))?;
                self.voxelizer.voxelize(points, slice)?
            };
            let t1 = Instant::now();
            let (bev, maps) = self.network.run_dense(bev)?;
            self.bev = Some(bev);
            (stats, t1, maps)
        };
        let t2 = Instant::now();
        self.decoder.decode(
            maps.cls(),
            maps.reg(),
            self.score_threshold,
            &mut self.candidates,
        );
        let boxes: Vec<BevBox> = self.candidates.iter().map(|c| c.bbox).collect();
        let scores: Vec<f32> = self.candidates.iter().map(|c| c.score).collect();
        let kept = pixor_geometry::nms(&boxes, &scores, self.nms_iou)
            .map_err(|e| RuntimeError::Network(e.to_string()))?;
        let detections = kept
            .into_iter()
            .map(|i| {
                let c = &self.candidates[i];
                Detection {
                    x: c.bbox.x,
                    y: c.bbox.y,
                    yaw: c.bbox.yaw,
                    w: c.bbox.w,
                    l: c.bbox.l,
                    score: c.score,
                }
            })
            .collect();
        let t3 = Instant::now();
        let timings = StageTimings {
            voxelize: t1 - t0,
            network: t2 - t1,
            decode_nms: t3 - t2,
        };
        Ok((
            FrameResult {
                detections,
                voxel_stats,
                timings,
                candidates: self.candidates.len(),
            },
            maps,
        ))
    }
}
