//! `pixor.Detector`: a loaded model that detects cars in sweep after sweep.
//!
//! Three things a Python process does to an object that a Rust one does not, and how they
//! are met here:
//! - threads: every frame runs with the GIL released, behind a lock of the detector's own
//!   (a `Detector` is `Send`, not `Sync`), so other Python threads run meanwhile;
//! - pickling (multiprocessing, Ray, Spark): a detector is rebuilt from what it was made
//!   of, the model's bytes and the options as given (`"auto"` kernels pick again there);
//! - `fork`: the rayon pool of a detector made before the fork has no threads in the
//!   child, so a detector that finds its process id changed builds itself again from the
//!   kept bytes, leaving the old one untouched.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use pixor_runtime::{DetectorOptions, FrameResult, Kernels, RuntimeError, StageTimings};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyDict, PyTuple, PyType};

use crate::{arrays, default_model, errors};

/// The model a detector was made from: what pickling ships and a forked child reloads.
#[derive(Clone)]
enum ModelSource {
    /// The built-in default.
    BuiltIn,
    /// A file's bytes, named by its path in errors, as `pixor detect --model` names it.
    File { bytes: Arc<[u8]>, name: String },
    /// Bytes the caller gave.
    Bytes(Arc<[u8]>),
}

impl ModelSource {
    fn bytes(&self) -> &[u8] {
        match self {
            ModelSource::BuiltIn => default_model::BYTES,
            ModelSource::File { bytes, .. } | ModelSource::Bytes(bytes) => bytes,
        }
    }

    /// How errors and `repr` name the model; `None` for bare bytes (the runtime's
    /// `<model bytes>`).
    fn name(&self) -> Option<&str> {
        match self {
            ModelSource::BuiltIn => Some(default_model::NAME),
            ModelSource::File { name, .. } => Some(name),
            ModelSource::Bytes(_) => None,
        }
    }

    fn load(&self, options: &DetectorOptions) -> Result<pixor_runtime::Detector, RuntimeError> {
        match self.name() {
            Some(name) => pixor_runtime::Detector::from_bytes_named(self.bytes(), name, options),
            None => pixor_runtime::Detector::from_bytes(self.bytes(), options),
        }
    }
}

/// The options as the caller gave them: what a pickle carries.
#[derive(Clone)]
struct Options {
    threads: usize,
    score_threshold: Option<f32>,
    nms_iou: Option<f32>,
    kernels: Kernels,
}

/// The options as a pickle carries them: threads, score threshold, NMS IoU, kernels.
type PickledOptions = (usize, Option<f32>, Option<f32>, String);

impl Options {
    fn new(
        threads: usize,
        score_threshold: Option<f32>,
        nms_iou: Option<f32>,
        kernels: &str,
    ) -> PyResult<Self> {
        let kernels: Kernels = kernels
            .parse()
            .map_err(|e: pixor_runtime::UnknownKernels| PyValueError::new_err(e.to_string()))?;
        Ok(Options {
            threads,
            score_threshold,
            nms_iou,
            kernels,
        })
    }

    fn runtime(&self) -> DetectorOptions {
        let mut options = DetectorOptions::default()
            .with_threads(self.threads)
            .with_kernels(self.kernels);
        options.score_threshold = self.score_threshold;
        options.nms_iou = self.nms_iou;
        options
    }
}

/// The runtime's detector and the process it was built in.
struct Loaded {
    /// `None` after a panic interrupted a frame: rebuilt before the next one.
    detector: Option<pixor_runtime::Detector>,
    pid: u32,
}

/// Loads ``model`` (a path, the bytes of an ``.onnx`` file, or None for the built-in
/// ``models/pixor-sim.onnx``) to detect cars in LiDAR sweeps.
///
/// ``threads`` workers run every stage; ``score_threshold`` and ``nms_iou`` override the
/// model's thresholds; ``kernels`` forces an instruction set for the runtime's kernels
/// (``"auto"``, ``"avx512"``, ``"avx2"``, ``"neon"`` or ``"portable"``).
///
/// A detector may be shared by threads (frames run one at a time, with the GIL
/// released), pickled (it is rebuilt from the model's bytes and these options) and used
/// after ``os.fork`` (the child rebuilds it on its first frame). Forking while another
/// thread runs a frame on it is not supported.
///
/// Raises OSError for a model file that cannot be read, ModelError for one that cannot be
/// loaded, ValueError for options out of range or kernels this CPU lacks; messages are
/// the lines ``pixor detect`` prints.
#[pyclass(module = "pixor", name = "Detector", frozen)]
pub struct Detector {
    model: ModelSource,
    options: Options,
    loaded: Mutex<Loaded>,
    /// The last frame's stage times, apart from `loaded` so that reading them never waits
    /// for a frame.
    timings: Mutex<Option<StageTimings>>,
    /// Fixed at load time and the same after a rebuild (same bytes, options and CPU).
    config_json: String,
    kernels_resolved: Kernels,
    threads_resolved: usize,
    score_threshold: f32,
    nms_iou: f64,
}

