//! The embeddable detector: load a model once, then voxelize → network → decode → NMS per frame.

use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use pixor_config::DetectorConfig;
use pixor_geometry::BevBox;
use tract_linalg::multithread::Executor;
use tract_onnx::prelude::Tensor;

use crate::backends::{Backend, NetworkOutput, ProfileInput, Runner, Setup};
use crate::error::{ModelError, ModelErrorKind, NetworkError, OptionsError, RuntimeError};
use crate::options::{DetectorOptions, Kernels, Threads};
use crate::pipeline::decode::{Candidate, Decoder};
use crate::pipeline::voxelize::{VoxelStats, Voxelizer};
use crate::profile::NetworkProfile;

/// How errors name a model loaded from bytes without a name.
const UNNAMED: &str = "<model bytes>";

/// One detected car in the LiDAR frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// Centre along x, metres.
    pub x: f64,
    /// Centre along y, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from +x, along the length `l`.
    pub yaw: f64,
    /// Width, metres.
    pub w: f64,
    /// Length, metres.
    pub l: f64,
    /// The network's score, in `[0, 1]`.
    pub score: f32,
}

impl Detection {
    /// The oriented box, without its score.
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageTimings {
    /// Points to the network's input (the occupied columns, or the dense tensor).
    pub voxelize: Duration,
    /// The network, the sparse stem included.
    pub network: Duration,
    /// Decoding the maps and oriented NMS.
    pub decode_nms: Duration,
}

impl StageTimings {
    /// The three stages together.
    pub fn total(&self) -> Duration {
        self.voxelize + self.network + self.decode_nms
    }
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// The cars NMS kept, best first.
    pub detections: Vec<Detection>,
    /// What became of the frame's points.
    pub voxel_stats: VoxelStats,
    /// Time per stage.
    pub timings: StageTimings,
    /// Candidates above the threshold before NMS (at most `pre_nms_top_k`).
    pub candidates: usize,
}

/// What the runtime derived from the graph when it loaded it (tract backend).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GraphSummary {
    /// The graph's first convolution units computed sparsely ahead of tract's plan
    /// (0, 1 or 2).
    pub sparse_stem_layers: usize,
    /// `Conv 1×1 or 3×3 → [BatchNorm] → [Add] → [Relu]` units run as the runtime's nodes.
    pub fused_convs: usize,
    /// 3×3 stride-2 `ConvTranspose`s run as the runtime's nodes.
    pub fused_deconvs: usize,
}

/// A loaded model, ready to detect cars in sweep after sweep.
///
/// Loading parses and checks the ONNX file against its `pixor.config`, derives the
/// sparse stem and fused units from the graph (tract) or builds a session
/// (onnxruntime), and allocates the voxelizer's per-cell scratch and the network's input
/// (for the paper's 800 × 700 grid, some hundreds of MB in all): the expensive step.
/// A frame then allocates no more than its growth. A detector is `Send`, not `Sync`:
/// each thread that detects needs its own, or a lock.
///
/// The crate's documentation opens with an example.
pub struct Detector {
    config: DetectorConfig,
    name: String,
    voxelizer: Voxelizer,
    network: Runner,
    decoder: Decoder,
    backend: Backend,
    kernels: Kernels,
    /// The network input, written in place frame after frame (when the network reads a
    /// dense tensor; with a sparse stem it reads the voxelizer's columns and this stays `None`).
    bev: Option<Tensor>,
    /// Whether the voxelizer holds a frame's columns (the columns path's `last_input`).
    has_columns: bool,
    score_threshold: f32,
    nms_iou: f64,
    candidates: Vec<Candidate>,
    /// The one pool every stage runs on: the voxelizer and the stem through
    /// `install`, tract's matrix products and the fused nodes through its executor.
    pool: Arc<rayon::ThreadPool>,
}

