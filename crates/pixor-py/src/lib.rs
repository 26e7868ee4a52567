//! The native half of the `pixor` Python package (`pixor._pixor`, re-exported by
//! `python/pixor/__init__.py`): the detector, KITTI sweeps and the exporter for numpy.
//!
//! Everything here is a thin front of the library crates, as the `pixor` binary is:
//! `detector` wraps `pixor_runtime::Detector` (the GIL released while a frame runs,
//! pickling by model bytes and options, rebuilt after `fork`), `arrays` moves points and
//! boxes between numpy and Rust, `export` is `pixor export`, `output` writes what
//! `pixor detect` writes, and `errors` turns every failure into a Python exception
//! carrying the line the binary would print.

mod arrays;
mod default_model;
mod detector;
mod errors;
mod export;
mod output;

use std::path::PathBuf;

use numpy::PyArray2;
use pyo3::prelude::*;

/// Reads a KITTI velodyne ``.bin`` sweep: a float32 array of shape (N, 4), the columns
/// x, y, z (metres, LiDAR frame) and reflectance, exactly as stored.
///
/// Raises OSError (FileNotFoundError, PermissionError, ...) for a file that cannot be
/// read and FrameError for one that is not a whole number of 16-byte records; the
/// message names the file.
#[pyfunction]
fn read_velodyne<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let points = py
        .detach(|| errors::guarded(|| pixor_kitti::read_velodyne(&path)))?
        .map_err(errors::kitti)?;
    Ok(arrays::points_to_numpy(py, points))
}

#[pymodule]
fn _pixor(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_MODEL", default_model::NAME)?;
    m.add("PixorError", py.get_type::<errors::PixorError>())?;
    m.add("ModelError", py.get_type::<errors::ModelError>())?;
    m.add("FrameError", py.get_type::<errors::FrameError>())?;
    m.add("ExportError", py.get_type::<errors::ExportError>())?;
    m.add_class::<detector::Detector>()?;
    m.add_function(wrap_pyfunction!(read_velodyne, m)?)?;
    m.add_function(wrap_pyfunction!(export::export, m)?)?;
    m.add_function(wrap_pyfunction!(output::format_detections, m)?)?;
    m.add_function(wrap_pyfunction!(output::parse_velodyne, m)?)?;
    m.add_function(wrap_pyfunction!(output::read_image_sizes, m)?)?;
    Ok(())
}