impl Detector {
    fn build(py: Python<'_>, model: ModelSource, options: Options) -> PyResult<Self> {
        let runtime_options = options.runtime();
        let detector = py
            .detach(|| errors::guarded(|| model.load(&runtime_options)))?
            .map_err(|e| errors::runtime(&e, None))?;
        let config_json = serde_json::to_string(detector.config())
            .map_err(|e| PyValueError::new_err(format!("pixor.config: {e}")))?;
        Ok(Detector {
            config_json,
            kernels_resolved: detector.kernels(),
            threads_resolved: detector.threads(),
            score_threshold: detector.score_threshold(),
            nms_iou: detector.nms_iou(),
            loaded: Mutex::new(Loaded {
                detector: Some(detector),
                pid: std::process::id(),
            }),
            timings: Mutex::new(None),
            model,
            options,
        })
    }

    /// Runs `frame` on the runtime's detector with the GIL released, first rebuilding it
    /// in a forked child or after a panic. `context` (a file) starts a failed frame's
    /// message.
    fn run<'py, T: Send>(
        &self,
        py: Python<'py>,
        context: Option<&str>,
        frame: impl FnOnce(&mut pixor_runtime::Detector) -> Result<T, FrameFailure> + Send,
    ) -> PyResult<T> {
        py.detach(|| {
            let mut loaded = lock(&self.loaded);
            let pid = std::process::id();
            if loaded.pid != pid {
                // Its pool's threads stayed in the parent: dropping it could wait on them.
                std::mem::forget(loaded.detector.take());
                loaded.pid = pid;
            }
            let detector = match &mut loaded.detector {
                Some(detector) => detector,
                slot @ None => {
                    let options = self.options.runtime();
                    let rebuilt = errors::guarded(|| self.model.load(&options))?
                        .map_err(|e| errors::runtime(&e, None))?;
                    slot.insert(rebuilt)
                }
            };
            match catch_unwind(AssertUnwindSafe(|| frame(detector))) {
                Ok(result) => result.map_err(|f| f.into_py(context)),
                Err(payload) => {
                    // A frame cut short may leave the detector's buffers half-written.
                    loaded.detector = None;
                    Err(errors::panic(payload.as_ref()))
                }
            }
        })
    }

    fn record(&self, result: &FrameResult) {
        *lock(&self.timings) = Some(result.timings);
    }
}

/// Why a frame failed, before it becomes a Python exception (which needs the GIL).
enum FrameFailure {
    Runtime(RuntimeError),
    Kitti(pixor_kitti::KittiError),
}

impl FrameFailure {
    fn into_py(self, context: Option<&str>) -> PyErr {
        match self {
            FrameFailure::Runtime(e) => errors::runtime(&e, context),
            FrameFailure::Kitti(e) => errors::kitti(e),
        }
    }
}

/// The lock, also when a panic elsewhere poisoned it: what it guards is rebuilt on demand.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A `model` argument as a source: bytes-like, a path, or None.
fn model_source(py: Python<'_>, model: Option<&Bound<'_, PyAny>>) -> PyResult<ModelSource> {
    let Some(model) = model else {
        return Ok(ModelSource::BuiltIn);
    };
    if let Ok(bytes) = model.cast::<PyBytes>() {
        return Ok(ModelSource::Bytes(Arc::from(bytes.as_bytes())));
    }
    if let Ok(bytes) = model.cast::<PyByteArray>() {
        return Ok(ModelSource::Bytes(Arc::from(bytes.to_vec())));
    }
    let Ok(path) = model.extract::<PathBuf>() else {
        let given = model.get_type().name()?;
        return Err(PyTypeError::new_err(format!(
            "model must be a path (str or os.PathLike), the bytes of an .onnx file, or None \
             for the built-in model; got {given}"
        )));
    };
    let name = path.display().to_string();
    let bytes = py.detach(|| std::fs::read(&path)).map_err(|e| {
        // The runtime's own message for a model it cannot read: `<path>: <reason>`.
        let io = RuntimeError::from(pixor_runtime::ModelError {
            model: name.clone(),
            kind: pixor_runtime::ModelErrorKind::Read(e),
        });
        errors::runtime(&io, None)
    })?;
    Ok(ModelSource::File {
        bytes: Arc::from(bytes),
        name,
    })
}

fn timings_dict<'py>(py: Python<'py>, t: &StageTimings) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("voxelize", t.voxelize.as_secs_f64())?;
    dict.set_item("network", t.network.as_secs_f64())?;
    dict.set_item("decode_nms", t.decode_nms.as_secs_f64())?;
    dict.set_item("total", t.total().as_secs_f64())?;
    Ok(dict)
}

#[pymethods]
impl Detector {
    #[new]
    #[pyo3(signature = (model=None, *, threads=1, score_threshold=None, nms_iou=None, kernels="auto"))]
    fn new(
        py: Python<'_>,
        model: Option<&Bound<'_, PyAny>>,
        threads: usize,
        score_threshold: Option<f32>,
        nms_iou: Option<f32>,
        kernels: &str,
    ) -> PyResult<Self> {
        let options = Options::new(threads, score_threshold, nms_iou, kernels)?;
        Self::build(py, model_source(py, model)?, options)
    }

