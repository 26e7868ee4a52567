//! The Python side: `tools/bench_reference.py`, which times the references in-process.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};

/// One item the reference timed: a frame or a candidate file.
#[derive(Debug, serde::Deserialize)]
pub struct ReferenceItem {
    pub name: String,
    pub seconds: Vec<f64>,
    /// The voxelizer's statistics (`voxelize`).
    #[serde(default)]
    pub stats: Option<ReferenceVoxelStats>,
    /// The kept indices, in the order kept (`nms`).
    #[serde(default)]
    pub kept: Option<Vec<usize>>,
}

#[derive(Debug, serde::Deserialize, PartialEq, Eq)]
pub struct ReferenceVoxelStats {
    pub points: usize,
    pub non_finite: usize,
    pub outside_grid: usize,
    pub outside_height: usize,
    pub occupied_columns: usize,
}

impl ReferenceItem {
    pub fn ms(&self) -> Vec<f64> {
        self.seconds.iter().map(|s| s * 1e3).collect()
    }
}

#[derive(serde::Deserialize)]
struct ReferenceOutput {
    items: Vec<ReferenceItem>,
}

/// The interpreter: `--python`, else the testkit's (`PIXOR_PYTHON` or the workspace `.venv`).
pub fn python(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    match explicit {
        Some(p) => Ok(p.to_path_buf()),
        None => pixor_testkit::python()
            .context("the Python references need the venv: pass --python or create .venv"),
    }
}

/// Runs `bench_reference.py <what> <args>` and parses its JSON.
pub fn run(python: &Path, what: &str, args: &[OsString]) -> anyhow::Result<Vec<ReferenceItem>> {
    let script = pixor_testkit::workspace_root().join("tools/bench_reference.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(what)
        .args(args)
        .output()
        .with_context(|| format!("running {} {}", python.display(), script.display()))?;
    if !out.status.success() {
        bail!(
            "{} {what} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let parsed: ReferenceOutput = serde_json::from_slice(&out.stdout).with_context(|| {
        format!(
            "{} {what}: output is not the expected JSON",
            script.display()
        )
    })?;
    Ok(parsed.items)
}
