//! Running the network with OpenVINO's CPU plugin, opened at run time from its C API
//! library (`openvino` feature).
//!
//! The library is the one the `openvino` Python wheel ships (`openvino/libs/
//! libopenvino_c.so.*`, with the CPU plugin and `plugins.xml` beside it) or any other
//! build of OpenVINO 2025.1 or later; the caller names it, nothing is searched for. The
//! network runs in float32: OpenVINO's default on CPUs with bfloat16 units is bfloat16.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use openvino::{
    CompiledModel, Core, DeviceType, ElementType, InferRequest, RwPropertyKey, Shape, Tensor,
};
use pixor_config::DetectorConfig;

use crate::backends::NetworkOutput;
use crate::error::{ModelError, ModelErrorKind, NetworkError, OptionsError, RuntimeError};

/// The library the process opened: the C API is loaded once, and a second, different
/// path would silently be the first.
static LOADED: Mutex<Option<PathBuf>> = Mutex::new(None);

fn open_library(library: &Path) -> Result<(), OptionsError> {
    let mut slot = LOADED.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(loaded) = slot.as_ref() {
        let same = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        if same(loaded) != same(library) {
            return Err(OptionsError::OpenvinoAlreadyLoaded {
                requested: library.to_path_buf(),
                loaded: loaded.clone(),
            });
        }
        return Ok(());
    }
    let refused = |reason: String| OptionsError::OpenvinoLoad {
        library: library.to_path_buf(),
        reason,
    };
    // openvino-sys panics on a library without the functions it checks the version
    // with (any other .so named by mistake): look for them first.
    // SAFETY: opening a shared library runs its initializers, as openvino-sys's own
    // opening of it would; no symbol is called here.
    let probe = unsafe { libloading::Library::new(library) }
        .map_err(|e| refused(format!("cannot open it: {e}")))?;
    for symbol in [
        "ov_get_openvino_version",
        "ov_version_free",
        "ov_core_create",
    ] {
        // SAFETY: the symbol is only looked up, never called through this type.
        let found = unsafe { probe.get::<unsafe extern "C" fn()>(symbol.as_bytes()) }.is_ok();
        if !found {
            return Err(refused(format!(
                "not OpenVINO's C API library (no {symbol})"
            )));
        }
    }
    drop(probe);
    // Once openvino-sys opened a file it keeps it, whatever its version check says.
    let opened = openvino_sys::library::load_from(library);
    *slot = Some(library.to_path_buf());
    opened.map_err(refused)
}

fn run_error(step: &str, e: impl std::fmt::Display) -> NetworkError {
    NetworkError::Openvino {
        step: step.to_string(),
        message: e.to_string(),
    }
}

/// A model compiled for OpenVINO's CPU device, and its one inference request.
pub(crate) struct OpenvinoNetwork {
    request: InferRequest,
    // The request runs the compiled model; both are kept for the request's lifetime.
    _compiled: CompiledModel,
    input_name: String,
    input: Tensor,
    input_len: usize,
    input_shape: [usize; 4],
    output_hw: (usize, usize),
}

impl OpenvinoNetwork {
    /// Opens `library` (once per process), reads `model_bytes` (the network alone, its
    /// input named `input_name`) and compiles it for the CPU in float32 on `threads`
    /// threads.
    pub fn new(
        model_bytes: &[u8],
        input_name: &str,
        config: &DetectorConfig,
        threads: usize,
        library: &Path,
        name: &str,
    ) -> Result<Self, RuntimeError> {
        if !library.is_file() {
            return Err(OptionsError::OpenvinoMissing {
                library: library.to_path_buf(),
            }
            .into());
        }
        open_library(library)?;
        let setup_error = |e: &dyn std::fmt::Display| OptionsError::OpenvinoLoad {
            library: library.to_path_buf(),
            reason: e.to_string(),
        };
        let mut core = Core::new().map_err(|e| setup_error(&e))?;
        for (key, value) in [
            (RwPropertyKey::HintInferencePrecision, "f32".to_string()),
            (
                RwPropertyKey::InferenceNumThreads,
                threads.max(1).to_string(),
            ),
        ] {
            core.set_property(&DeviceType::CPU, &key, &value)
                .map_err(|e| setup_error(&format!("setting {key:?}: {e}")))?;
        }
        let model_error = |e: &dyn std::fmt::Display| {
            ModelError::new(
                name,
                ModelErrorKind::Openvino {
                    message: e.to_string(),
                },
            )
        };
        let model = core
            .read_model_from_buffer(model_bytes, None)
            .map_err(|e| model_error(&e))?;
        let mut compiled = core
            .compile_model(&model, DeviceType::CPU)
            .map_err(|e| model_error(&e))?;
        let request = compiled
            .create_infer_request()
            .map_err(|e| model_error(&e))?;
        let input_shape = config.input_shape;
        let dims: Vec<i64> = input_shape.iter().map(|&d| d as i64).collect();
        let input = Shape::new(&dims)
            .and_then(|shape| Tensor::new(ElementType::F32, &shape))
            .map_err(|e| model_error(&format!("the input tensor: {e}")))?;
        Ok(OpenvinoNetwork {
            request,
            _compiled: compiled,
            input_name: input_name.to_string(),
            input,
            input_len: input_shape.iter().product(),
            input_shape,
            output_hw: config.output_hw(),
        })
    }

    /// Runs on `input` (the configured input shape, NCHW float32).
    pub fn run(&mut self, input: &[f32]) -> Result<NetworkOutput, NetworkError> {
        if input.len() != self.input_len {
            return Err(NetworkError::InputLength {
                actual: input.len(),
                expected: self.input_len,
                shape: self.input_shape,
            });
        }
        self.input
            .get_data_mut::<f32>()
            .map_err(|e| run_error("writing the input", e))?
            .copy_from_slice(input);
        self.request
            .set_tensor(&self.input_name, &self.input)
            .map_err(|e| run_error("setting the input", e))?;
        self.request.infer().map_err(|e| run_error("running", e))?;
        let extract = |request: &InferRequest, name: &str| -> Result<Vec<f32>, NetworkError> {
            let tensor = request
                .get_tensor(name)
                .map_err(|e| run_error(&format!("reading output {name}"), e))?;
            let data = tensor
                .get_data::<f32>()
                .map_err(|e| run_error(&format!("reading output {name}"), e))?;
            Ok(data.to_vec())
        };
        let cls = extract(&self.request, "cls")?;
        let reg = extract(&self.request, "reg")?;
        NetworkOutput::new(cls, reg, self.output_hw)
    }
}