impl Detector {
    /// Loads the model at `path` (an `.onnx` file `pixor export` wrote); errors name the path.
    pub fn load(path: impl AsRef<Path>, options: &DetectorOptions) -> Result<Self, RuntimeError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let bytes =
            std::fs::read(path).map_err(|e| ModelError::new(&name, ModelErrorKind::Read(e)))?;
        Self::from_bytes_named(&bytes, &name, options)
    }

    /// As [`Self::load`], from the model's bytes; errors name it `<model bytes>`.
    pub fn from_bytes(bytes: &[u8], options: &DetectorOptions) -> Result<Self, RuntimeError> {
        Self::from_bytes_named(bytes, UNNAMED, options)
    }

    /// As [`Self::from_bytes`], with `name` naming the model in errors.
    pub fn from_bytes_named(
        bytes: &[u8],
        name: &str,
        options: &DetectorOptions,
    ) -> Result<Self, RuntimeError> {
        // The caller's mistakes before the file's: options first.
        let kernels = options.kernels.resolve()?;
        let (pool, threads) = thread_pool(&options.threads)?;
        let model_error = |kind| ModelError::new(name, kind);
        let crate::graph::model::CheckedModel {
            config,
            proto,
            network_bytes,
            ..
        } = crate::graph::model::check_bytes(bytes).map_err(model_error)?;
        let bytes = network_bytes.as_deref().unwrap_or(bytes);
        let score_threshold = options.score_threshold.unwrap_or(config.score_threshold);
        let nms_iou = options.nms_iou.unwrap_or(config.nms_iou);
        for (what, value) in [
            ("score threshold", score_threshold),
            ("NMS IoU threshold", nms_iou),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(OptionsError::Threshold { name: what, value }.into());
            }
        }
        // The input tensor must fit in memory, or tract's optimizer itself may fail an
        // allocation for a grid-sized constant, which it does by panicking: probe first.
        let input_floats: usize = config.input_shape.iter().product();
        Vec::<f32>::new()
            .try_reserve_exact(input_floats)
            .map_err(|_| {
                model_error(ModelErrorKind::Allocation {
                    what: "the input tensor",
                    shape: config.input_shape.to_vec(),
                    mib: input_floats >> 18,
                })
            })?;
        // The network next: a graph that cannot take the configured input is refused
        // before the voxelizer allocates its per-cell scratch for that grid.
        let executor = if threads > 1 {
            Executor::MultiThread(Arc::clone(&pool))
        } else {
            Executor::SingleThread
        };
        let setup = Setup {
            isa: kernels,
            graph: options.graph,
            threads,
            executor,
            name,
        };
        let network = Runner::new(&options.backend, (&proto, bytes), &config, setup)?;
        let voxelizer = Voxelizer::new(&config, kernels)
            .map_err(|e| model_error(ModelErrorKind::Voxelizer(e)))?;
        Ok(Detector {
            decoder: Decoder::new(&config),
            voxelizer,
            network,
            backend: options.backend.clone(),
            kernels,
            bev: None,
            has_columns: false,
            score_threshold,
            nms_iou: nms_iou as f64,
            candidates: Vec::new(),
            name: name.to_string(),
            config,
            pool,
        })
    }

    /// The model's `pixor.config`: grid, channels, decoding constants.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// How errors name the model: its path, or the name given with its bytes.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The backend computing the network.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// The kernel path the runtime's own kernels run (never [`Kernels::Auto`]).
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// Worker threads of the detector's pool.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// What the runtime derived from the graph (all zero on onnxruntime or for
    /// [`crate::GraphMode::AsExported`]; the fused counts also depend on the kernel path).
    pub fn graph_summary(&self) -> GraphSummary {
        let derived = self.network.derived();
        GraphSummary {
            sparse_stem_layers: derived.stem_layers,
            fused_convs: derived.spliced.convs,
            fused_deconvs: derived.spliced.deconvs,
        }
    }

    /// The score threshold in effect (the model's, or the override).
    pub fn score_threshold(&self) -> f32 {
        self.score_threshold
    }

    /// The NMS IoU threshold in effect (the model's, or the override).
    pub fn nms_iou(&self) -> f64 {
        self.nms_iou
    }

    /// The last frame's candidates, the boxes NMS chose among, best first.
    pub fn last_candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The input tensor of the last frame (exactly what the network got, or, when the
    /// network reads the voxel columns, the dense tensor they stand for, built here: a
    /// tensor-sized allocation), if a frame ran.
    pub fn last_input(&self) -> Option<Cow<'_, [f32]>> {
        if self.network.reads_columns() {
            self.has_columns.then(|| {
                let mut bev = vec![0.0; self.voxelizer.tensor_len()];
                let written = self.voxelizer.columns().write_into(&mut bev);
                debug_assert!(written.is_ok(), "a tensor of the voxelizer's own length");
                Cow::Owned(bev)
            })
        } else {
            self.bev
                .as_ref()
                .map(|t| Cow::Borrowed(crate::backends::tract::plain_f32(t)))
        }
    }

    /// Detects cars in one sweep of `[x, y, z, reflectance]` points (the LiDAR frame).
    /// A bad frame (too many points, an allocation the frame needs) is an error that
    /// leaves the detector usable for the next one.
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

    /// Runs the network alone on `bev`, a dense input tensor of the model's input shape
    /// (NCHW, [`DetectorConfig::input_shape`]) the caller made, through the same path
    /// frames take: with a sparse stem, its cells holding any non-zero value are the
    /// occupied ones. Refuses another length ([`NetworkError::InputLength`]).
    pub fn run_network(&mut self, bev: &[f32]) -> Result<NetworkOutput, RuntimeError> {
        self.check_input_length(bev)?;
        let shape = self.config.input_shape;
        let pool = Arc::clone(&self.pool);
        Ok(pool.install(|| self.network.run_given(bev, shape))?)
    }

    /// Times every node of the network on `points` over `runs` runs (tract only): the
    /// sparse stem as one node, then each node of tract's plan, fused ones included.
    /// Timing each node adds to the total; use the shares.
    pub fn profile_network(
        &mut self,
        points: &[[f32; 4]],
        runs: usize,
    ) -> Result<NetworkProfile, RuntimeError> {
        let pool = Arc::clone(&self.pool);
        let shape = self.config.input_shape;
        pool.install(|| {
            if self.network.reads_columns() {
                self.has_columns = false;
                self.voxelizer.voxelize_columns(points)?;
                self.has_columns = true;
                let columns = self.voxelizer.columns();
                return Ok(self
                    .network
                    .profile(ProfileInput::Columns(&columns), shape, runs)?);
            }
            let mut bev = self.voxelizer.tensor()?;
            self.voxelizer.voxelize(points, &mut bev)?;
            Ok(self
                .network
                .profile(ProfileInput::Dense(bev.as_slice()), shape, runs)?)
        })
    }

    fn check_input_length(&self, bev: &[f32]) -> Result<(), NetworkError> {
        let expected: usize = self.config.input_shape.iter().product();
        if bev.len() == expected {
            return Ok(());
        }
        Err(NetworkError::InputLength {
            actual: bev.len(),
            expected,
            shape: self.config.input_shape,
        })
    }

    /// The reused input tensor, or a fresh zero one on the first frame (or after a
    /// failed run took it): the voxelizer accepts a zero buffer in any state.
    fn input_buffer(&mut self) -> Result<Tensor, NetworkError> {
        match self.bev.take() {
            Some(t) => Ok(t),
            None => {
                crate::backends::tract::zero_tensor(&self.config.input_shape, "the input tensor")
            }
        }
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
            let voxelizer = &mut self.voxelizer;
            let stats = crate::backends::tract::write_f32(&mut bev, |slice| {
                voxelizer.voxelize_into(points, slice)
            })??;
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
        )?;
        let boxes: Vec<BevBox> = self.candidates.iter().map(|c| c.bbox).collect();
        let scores: Vec<f32> = self.candidates.iter().map(|c| c.score).collect();
        let kept = pixor_geometry::nms(&boxes, &scores, self.nms_iou)?;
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

