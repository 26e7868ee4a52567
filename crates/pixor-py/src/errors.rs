//! Failures as Python exceptions, each carrying the one line the `pixor` binary prints for
//! it (`pixor_runtime::one_line`): the causes joined once, control characters escaped.
//!
//! A file that cannot be read or written is an `OSError` (its subclass by the reason,
//! where the library kept it), as Python's own `open` raises; what the toolchain refuses
//! in a file's contents or a frame is a `PixorError` subclass; an argument of the wrong
//! value is a `ValueError`.

use std::io::ErrorKind;

use pixor_runtime::{one_line, RuntimeError};
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyIsADirectoryError, PyNotADirectoryError, PyOSError,
    PyPermissionError, PyValueError,
};
use pyo3::{PyErr, PyResult};

pyo3::create_exception!(
    pixor,
    PixorError,
    PyException,
    "What the PIXOR toolchain refuses: a model, a frame, a profile or weights. The \
     message is the line the `pixor` binary prints, naming the file at fault."
);
pyo3::create_exception!(
    pixor,
    ModelError,
    PixorError,
    "A model that cannot be loaded: not ONNX, no valid pixor.config, or a graph the \
     runtime cannot run."
);
pyo3::create_exception!(
    pixor,
    FrameError,
    PixorError,
    "A sweep that cannot be detected: a velodyne file cut short, too many points, or a \
     stage that failed on it. The detector stays usable for the next frame."
);
pyo3::create_exception!(
    pixor,
    ExportError,
    PixorError,
    "A profile, weights file or network that `pixor.export` refuses."
);

/// The `OSError` subclass Python raises for an I/O error of this kind.
fn os_error(kind: ErrorKind, message: String) -> PyErr {
    match kind {
        ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
        ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
        ErrorKind::IsADirectory => PyIsADirectoryError::new_err(message),
        ErrorKind::NotADirectory => PyNotADirectoryError::new_err(message),
        _ => PyOSError::new_err(message),
    }
}

/// A runtime error; `context` (a frame's file) is put before the message as the binary
/// does. Options this machine cannot honour are a `ValueError`.
pub fn runtime(error: &RuntimeError, context: Option<&str>) -> PyErr {
    let message = match context {
        Some(context) => format!("{context}: {}", one_line(error)),
        None => one_line(error),
    };
    match error {
        RuntimeError::Model(e) => match &e.kind {
            pixor_runtime::ModelErrorKind::Read(io) => os_error(io.kind(), message),
            _ => ModelError::new_err(message),
        },
        RuntimeError::Options(_) => PyValueError::new_err(message),
        _ => FrameError::new_err(message),
    }
}

/// A KITTI file that cannot be read or parsed.
pub fn kitti(error: pixor_kitti::KittiError) -> PyErr {
    let message = one_line(&error);
    match &error {
        pixor_kitti::KittiError::Io { source, .. } => os_error(source.kind(), message),
        _ => FrameError::new_err(message),
    }
}

/// What the builder refuses; `context` (the profile) is put before messages that do not
/// name a file, as `pixor export` does.
pub fn build(error: pixor_builder::BuildError, context: Option<&str>) -> PyErr {
    let message = match context {
        Some(context) => format!("{context}: {}", one_line(&error)),
        None => one_line(&error),
    };
    match error {
        // The builder keeps the reason's text, not its kind.
        pixor_builder::BuildError::File { .. } => PyOSError::new_err(message),
        _ => ExportError::new_err(message),
    }
}

/// `f`, with a panic turned into an exception instead of crossing into Python.
pub fn guarded<T>(f: impl FnOnce() -> T) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .map_err(|payload| panic(payload.as_ref()))
}

/// A panic caught before it reached Python: a bug, reported as one.
pub fn panic(payload: &(dyn std::any::Any + Send)) -> PyErr {
    let reason = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown cause".to_string());
    PixorError::new_err(format!(
        "internal error (a bug in pixor, please report it): {reason}"
    ))
}
