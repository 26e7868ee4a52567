//! Reading detections to evaluate: `pixor detect`'s JSON (LiDAR frame) or KITTI result
//! files (camera frame, converted with the frame's calibration).

use std::path::Path;

use pixor_geometry::BevBox;
use pixor_kitti::{Calib, CarPrior, Label, LidarBox};

use crate::EvalError;

/// One detection, in the LiDAR frame (x forward, y left, z up).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The bird's-eye-view box, LiDAR frame.
    pub bev: BevBox,
    /// The detector's confidence, finite; higher ranks first.
    pub score: f64,
    /// The 3D box: from the label for KITTI files, from `bev` standing on
    /// [`CarPrior::default`] for JSON (which has no height).
    pub lidar: LidarBox,
    /// The object class: the label's type for KITTI files, `Car` for JSON.
    pub kind: String,
    /// The camera-frame label exactly as read from a KITTI file (its 2D box is what the
    /// KITTI devkit evaluates); `None` for JSON, whose camera label is derived later.
    pub label: Option<Label>,
}

/// One element of `pixor detect`'s JSON output (the fields of `pixor_runtime::Detection`;
/// other fields are ignored, so richer outputs stay readable).
#[derive(serde::Deserialize)]
struct JsonDetection {
    x: f64,
    y: f64,
    yaw: f64,
    w: f64,
    l: f64,
    score: f64,
}

/// Reads one frame's detections; the format is chosen by extension.
///
/// - `.json`: an array of `{x, y, yaw, w, l, score}` in the LiDAR frame; `calib` unused.
/// - `.txt`: KITTI label lines with a score (16 fields), in the camera frame, converted
///   with [`Calib::label_to_lidar`]; `calib` is required.
///
/// Every value must be finite, sizes non-negative; errors name the file and the reason:
/// [`EvalError::Predictions`] for another extension, a `.txt` without `calib`, JSON of
/// another shape, a non-finite value, a negative size or a line without a score;
/// [`EvalError::Io`] for a JSON file that cannot be read; [`EvalError::Kitti`] for a
/// `.txt` that cannot be read or is not KITTI label lines. The file is read whole.
pub fn read_predictions(path: &Path, calib: Option<&Calib>) -> Result<Vec<Prediction>, EvalError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default();
    match extension {
        "json" => read_json(path),
        "txt" => {
            let Some(calib) = calib else {
                return Err(predictions_error(
                    path,
                    "a KITTI result file is in the camera frame and needs its calib file"
                        .to_string(),
                ));
            };
            read_kitti(path, calib)
        }
        other => Err(predictions_error(
            path,
            format!(
                "unknown extension `{other}` (expected .json from `pixor detect` or KITTI .txt)"
            ),
        )),
    }
}

fn predictions_error(path: &Path, reason: String) -> EvalError {
    EvalError::Predictions {
        path: path.to_path_buf(),
        reason,
    }
}

fn read_json(path: &Path) -> Result<Vec<Prediction>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let detections: Vec<JsonDetection> = serde_json::from_str(&text).map_err(|e| {
        predictions_error(
            path,
            format!("not a JSON array of {{x, y, yaw, w, l, score}}: {e}"),
        )
    })?;
    let prior = CarPrior::default();
    detections
        .iter()
        .enumerate()
        .map(|(index, d)| {
            let bev = BevBox::new(d.x, d.y, d.yaw, d.w, d.l);
            if !bev.is_valid() || !d.score.is_finite() {
                return Err(predictions_error(
                    path,
                    format!("detection {index}: values must be finite and sizes non-negative"),
                ));
            }
            Ok(Prediction {
                bev,
                score: d.score,
                lidar: LidarBox::from_bev(d.x, d.y, d.yaw, d.w, d.l, &prior),
                kind: "Car".to_string(),
                label: None,
            })
        })
        .collect()
}

fn read_kitti(path: &Path, calib: &Calib) -> Result<Vec<Prediction>, EvalError> {
    let labels = pixor_kitti::read_labels(path)?;
    labels
        .into_iter()
        .enumerate()
        .map(|(index, label)| {
            let Some(score) = label.score else {
                return Err(predictions_error(
                    path,
                    format!("line {}: no score (a result line has 16 fields)", index + 1),
                ));
            };
            let lidar = calib.label_to_lidar(&label);
            let bev = BevBox::new(lidar.x, lidar.y, lidar.yaw, lidar.w, lidar.l);
            if !bev.is_valid() {
                return Err(predictions_error(
                    path,
                    format!("line {}: negative box size", index + 1),
                ));
            }
            Ok(Prediction {
                bev,
                score,
                lidar,
                kind: label.kind.clone(),
                label: Some(label),
            })
        })
        .collect()
}
