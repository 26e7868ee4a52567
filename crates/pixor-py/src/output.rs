//! The files `pixor detect` writes, from Python: detections as its JSON or KITTI result
//! lines, and the inputs those need (sweeps from bytes, image sizes).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use numpy::PyArray2;
use pixor_kitti::{BevCar, Calib, CarPrior};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{arrays, errors};

/// The text of ``pixor detect``'s output file for ``boxes`` (the array
/// ``Detector.detect`` returns), byte for byte: ``"json"`` gives ``<frame>.json``'s list
/// of {x, y, yaw, w, l, score}; ``"kitti"`` gives ``<frame>.txt``'s result lines in the
/// camera frame, which need ``calib`` (the frame's KITTI calib file) and clip the image
/// boxes to ``image_size`` (width, height; default 1242 × 375, KITTI's usual size).
///
/// Raises ValueError for another format or array, OSError or FrameError for a calib file
/// that cannot be read.
#[pyfunction]
#[pyo3(signature = (boxes, format="json", *, calib=None, image_size=None))]
pub fn format_detections(
    py: Python<'_>,
    boxes: &Bound<'_, PyAny>,
    format: &str,
    calib: Option<PathBuf>,
    image_size: Option<(u32, u32)>,
) -> PyResult<String> {
    let detections = arrays::detections_from_numpy(boxes)?;
    match (format, calib) {
        ("json", _) => errors::guarded(|| {
            serde_json::to_string_pretty(&detections).expect("detections serialize")
        }),
        ("kitti", Some(calib)) => {
            let calib = py
                .detach(|| errors::guarded(|| Calib::read(&calib)))?
                .map_err(errors::kitti)?;
            let cars = detections.iter().map(|d| BevCar {
                x: d.x,
                y: d.y,
                yaw: d.yaw,
                w: d.w,
                l: d.l,
                score: d.score as f64,
            });
            let size = image_size.unwrap_or(pixor_kitti::DEFAULT_IMAGE_SIZE);
            errors::guarded(|| {
                pixor_kitti::car_result_lines(cars, &calib, &CarPrior::default(), size)
            })
        }
        ("kitti", None) => Err(PyValueError::new_err(
            "format \"kitti\" needs calib (the frame's KITTI calib file)",
        )),
        (other, _) => Err(PyValueError::new_err(format!(
            "format is {other:?}, expected \"json\" or \"kitti\""
        ))),
    }
}

/// A KITTI velodyne sweep from its bytes (as read from any store): a float32 (N, 4) array,
/// as ``read_velodyne`` gives for a file. ``name`` names the sweep in errors; a length that
/// is not a whole number of 16-byte records is a FrameError.
#[pyfunction]
pub fn parse_velodyne<'py>(
    py: Python<'py>,
    data: &[u8],
    name: PathBuf,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let points =
        errors::guarded(|| pixor_kitti::parse_velodyne(data, &name))?.map_err(errors::kitti)?;
    Ok(arrays::points_to_numpy(py, points))
}

/// KITTI image sizes from a CSV (``frame,width,height,...``, as ``pixor simulate``
/// writes ``image_2_sizes.csv``): a dict of frame name to (width, height), for
/// ``format_detections``' ``image_size``.
#[pyfunction]
pub fn read_image_sizes(py: Python<'_>, path: PathBuf) -> PyResult<HashMap<String, (u32, u32)>> {
    py.detach(|| errors::guarded(|| pixor_kitti::read_image_sizes(Path::new(&path))))?
        .map_err(errors::kitti)
}
