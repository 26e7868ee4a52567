//! Points and boxes between numpy and Rust: a sweep read in place where its layout allows,
//! copied once where it does not, refused with what was expected where it is not a
//! float32 (N, 4) array; detections out as a structured array of the `Detection` fields.

use numpy::ndarray::Array2;
use numpy::{
    PyArray2, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray2, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pixor_runtime::Detection;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyByteArray;

/// What `detect` takes, for its messages.
const EXPECTED: &str = "points must be a float32 array of shape (N, 4): x, y, z, reflectance";

/// A sweep as the runtime reads it: the caller's array itself, or one copy of it.
pub enum Points<'py> {
    /// A C-contiguous float32 (N, 4) array, read where it lies.
    InPlace(PyReadonlyArray2<'py, f32>),
    /// Any other float32 (N, 4) layout (Fortran order, a strided view), copied row by row.
    Copied(Vec<[f32; 4]>),
}

impl Points<'_> {
    /// The points, four floats each.
    pub fn as_slice(&self) -> &[[f32; 4]] {
        match self {
            Points::InPlace(array) => {
                // `from_numpy` keeps only arrays for which this holds.
                let flat = array.as_slice().unwrap_or_default();
                flat.as_chunks::<4>().0
            }
            Points::Copied(points) => points,
        }
    }
}

/// `object` as points, or a `ValueError` (a `TypeError` for something not an array)
/// saying what was expected and what was given.
pub fn from_numpy<'py>(object: &Bound<'py, PyAny>) -> PyResult<Points<'py>> {
    let Ok(untyped) = object.cast::<PyUntypedArray>() else {
        let given = object.get_type().name()?;
        return Err(PyTypeError::new_err(format!(
            "{EXPECTED}; got {given} (convert it with numpy.asarray(points, dtype=numpy.float32))"
        )));
    };
    let dtype = untyped.dtype();
    let shape = untyped.shape();
    let is_f32 = dtype.is_equiv_to(&numpy::dtype::<f32>(object.py()));
    if !is_f32 || shape.len() != 2 || shape[1] != 4 {
        return Err(PyValueError::new_err(format!(
            "{EXPECTED}; got a {dtype} array of shape {}",
            python_shape(shape)
        )));
    }
    let array = untyped.cast::<PyArray2<f32>>()?;
    let readonly = array
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("points cannot be read: {e}")))?;
    // Not `as_slice().is_ok()`: numpy's crate gives a Fortran-ordered array's memory as a
    // slice too, columns first.
    if untyped.is_c_contiguous() && readonly.as_slice().is_ok() {
        return Ok(Points::InPlace(readonly));
    }
    let view = readonly.as_array();
    let copied = view
        .rows()
        .into_iter()
        .map(|row| [row[0], row[1], row[2], row[3]])
        .collect();
    Ok(Points::Copied(copied))
}

/// A shape as Python prints a tuple: `(5,)`, `(10, 3)`.
fn python_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// Points read from a file as a float32 (N, 4) array, handed to numpy without a copy.
pub fn points_to_numpy(py: Python<'_>, points: Vec<[f32; 4]>) -> Bound<'_, PyArray2<f32>> {
    let rows = points.len();
    let flat = points.into_flattened();
    let array = Array2::from_shape_vec((rows, 4), flat)
        .unwrap_or_else(|_| unreachable!("{rows} rows of 4 floats"));
    PyArray2::from_owned_array(py, array)
}

/// The fields of a detection record, in the order and with the types of
/// `pixor_runtime::Detection` (and of `pixor detect`'s JSON objects).
const FIELDS: [(&str, &str); 6] = [
    ("x", "f8"),
    ("y", "f8"),
    ("yaw", "f8"),
    ("w", "f8"),
    ("l", "f8"),
    ("score", "f4"),
];

/// Bytes of one packed record.
const RECORD_BYTES: usize = 5 * 8 + 4;

/// The structured dtype of detections, made once per interpreter.
fn detection_dtype(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    static DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    DTYPE
        .get_or_try_init(py, || {
            let fields: Vec<(&str, &str)> = FIELDS.to_vec();
            Ok::<_, PyErr>(
                py.import("numpy")?
                    .call_method1("dtype", (fields,))?
                    .unbind(),
            )
        })
        .map(|dtype| dtype.bind(py))
}

/// The numpy dtype of `Detector.detect`'s result.
pub fn detections_dtype(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    detection_dtype(py).cloned()
}

/// Detections as a numpy structured array with fields x, y, yaw, w, l (float64) and score
/// (float32), best first: the numbers `pixor detect` writes, unrounded.
pub fn detections_to_numpy<'py>(
    py: Python<'py>,
    detections: &[Detection],
) -> PyResult<Bound<'py, PyAny>> {
    let records = PyByteArray::new_with(py, detections.len() * RECORD_BYTES, |buffer| {
        for (record, d) in buffer.chunks_exact_mut(RECORD_BYTES).zip(detections) {
            let values = [d.x, d.y, d.yaw, d.w, d.l];
            for (bytes, value) in record.chunks_exact_mut(8).zip(values) {
                bytes.copy_from_slice(&value.to_ne_bytes());
            }
            record[5 * 8..].copy_from_slice(&d.score.to_ne_bytes());
        }
        Ok(())
    })?;
    let dtype = detection_dtype(py)?;
    py.import("numpy")?
        .call_method1("frombuffer", (records, dtype))
}

/// Detections back from a structured array of `Detector.detect`'s dtype (any layout):
/// what `format_detections` writes. Anything else is a `ValueError` saying what was given.
pub fn detections_from_numpy(boxes: &Bound<'_, PyAny>) -> PyResult<Vec<Detection>> {
    let py = boxes.py();
    let expected = detection_dtype(py)?;
    let given = boxes
        .getattr("dtype")
        .map_err(|_| PyTypeError::new_err("boxes must be the array Detector.detect returns"))?;
    if !given.eq(expected)? || boxes.getattr("ndim")?.extract::<usize>()? != 1 {
        return Err(PyValueError::new_err(format!(
            "boxes must be the array Detector.detect returns (one dimension, dtype {}); got dtype {} of {} dimension(s)",
            expected.str()?,
            given.str()?,
            boxes.getattr("ndim")?.str()?
        )));
    }
    let bytes: Vec<u8> = py
        .import("numpy")?
        .call_method1("ascontiguousarray", (boxes,))?
        .call_method0("tobytes")?
        .extract()?;
    let f64_at = |record: &[u8], i: usize| {
        f64::from_ne_bytes(record[i * 8..i * 8 + 8].try_into().expect("8 bytes"))
    };
    Ok(bytes
        .chunks_exact(RECORD_BYTES)
        .map(|record| Detection {
            x: f64_at(record, 0),
            y: f64_at(record, 1),
            yaw: f64_at(record, 2),
            w: f64_at(record, 3),
            l: f64_at(record, 4),
            score: f32::from_ne_bytes(record[40..44].try_into().expect("4 bytes")),
        })
        .collect())
}
