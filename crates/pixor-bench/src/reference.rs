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
    run_in(python, what, args, None)
}

/// How numpy is set up for a run: its default, or an environment variable set.
#[derive(Debug, Clone, Copy)]
pub struct NumpySetting {
    /// As a table prints it.
    pub name: &'static str,
    /// A variable set for the interpreter (and removed for the default setting).
    pub variable: &'static str,
    pub value: Option<&'static str>,
}

impl NumpySetting {
    /// numpy's default: it asks for huge pages (which the kernel may or may not grant).
    pub const DEFAULT: NumpySetting = NumpySetting {
        name: "numpy's default (asks for huge pages)",
        variable: "NUMPY_MADVISE_HUGEPAGE",
        value: None,
    };
    /// numpy asks the kernel for huge pages for large arrays by default; where the kernel
    /// must compact memory to find them a call can take many times longer, and without
    /// them the 85 MB tensor's first touches were faster too (BENCHMARKS.md).
    pub const NO_HUGE_PAGES: NumpySetting = NumpySetting {
        name: "NUMPY_MADVISE_HUGEPAGE=0",
        variable: "NUMPY_MADVISE_HUGEPAGE",
        value: Some("0"),
    };
}

/// As [`run`], numpy set up as `setting` says.
pub fn run_with(
    python: &Path,
    what: &str,
    args: &[OsString],
    setting: &NumpySetting,
) -> anyhow::Result<Vec<ReferenceItem>> {
    run_in(python, what, args, Some(setting))
}

/// The interpreter inherits this process's environment, but for `setting`'s variable.
fn run_in(
    python: &Path,
    what: &str,
    args: &[OsString],
    setting: Option<&NumpySetting>,
) -> anyhow::Result<Vec<ReferenceItem>> {
    let script = pixor_testkit::workspace_root().join("tools/bench_reference.py");
    let mut command = Command::new(python);
    match setting {
        Some(NumpySetting {
            variable,
            value: Some(value),
            ..
        }) => command.env(variable, value),
        Some(NumpySetting {
            variable,
            value: None,
            ..
        }) => command.env_remove(variable),
        None => &mut command,
    };
    let out = command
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