/// The detector's pool and its size: one of its own, or the caller's.
fn thread_pool(threads: &Threads) -> Result<(Arc<rayon::ThreadPool>, usize), OptionsError> {
    match threads {
        Threads::Count(0) => Err(OptionsError::ZeroThreads),
        &Threads::Count(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .thread_name(|i| format!("pixor-{i}"))
                .build()
                .map_err(|e| OptionsError::ThreadPool {
                    threads: n,
                    reason: e.to_string(),
                })?;
            Ok((Arc::new(pool), n))
        }
        Threads::Pool(pool) => Ok((Arc::clone(pool), pool.current_num_threads())),
    }
}

// A detector moves between threads (a worker pool hands it over); the compiler holds it.
const _: fn() = || {
    fn send<T: Send>() {}
    send::<Detector>();
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::options::GraphMode;

    fn golden() -> Vec<u8> {
        std::fs::read(pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")).unwrap()
    }

    #[test]
    fn one_pool_of_the_threads_asked_for_runs_every_stage() {
        let options = DetectorOptions::default().with_threads(3);
        let detector = Detector::from_bytes(&golden(), &options).unwrap();
        assert_eq!(detector.threads(), 3);
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap(),
        );
        let options = DetectorOptions::default().with_pool(Arc::clone(&pool));
        let mut detector = Detector::from_bytes(&golden(), &options).unwrap();
        assert_eq!(detector.threads(), 2);
        assert!(
            Arc::ptr_eq(&detector.pool, &pool),
            "the caller's pool itself"
        );
        // Its stages run on the caller's pool: the frame's work sees two threads.
        let seen = detector.pool.install(rayon::current_num_threads);
        assert_eq!(seen, 2);
        detector.detect(&[[1.0, 0.0, -1.0, 0.5]]).unwrap();
        assert!(matches!(
            Detector::from_bytes(&golden(), &DetectorOptions::default().with_threads(0)),
            Err(RuntimeError::Options(OptionsError::ZeroThreads))
        ));
    }

    #[test]
    fn bad_options_are_refused_before_the_model_and_name_what_is_wrong() {
        let options = DetectorOptions::default().with_score_threshold(1.5);
        let e = Detector::from_bytes(&golden(), &options).err().unwrap();
        assert_eq!(e.to_string(), "the score threshold 1.5 is not in [0, 1]");
        let e = Detector::from_bytes_named(b"not onnx", "m.onnx", &DetectorOptions::default())
            .err()
            .unwrap();
        let RuntimeError::Model(ModelError {
            model,
            kind: ModelErrorKind::NotOnnx { .. },
        }) = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!(model, "m.onnx");
        assert!(
            e.to_string().starts_with("m.onnx: not an ONNX model"),
            "{e}"
        );
        let missing = Kernels::PATHS.into_iter().find(|k| !k.runs_here());
        if let Some(k) = missing {
            let options = DetectorOptions::default().with_kernels(k);
            let e = Detector::from_bytes(&golden(), &options).err().unwrap();
            assert!(
                matches!(e, RuntimeError::Options(OptionsError::Kernels { requested, .. }) if requested == k)
            );
        }
    }

    #[test]
    fn a_dense_input_of_the_wrong_length_is_refused() {
        let mut detector = Detector::from_bytes(&golden(), &DetectorOptions::default()).unwrap();
        let len: usize = detector.config().input_shape.iter().product();
        for graph in [GraphMode::Optimized, GraphMode::AsExported] {
            let options = DetectorOptions::default().with_graph(graph);
            detector = Detector::from_bytes(&golden(), &options).unwrap();
            let e = detector.run_network(&vec![0.0; len - 1]).unwrap_err();
            assert!(
                matches!(e, RuntimeError::Network(NetworkError::InputLength { actual, expected, .. }) if actual == len - 1 && expected == len),
                "{e}"
            );
        }
    }
}