    /// Rebuilds a pickled detector (``__reduce__``'s constructor; a class method, so that
    /// pickle finds it through the class).
    #[classmethod]
    fn _unpickle(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        model: Option<&Bound<'_, PyBytes>>,
        name: Option<String>,
        options: PickledOptions,
    ) -> PyResult<Self> {
        let source = match (model, name) {
            (None, _) => ModelSource::BuiltIn,
            (Some(bytes), Some(name)) => ModelSource::File {
                bytes: Arc::from(bytes.as_bytes()),
                name,
            },
            (Some(bytes), None) => ModelSource::Bytes(Arc::from(bytes.as_bytes())),
        };
        let (threads, score_threshold, nms_iou, kernels) = options;
        let options = Options::new(threads, score_threshold, nms_iou, &kernels)?;
        Self::build(py, source, options)
    }

    /// How pickle ships a detector: the model's bytes (none for the built-in model, which
    /// every ``pixor`` carries) and the options as given.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let this = slf.get();
        let (bytes, name) = match &this.model {
            ModelSource::BuiltIn => (None, None),
            ModelSource::File { bytes, name } => (Some(PyBytes::new(py, bytes)), Some(name)),
            ModelSource::Bytes(bytes) => (Some(PyBytes::new(py, bytes)), None),
        };
        let o = &this.options;
        let options = (o.threads, o.score_threshold, o.nms_iou, o.kernels.name());
        let args = (bytes, name, options);
        let constructor = slf.get_type().getattr("_unpickle")?;
        PyTuple::new(py, [constructor, args.into_pyobject(py)?.into_any()])
    }

    /// Detects cars in one sweep: ``points`` a float32 array of shape (N, 4) (x, y, z,
    /// reflectance in the LiDAR frame), read in place when C-contiguous (do not write to
    /// it from another thread meanwhile), copied once otherwise.
    ///
    /// Returns a numpy structured array, best first, with fields x, y, yaw, w, l
    /// (float64: metres, radians counter-clockwise from +x, l along the heading) and
    /// score (float32): the numbers ``pixor detect`` writes. Raises ValueError for other
    /// dtypes or shapes, FrameError for a frame the detector refuses.
    fn detect<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let points = arrays::from_numpy(points)?;
        let slice = points.as_slice();
        let result = self.run(py, None, |detector| {
            detector.detect(slice).map_err(FrameFailure::Runtime)
        })?;
        self.record(&result);
        arrays::detections_to_numpy(py, &result.detections)
    }

    /// Reads the KITTI velodyne ``.bin`` file at ``path`` and detects cars in it, as
    /// ``pixor detect`` does for one file: the same result as
    /// ``detect(read_velodyne(path))``, errors naming the file.
    fn detect_file<'py>(&self, py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyAny>> {
        let context = path.display().to_string();
        let result = self.run(py, Some(&context), |detector| {
            let points = pixor_kitti::read_velodyne(&path).map_err(FrameFailure::Kitti)?;
            detector.detect(&points).map_err(FrameFailure::Runtime)
        })?;
        self.record(&result);
        arrays::detections_to_numpy(py, &result.detections)
    }

    /// The last frame's wall time per stage in seconds (``voxelize``, ``network``,
    /// ``decode_nms`` and their ``total``), or None before the first frame.
    #[getter]
    fn last_timings<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let timings = *lock(&self.timings);
        timings.map(|t| timings_dict(py, &t)).transpose()
    }

    /// The model's ``pixor.config`` (ROI, resolution, channel layout, decoding constants,
    /// thresholds) as a new dict.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.config_json.as_str(),))
    }

    /// Worker threads of the detector's pool.
    #[getter]
    fn threads(&self) -> usize {
        self.threads_resolved
    }

    /// The kernel path that runs (never ``"auto"``): ``"avx512"``, ``"avx2"``, ``"neon"``
    /// or ``"portable"``.
    #[getter]
    fn kernels(&self) -> &'static str {
        self.kernels_resolved.name()
    }

    /// The score threshold in effect (the model's, or the override).
    #[getter]
    fn score_threshold(&self) -> f32 {
        self.score_threshold
    }

    /// The NMS IoU threshold in effect (the model's, or the override).
    #[getter]
    fn nms_iou(&self) -> f64 {
        self.nms_iou
    }

    /// How errors name the model: its path, ``models/pixor-sim.onnx (built in)``, or
    /// ``<model bytes>``.
    #[getter]
    fn model_name(&self) -> &str {
        self.model.name().unwrap_or("<model bytes>")
    }

    /// The numpy dtype of ``detect``'s result.
    #[classattr]
    fn dtype(py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::detections_dtype(py).map(Bound::unbind)
    }

    fn __repr__(&self) -> String {
        format!(
            "Detector(model={:?}, threads={}, kernels={:?})",
            self.model_name(),
            self.threads_resolved,
            self.kernels_resolved.name()
        )
    }
}
