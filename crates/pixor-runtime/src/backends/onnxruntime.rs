//! Running the network with onnxruntime, loaded at run time from a shared library (`ort` feature).
//!
//! The library is the one the onnxruntime Python wheel ships (`onnxruntime/capi/
//! libonnxruntime.so.*`) or any other build of the same API version; it is named by the
//! caller or by `ORT_DYLIB_PATH`, never searched for, so which binary ran is never a guess.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::TensorRef;
use pixor_config::DetectorConfig;

use crate::backends::{NetworkOutput, ORT_LIBRARY_VARIABLE};
use crate::error::{ModelError, ModelErrorKind, NetworkError, OptionsError, RuntimeError};

/// The library to load: `explicit` if given, else `$ORT_DYLIB_PATH` (the one environment
/// variable the runtime reads, and only here).
pub(crate) fn library_path(explicit: Option<&Path>) -> Result<PathBuf, OptionsError> {
    if let Some(path) = explicit {
        return Ok(path.to_path_buf());
    }
    match std::env::var_os(ORT_LIBRARY_VARIABLE) {
        Some(p) if !p.is_empty() => Ok(PathBuf::from(p)),
        _ => Err(OptionsError::OnnxruntimeUnnamed {
            variable: ORT_LIBRARY_VARIABLE,
        }),
    }
}

fn run_error(step: &str, e: impl std::fmt::Display) -> NetworkError {
    NetworkError::Onnxruntime {
        step: step.to_string(),
        message: e.to_string(),
    }
}

/// The process's one onnxruntime environment and the library it came from: `ort` allows
/// a single environment per process, ever (a dropped one cannot be rebuilt), so every
/// session shares this one. A failed load stores nothing, so a later call may retry.
static ENVIRONMENT: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

/// The shared environment, loading `library` on first use; a different library later
/// in the same process is refused, since the first stays loaded.
fn environment(library: &Path) -> Result<Environment, OptionsError> {
    let mut slot = ENVIRONMENT
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((loaded, environment)) = slot.as_ref() {
        let same = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        if same(loaded) != same(library) {
            return Err(OptionsError::OnnxruntimeAlreadyLoaded {
                requested: library.to_path_buf(),
                loaded: loaded.clone(),
            });
        }
        return Ok(environment.clone());
    }
    let load_error = |e: &dyn std::fmt::Display| OptionsError::OnnxruntimeLoad {
        library: library.to_path_buf(),
        reason: e.to_string(),
    };
    let builder = ort::init_from(library).map_err(|e| load_error(&e))?;
    let environment = builder
        .with_name("pixor")
        .build()
        .map_err(|e| load_error(&format!("creating the environment: {e}")))?;
    *slot = Some((library.to_path_buf(), environment.clone()));
    Ok(environment)
}

/// An onnxruntime session of one model, with its input shape.
pub(crate) struct OrtNetwork {
    session: Session,
    input_shape: Vec<i64>,
    output_hw: (usize, usize),
}

impl OrtNetwork {
    /// Loads `library` (once per process: onnxruntime's API is a process-wide singleton,
    /// so a second, different path is refused) and builds a session of `model_bytes`
    /// on `threads` intra-op threads; any number of sessions may exist side by side.
    pub fn new(
        model_bytes: &[u8],
        config: &DetectorConfig,
        threads: usize,
        library: &Path,
        name: &str,
    ) -> Result<Self, RuntimeError> {
        if !library.is_file() {
            return Err(OptionsError::OnnxruntimeMissing {
                library: library.to_path_buf(),
            }
            .into());
        }
        let environment = environment(library)?;
        let session = Session::builder(&environment)
            .and_then(|b| {
                b.with_optimization_level(GraphOptimizationLevel::All)
                    .map_err(Into::into)
            })
            .and_then(|b| b.with_intra_threads(threads.max(1)).map_err(Into::into))
            .and_then(|b| b.with_inter_threads(1).map_err(Into::into))
            .and_then(|mut b| b.commit_from_memory(model_bytes))
            .map_err(|e| {
                ModelError::new(
                    name,
                    ModelErrorKind::Onnxruntime {
                        message: e.to_string(),
                    },
                )
            })?;
        Ok(OrtNetwork {
            session,
            input_shape: config.input_shape.iter().map(|&d| d as i64).collect(),
            output_hw: config.output_hw(),
        })
    }

    /// Runs on `input` (the configured input shape, NCHW float32).
    pub fn run(&mut self, input: &[f32]) -> Result<NetworkOutput, NetworkError> {
        let expected = self.input_shape.iter().product::<i64>() as usize;
        if input.len() != expected {
            let s = &self.input_shape;
            return Err(NetworkError::InputLength {
                actual: input.len(),
                expected,
                shape: [s[0] as usize, s[1] as usize, s[2] as usize, s[3] as usize],
            });
        }
        let tensor = TensorRef::from_array_view((self.input_shape.clone(), input))
            .map_err(|e| run_error("wrapping the input", e))?;
        let outputs = self
            .session
            .run(ort::inputs![tensor])
            .map_err(|e| run_error("running", e))?;
        let extract = |name: &str| -> Result<Vec<f32>, NetworkError> {
            let value = outputs
                .get(name)
                .ok_or_else(|| run_error("reading outputs", format!("no output {name}")))?;
            let (_, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| run_error(&format!("reading output {name}"), e))?;
            Ok(data.to_vec())
        };
        NetworkOutput::new(extract("cls")?, extract("reg")?, self.output_hw)
    }
}
