//! The frames and model the benchmarks run on.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use pixor_config::DetectorConfig;
use pixor_kitti::Point;

/// A sweep read once, before any clock starts.
pub struct Frame {
    pub name: String,
    pub path: PathBuf,
    pub points: Vec<Point>,
}

/// The given `.bin` files, or every full sweep in the shared KITTI `velodyne/` folder.
pub fn frame_paths(given: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    if !given.is_empty() {
        return Ok(given.to_vec());
    }
    let dir = pixor_testkit::kitti_dir().join("velodyne");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing the default frames in {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "bin"))
        .collect();
    found.sort();
    if found.is_empty() {
        bail!(
            "{}: no .bin files (name frames on the command line)",
            dir.display()
        );
    }
    Ok(found)
}

pub fn read_frames(paths: &[PathBuf]) -> anyhow::Result<Vec<Frame>> {
    paths
        .iter()
        .map(|path| {
            let points = pixor_kitti::read_velodyne(path)?;
            let name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(Frame {
                name,
                path: path.clone(),
                points,
            })
        })
        .collect()
}

/// The first frame of [`frame_paths`], for benchmarks of one frame.
pub fn one_frame(given: Option<&Path>) -> anyhow::Result<Frame> {
    let paths = match given {
        Some(p) => vec![p.to_path_buf()],
        None => frame_paths(&[])?.into_iter().take(1).collect(),
    };
    Ok(read_frames(&paths)?.remove(0))
}

/// The detector configuration stored in an exported model.
pub fn model_config(model: &Path) -> anyhow::Result<DetectorConfig> {
    let bytes =
        std::fs::read(model).with_context(|| format!("reading the model {}", model.display()))?;
    Ok(pixor_runtime::read_model_config(
        &bytes,
        &model.display().to_string(),
    )?)
}
