//! The frames to evaluate: ground truth, calibration, image size and predictions, read
//! from the usual KITTI folders; the frame list is the set of ground-truth label files.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use pixor_kitti::{Calib, Label};

use crate::{read_predictions, EvalError, Prediction};

/// One frame, everything the metrics need.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The file stem shared by the label, calib and prediction files, e.g. `000001`.
    pub name: String,
    /// The labels of the frame's `label_2` file, every class and DontCare included.
    pub ground_truth: Vec<Label>,
    /// The frame's detections, in file order; empty when it has no prediction file.
    pub predictions: Vec<Prediction>,
    /// The frame's calibration, which converts between the camera and LiDAR frames.
    pub calib: Calib,
    /// Image 2 size (width, height) in pixels.
    pub image_size: (u32, u32),
}

/// The evaluated frames, with what was missing on the prediction side.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// One per ground-truth label file, sorted by name.
    pub frames: Vec<Frame>,
    /// Frames with ground truth but no prediction file: evaluated as "no detections".
    pub frames_without_predictions: Vec<String>,
}

/// Where to read a dataset from.
#[derive(Debug, Clone)]
pub struct DatasetPaths {
    /// `<frame>.json` (pixor detect) or `<frame>.txt` (KITTI results).
    pub predictions: PathBuf,
    /// KITTI `label_2`: `<frame>.txt`.
    pub ground_truth: PathBuf,
    /// KITTI `calib`: `<frame>.txt`.
    pub calib: PathBuf,
}

/// Reads every frame named by a `.txt` file in the ground-truth folder (sorted by name).
///
/// `image_sizes` maps frame names to (width, height); unlisted frames get
/// [`pixor_kitti::DEFAULT_IMAGE_SIZE`]. A prediction file (`.json` or `.txt`) whose
/// frame has no ground truth is an error, as is a frame with both a `.json` and a
/// `.txt` prediction file: either means the folders do not belong together.
///
/// Errors: [`EvalError::Invalid`] for a folder that cannot be listed, a ground-truth
/// folder without label files and the two mismatches above; [`EvalError::Kitti`] for a
/// label or calib file (each frame needs both) that cannot be read or parsed; whatever
/// [`read_predictions`] refuses. Every file is read once and the whole dataset is held
/// in memory.
pub fn load_dataset(
    paths: &DatasetPaths,
    image_sizes: &HashMap<String, (u32, u32)>,
) -> Result<Dataset, EvalError> {
    let gt_frames = stems_with_extensions(&paths.ground_truth, &["txt"])?;
    if gt_frames.is_empty() {
        return Err(EvalError::Invalid(format!(
            "{}: no ground-truth label files (`<frame>.txt`) in this folder",
            paths.ground_truth.display()
        )));
    }
    let predicted = stems_with_extensions(&paths.predictions, &["json", "txt"])?;
    let orphans: Vec<&String> = predicted
        .iter()
        .filter(|f| !gt_frames.contains(*f))
        .collect();
    if let Some(first) = orphans.first() {
        return Err(EvalError::Invalid(format!(
            "{}: {} prediction file(s) have no ground truth in {} (first: frame {first}); are --pred and --gt the same split?",
            paths.predictions.display(),
            orphans.len(),
            paths.ground_truth.display()
        )));
    }
    let mut dataset = Dataset {
        frames: Vec::with_capacity(gt_frames.len()),
        frames_without_predictions: Vec::new(),
    };
    for name in gt_frames {
        let ground_truth =
            pixor_kitti::read_labels(&paths.ground_truth.join(format!("{name}.txt")))?;
        let calib = Calib::read(&paths.calib.join(format!("{name}.txt")))?;
        let prediction_file = prediction_file(&paths.predictions, &name)?;
        let predictions = match &prediction_file {
            Some(path) => read_predictions(path, Some(&calib))?,
            None => {
                dataset.frames_without_predictions.push(name.clone());
                Vec::new()
            }
        };
        let image_size = image_sizes
            .get(&name)
            .copied()
            .unwrap_or(pixor_kitti::DEFAULT_IMAGE_SIZE);
        dataset.frames.push(Frame {
            name,
            ground_truth,
            predictions,
            calib,
            image_size,
        });
    }
    Ok(dataset)
}

/// The prediction file of a frame, `None` when there is none.
fn prediction_file(dir: &Path, name: &str) -> Result<Option<PathBuf>, EvalError> {
    let found: Vec<PathBuf> = ["json", "txt"]
        .iter()
        .map(|ext| dir.join(format!("{name}.{ext}")))
        .filter(|p| p.is_file())
        .collect();
    match found.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.clone())),
        _ => Err(EvalError::Invalid(format!(
            "{}: frame {name} has both a .json and a .txt prediction file; keep one",
            dir.display()
        ))),
    }
}

/// File stems of the regular files in `dir` with one of `extensions`.
fn stems_with_extensions(dir: &Path, extensions: &[&str]) -> Result<BTreeSet<String>, EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        EvalError::Invalid(format!("{}: cannot list this folder: {e}", dir.display()))
    })?;
    let mut stems = BTreeSet::new();
    for entry in entries {
        let path = entry
            .map_err(|e| {
                EvalError::Invalid(format!("{}: cannot list this folder: {e}", dir.display()))
            })?
            .path();
        let matches = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| extensions.contains(&e));
        if matches && path.is_file() {
            if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
                stems.insert(stem.to_string());
            }
        }
    }
    Ok(stems)
}
