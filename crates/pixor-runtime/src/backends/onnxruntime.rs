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

use crate::backends::tract::NetworkOutput;
use crate::RuntimeError;

/// The environment variable that names the onnxruntime library when the caller does not.
pub const DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// The library to load: `explicit` if given, else `$ORT_DYLIB_PATH`.
pub fn library_path(explicit: Option<&Path>) -> Result<PathBuf, RuntimeError> {
    if let Some(path) = explicit {
        return Ok(path.to_path_buf());
    }
    match std::env::var_os(DYLIB_ENV) {
        Some(p) if !p.is_empty() => Ok(PathBuf::from(p)),
        _ => Err(RuntimeError::Options(format!(
            "no onnxruntime library named: set {DYLIB_ENV} to a libonnxruntime.so (the onnxruntime Python wheel ships one in onnxruntime/capi/)"
        ))),
    }
}

fn ort_error(what: &str, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Network(format!("onnxruntime: {what}: {e}"))
}

/// The process's one onnxruntime environment and the library it came from: `ort` allows
/// a single environment per process, ever (a dropped one cannot be rebuilt), so every
/// session shares this one. A failed load stores nothing, so a later call may retry.
static ENVIRONMENT: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

/// The shared environment, loading `library` on first use; a different library later
/// in the same process is refused, since the first stays loaded.
fn environment(library: &Path) -> Result<Environment, RuntimeError> {
    let mut slot = ENVIRONMENT
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((loaded, environment)) = slot.as_ref() {
        let same = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        if same(loaded) != same(library) {
            return Err(RuntimeError::Options(format!(
                "{}: onnxruntime is already loaded from {} in this process, and only one library can be",
                library.display(),
                loaded.display()
            )));
        }
        return Ok(environment.clone());
    }
    let builder = ort::init_from(library)
        .map_err(|e| RuntimeError::Options(format!("{}: {e}", library.display())))?;
    let environment = builder
        .with_name("pixor")
        .build()
        .map_err(|e| ort_error("creating the environment", e))?;
    *slot = Some((library.to_path_buf(), environment.clone()));
    Ok(environment)
}

/// An onnxruntime session of one model, with its input shape.
pub struct OrtNetwork {
    session: Session,
    input_shape: Vec<i64>,
}

impl OrtNetwork {
    /// Loads `library` (once per process: onnxruntime's API is a process-wide singleton,
    /// so a second, different path is refused) and builds a session of `model_bytes`;
    /// any number of sessions may exist side by side.
    pub fn new(
        model_bytes: &[u8],
        input_shape: &[usize],
        threads: usize,
        library: &Path,
    ) -> Result<Self, RuntimeError> {
        if !library.is_file() {
            return Err(RuntimeError::Options(format!(
                "{}: no such onnxruntime library",
                library.display()
            )));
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
            .map_err(|e| ort_error("building the session", e))?;
        Ok(OrtNetwork {
            session,
            input_shape: input_shape.iter().map(|&d| d as i64).collect(),
        })
    }

    /// Runs on `input` (the configured input shape, NCHW float32).
    pub fn run(&mut self, input: &[f32]) -> Result<NetworkOutput, RuntimeError> {
        let tensor = TensorRef::from_array_view((self.input_shape.clone(), input))
            .map_err(|e| ort_error("wrapping the input", e))?;
        let outputs = self
            .session
            .run(ort::inputs![tensor])
            .map_err(|e| ort_error("running", e))?;
        let extract = |name: &str| -> Result<Vec<f32>, RuntimeError> {
            let value = outputs
                .get(name)
                .ok_or_else(|| ort_error("reading outputs", format!("no output {name}")))?;
            let (_, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| ort_error(&format!("reading output {name}"), e))?;
            Ok(data.to_vec())
        };
        Ok(NetworkOutput {
            cls: extract("cls")?,
            reg: extract("reg")?,
        })
    }
}
