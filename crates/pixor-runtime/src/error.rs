//! The runtime's errors: one enum per stage, one variant per way it fails, facts as fields.
//!
//! Every message is one line that names what failed (the model, the option, the map)
//! and the values involved, so that a command-line front can print it as it is.

use std::path::PathBuf;

use pixor_config::ConfigError;

use crate::options::Kernels;
use crate::pipeline::voxelize::VoxelizeError;

/// Any error and its causes as the one line the toolchain's fronts print (the `pixor`
/// command, the C API's last error, the Python exceptions): each cause whose text the
/// line does not hold yet, joined by `: `, and control characters escaped, since text
/// quoted from a file (a tensor name, a TOML value) may hold newlines.
pub fn one_line(error: &dyn std::error::Error) -> String {
    let mut line = String::new();
    let mut cause = Some(error);
    while let Some(e) = cause {
        let text = e.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
        cause = e.source();
    }
    line.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Anything a [`crate::Detector`] can fail at.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The model cannot be loaded.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The options cannot be honoured on this machine or build.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// A frame cannot be voxelized.
    #[error(transparent)]
    Voxelize(#[from] VoxelizeError),
    /// The network failed on a frame.
    #[error(transparent)]
    Network(#[from] NetworkError),
    /// The network's maps cannot be decoded.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// Non-maximum suppression refused the candidates.
    #[error("NMS: {0}")]
    Nms(#[from] pixor_geometry::NmsError),
}

/// A model that cannot be loaded: which one, and why.
#[derive(Debug, thiserror::Error)]
#[error("{model}: {kind}")]
pub struct ModelError {
    /// The model as messages name it: its path, or the name given with its bytes.
    pub model: String,
    /// What is wrong with it.
    pub kind: ModelErrorKind,
}

impl ModelError {
    pub(crate) fn new(model: &str, kind: ModelErrorKind) -> Self {
        ModelError {
            model: model.to_string(),
            kind,
        }
    }
}

/// Why a model cannot be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelErrorKind {
    /// The file cannot be read.
    #[error("{0}")]
    Read(#[source] std::io::Error),
    /// The bytes are not an ONNX protobuf.
    #[error("not an ONNX model: {reason}")]
    NotOnnx {
        /// The protobuf decoder's reason.
        reason: String,
    },
    /// The `pixor.config` metadata is missing or invalid.
    #[error("{0}")]
    Config(#[source] ConfigError),
    /// The model holds no graph.
    #[error("the model has no graph")]
    NoGraph,
    /// The graph has other than one (non-initializer) input.
    #[error("the graph has {found} inputs, PIXOR has one")]
    InputCount {
        /// How many it has.
        found: usize,
    },
    /// A graph input or output is not a tensor.
    #[error("{name} is not a tensor")]
    NotTensor {
        /// The value's name.
        name: String,
    },
    /// A graph input or output is not float32.
    #[error("{name} is not float32")]
    NotFloat {
        /// The value's name.
        name: String,
    },
    /// A graph input or output has a symbolic dimension.
    #[error("{name} has a symbolic dimension; PIXOR models are static")]
    SymbolicDimension {
        /// The value's name.
        name: String,
    },
    /// The declared input shape is not `pixor.config`'s `input_shape`.
    #[error("the graph's input shape {declared:?} disagrees with pixor.config's input_shape {expected:?}")]
    InputShape {
        /// The graph's declaration.
        declared: Vec<i64>,
        /// What `pixor.config` says.
        expected: Vec<i64>,
    },
    /// The outputs are not `cls` then `reg`.
    #[error("the graph's outputs are {found:?}, PIXOR's are [\"cls\", \"reg\"]")]
    OutputNames {
        /// The graph's output names, in order.
        found: Vec<String>,
    },
    /// An output is not declared with the shape `pixor.config` implies.
    #[error("output {name} is declared {declared:?}, pixor.config implies {expected:?}")]
    OutputShape {
        /// `cls` or `reg`.
        name: &'static str,
        /// The graph's declaration.
        declared: Vec<i64>,
        /// `(1, 1 or 6, H/4, W/4)` from the config.
        expected: Vec<i64>,
    },
    /// A self-contained export whose stages cannot be taken out of the graph.
    #[error("stages {stages}: {reason}")]
    Stages {
        /// The stages its metadata names.
        stages: String,
        /// What is missing.
        reason: String,
    },
    /// A buffer sized by the model does not fit in memory.
    #[error("cannot allocate {what} of shape {shape:?} ({mib} MiB)")]
    Allocation {
        /// The buffer.
        what: &'static str,
        /// Its shape.
        shape: Vec<usize>,
        /// Its size in MiB.
        mib: usize,
    },
    /// The voxelizer refuses the model's grid.
    #[error("{0}")]
    Voxelizer(#[source] VoxelizeError),
    /// tract cannot build a plan of the graph.
    #[error("tract cannot load it: {message}")]
    Tract {
        /// The graph node that failed, where known.
        node: Option<String>,
        /// tract's reason, its causes joined.
        message: String,
    },
    /// onnxruntime cannot build a session of the model.
    #[error("onnxruntime cannot load it: {message}")]
    Onnxruntime {
        /// onnxruntime's reason.
        message: String,
    },
    /// OpenVINO cannot read or compile the model.
    #[error("openvino cannot load it: {message}")]
    Openvino {
        /// OpenVINO's reason.
        message: String,
    },
}

/// Options a detector cannot honour.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OptionsError {
    /// A threshold outside `[0, 1]`.
    #[error("the {name} {value} is not in [0, 1]")]
    Threshold {
        /// `score threshold` or `NMS IoU threshold`.
        name: &'static str,
        /// The value given.
        value: f32,
    },
    /// `Threads::Count(0)`.
    #[error("a detector needs at least one thread, not 0")]
    ZeroThreads,
    /// The thread pool cannot be started.
    #[error("cannot start {threads} thread(s): {reason}")]
    ThreadPool {
        /// Threads asked for.
        threads: usize,
        /// rayon's reason.
        reason: String,
    },
    /// A kernel path this CPU or build does not run.
    #[error(
        "the {requested} kernels do not run on this CPU (it runs: {})",
        names(available)
    )]
    Kernels {
        /// The path asked for.
        requested: Kernels,
        /// The paths this CPU runs, fastest first.
        available: Vec<Kernels>,
    },
    /// The onnxruntime backend in a build without the `ort` feature.
    #[error("this build has no onnxruntime backend (pixor-runtime's cargo feature `ort`)")]
    NoOnnxruntime,
    /// The onnxruntime backend with no library named.
    #[error("no onnxruntime library named: set {variable} to a libonnxruntime.so (the onnxruntime Python wheel ships one in onnxruntime/capi/)")]
    OnnxruntimeUnnamed {
        /// The environment variable read when the caller names none.
        variable: &'static str,
    },
    /// The named onnxruntime library is not a file.
    #[error("{}: no such onnxruntime library", library.display())]
    OnnxruntimeMissing {
        /// The path given.
        library: PathBuf,
    },
    /// A second, different onnxruntime library in one process.
    #[error("{}: onnxruntime is already loaded from {} in this process, and only one library can be", requested.display(), loaded.display())]
    OnnxruntimeAlreadyLoaded {
        /// The library asked for now.
        requested: PathBuf,
        /// The one loaded first.
        loaded: PathBuf,
    },
    /// The onnxruntime library cannot be loaded.
    #[error("{}: {reason}", library.display())]
    OnnxruntimeLoad {
        /// The library.
        library: PathBuf,
        /// The loader's reason.
        reason: String,
    },
    /// The OpenVINO backend in a build without the `openvino` feature.
    #[error("this build has no OpenVINO backend (pixor-runtime's cargo feature `openvino`)")]
    NoOpenvino,
    /// The named OpenVINO library is not a file.
    #[error("{}: no such OpenVINO library (the openvino Python wheel ships libopenvino_c.so.* in openvino/libs/)", library.display())]
    OpenvinoMissing {
        /// The path given.
        library: PathBuf,
    },
    /// A second, different OpenVINO library in one process.
    #[error("{}: OpenVINO is already loaded from {} in this process, and only one library can be", requested.display(), loaded.display())]
    OpenvinoAlreadyLoaded {
        /// The library asked for now.
        requested: PathBuf,
        /// The one loaded first.
        loaded: PathBuf,
    },
    /// The OpenVINO library cannot be loaded, or its CPU device not set up.
    #[error("{}: {reason}", library.display())]
    OpenvinoLoad {
        /// The library.
        library: PathBuf,
        /// The loader's reason.
        reason: String,
    },
}

fn names(kernels: &[Kernels]) -> String {
    let names: Vec<&str> = kernels.iter().map(|k| k.name()).collect();
    names.join(", ")
}

/// The network failed on a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NetworkError {
    /// tract failed while running the plan.
    #[error("network: tract: {message}")]
    Tract {
        /// tract's reason, its causes joined.
        message: String,
    },
    /// onnxruntime failed at one step of a run.
    #[error("network: onnxruntime: {step}: {message}")]
    Onnxruntime {
        /// What was being done.
        step: String,
        /// onnxruntime's reason.
        message: String,
    },
    /// OpenVINO failed at one step of a run.
    #[error("network: openvino: {step}: {message}")]
    Openvino {
        /// What was being done.
        step: String,
        /// OpenVINO's reason.
        message: String,
    },
    /// An output has the wrong number of values.
    #[error("network: output {name} has {actual} values, the model declares {expected}")]
    OutputLength {
        /// `cls` or `reg`.
        name: &'static str,
        /// Values returned.
        actual: usize,
        /// Values the declared shape holds.
        expected: usize,
    },
    /// A given input tensor of the wrong length.
    #[error(
        "network: an input of {actual} floats for the input shape {shape:?} ({expected} floats)"
    )]
    InputLength {
        /// Floats given.
        actual: usize,
        /// Floats the shape holds.
        expected: usize,
        /// The model's input shape.
        shape: [usize; 4],
    },
    /// A frame's buffer could not be allocated.
    #[error("network: cannot allocate {what} of shape {shape:?}")]
    Allocation {
        /// The buffer.
        what: &'static str,
        /// Its shape.
        shape: Vec<usize>,
    },
    /// This backend cannot do what was asked of it.
    #[error("network: the {backend} backend cannot {what}")]
    Unsupported {
        /// The backend's name.
        backend: &'static str,
        /// What it was asked.
        what: &'static str,
    },
}

/// Output maps that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// A map is not the length the model's output grid implies.
    #[error("decode: the {map} map has {actual} values, a {height}x{width} output grid needs {expected}")]
    MapLength {
        /// `cls` or `reg`.
        map: &'static str,
        /// Values given.
        actual: usize,
        /// `H/4 × W/4` for `cls`, six times that for `reg`.
        expected: usize,
        /// Output rows.
        height: usize,
        /// Output columns.
        width: usize,
    },
}
