//! Test support: where the workspace, the shared KITTI frames and the Python
//! verification environment are, and how to call a reference script.
//!
//! Tests that need Python skip with a message when no interpreter is found, unless
//! `PIXOR_REQUIRE_PYTHON=1` is set (as `.ci/run` does), in which case a missing
//! interpreter fails the test: CI can never pass by skipping its references.

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("workspace root exists")
}

/// `../shared/data/kitti` beside the workspace, or `PIXOR_KITTI_DIR`.
pub fn kitti_dir() -> PathBuf {
    match std::env::var_os("PIXOR_KITTI_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => workspace_root().join("../shared/data/kitti"),
    }
}

/// `../shared/reference` beside the workspace.
pub fn shared_reference_dir() -> PathBuf {
    workspace_root().join("../shared/reference")
}

/// Every full-sweep and reduced velodyne file of the shared KITTI frames, sorted.
pub fn kitti_velodyne_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for sub in ["velodyne", "velodyne_reduced"] {
        let dir = kitti_dir().join(sub);
        let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for entry in entries {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "bin") {
                files.push(path);
            }
        }
    }
    files.sort();
    assert!(
        !files.is_empty(),
        "no velodyne files under {}",
        kitti_dir().display()
    );
    files
}

fn python_required() -> bool {
    std::env::var("PIXOR_REQUIRE_PYTHON").is_ok_and(|v| v == "1")
}

/// The verification interpreter: `PIXOR_PYTHON`, else `.venv/bin/python` in the workspace.
/// `None` (with a note on stderr) when absent and not required; a panic when required.
pub fn python() -> Option<PathBuf> {
    let candidate = match std::env::var_os("PIXOR_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => workspace_root().join(".venv/bin/python"),
    };
    if candidate.exists() {
        return Some(candidate);
    }
    if python_required() {
        panic!(
            "PIXOR_REQUIRE_PYTHON=1 but no interpreter at {}",
            candidate.display()
        );
    }
    eprintln!(
        "SKIPPED: no Python verification environment at {} (run .ci/run or set PIXOR_PYTHON)",
        candidate.display()
    );
    None
}

/// Runs `tools/<script>` with `args`, panicking with its stderr on failure; returns stdout.
pub fn run_tool(python: &Path, script: &str, args: &[&std::ffi::OsStr]) -> String {
    let path = workspace_root().join("tools").join(script);
    let out = Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        panic!(
            "{script} failed ({}):\n{stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    stdout
}

/// The onnxruntime shared library for cross-runtime tests: `ORT_DYLIB_PATH`, else the one
/// the venv's onnxruntime wheel ships. `None` (with a note) when absent and not required.
pub fn ort_library() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let lib = workspace_root().join(".venv/lib");
    let found = std::fs::read_dir(&lib)
        .into_iter()
        .flatten()
        .flatten()
        .find_map(|python| {
            let capi = python.path().join("site-packages/onnxruntime/capi");
            let mut libs: Vec<PathBuf> = std::fs::read_dir(capi)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("libonnxruntime.so"))
                })
                .collect();
            libs.sort();
            libs.pop()
        });
    if found.is_none() {
        if python_required() {
            panic!("PIXOR_REQUIRE_PYTHON=1 but no libonnxruntime.so under {} (and ORT_DYLIB_PATH unset)", lib.display());
        }
        eprintln!(
            "SKIPPED: no onnxruntime library under {} (run .ci/run or set ORT_DYLIB_PATH)",
            lib.display()
        );
    }
    found
}
