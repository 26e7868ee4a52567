//! Test support: where the workspace, the shared KITTI frames and the Python
//! verification environment are, and how to call a reference script.
//!
//! A check that cannot run on this host is reported through [`skip`]: named on stderr,
//! appended to the file `PIXOR_SKIP_LOG` names (the test command prints their list at
//! the end), and turned into a failure where the environment says it must run:
//! `PIXOR_REQUIRE_PYTHON=1` for the Python references (as `.ci/run` sets it), so that CI
//! can never pass by skipping them, and `PIXOR_REQUIRE_ISA` (a comma-separated list of
//! kernel paths, e.g. `avx512,avx2`) for the instruction sets a host must test.

#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace's root directory, two levels above this crate, canonicalized; panics
/// when it cannot be resolved.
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

/// `../shared/data/kitti-extra` beside the workspace (25 more real frames, and the
/// devkit's numbers for one prediction set of them), or `PIXOR_KITTI_EXTRA_DIR`.
pub fn kitti_extra_dir() -> PathBuf {
    match std::env::var_os("PIXOR_KITTI_EXTRA_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => workspace_root().join("../shared/data/kitti-extra"),
    }
}

/// `../shared/reference` beside the workspace.
pub fn shared_reference_dir() -> PathBuf {
    workspace_root().join("../shared/reference")
}

/// Every full-sweep and reduced velodyne file of the shared KITTI frames, sorted.
/// Panics when `velodyne/` or `velodyne_reduced/` cannot be listed, or neither holds a
/// `.bin` file.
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

/// What a skipped check needed that this host lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing<'a> {
    /// The Python verification environment (or onnxruntime's library from it).
    Python,
    /// An instruction set, by its kernel path's name (`avx512`, `avx2`, `neon`).
    Isa(&'a str),
}

/// Whether `PIXOR_REQUIRE_ISA` lists `isa`.
pub fn isa_required(isa: &str) -> bool {
    std::env::var("PIXOR_REQUIRE_ISA").is_ok_and(|list| list.split(',').any(|i| i.trim() == isa))
}

/// Records that `check` did not run because the host lacks `missing` (`detail` says
/// more): a line on stderr and in `$PIXOR_SKIP_LOG`. Panics instead where the
/// environment requires what is missing.
pub fn skip(check: &str, missing: Missing<'_>, detail: &str) {
    let (what, required) = match missing {
        Missing::Python => ("python".to_string(), python_required()),
        Missing::Isa(isa) => (isa.to_string(), isa_required(isa)),
    };
    if required {
        let variable = match missing {
            Missing::Python => "PIXOR_REQUIRE_PYTHON",
            Missing::Isa(_) => "PIXOR_REQUIRE_ISA",
        };
        panic!("{check}: {what} is required ({variable}) but this host cannot run it: {detail}");
    }
    let line = format!("{check}\t{what}\t{detail}");
    eprintln!("SKIPPED: {}", line.replace('\t', ": "));
    if let Some(log) = std::env::var_os("PIXOR_SKIP_LOG").filter(|v| !v.is_empty()) {
        use std::io::Write;
        // One write of one line in append mode: lines from parallel tests never interleave.
        let appended = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .and_then(|mut f| f.write_all(format!("{line}\n").as_bytes()));
        if let Err(e) = appended {
            panic!(
                "{}: cannot record the skip of {check}: {e}",
                Path::new(&log).display()
            );
        }
    }
}

/// For a check run once per instruction set: whether it can run on `isa` here
/// (`runs_here`), recording a [`skip`] when it cannot.
pub fn isa_runs_or_skip(check: &str, isa: &str, runs_here: bool) -> bool {
    if !runs_here {
        skip(
            check,
            Missing::Isa(isa),
            "this CPU (or the build's architecture) lacks it",
        );
    }
    runs_here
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
    skip(
        &current_test(),
        Missing::Python,
        &format!(
            "no interpreter at {} (run .ci/run or set PIXOR_PYTHON)",
            candidate.display()
        ),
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

/// The newest `<prefix>*` file in `site-packages/<folder>` of the workspace's venv.
fn venv_library(folder: &str, prefix: &str) -> Option<PathBuf> {
    let lib = workspace_root().join(".venv/lib");
    std::fs::read_dir(lib)
        .into_iter()
        .flatten()
        .flatten()
        .find_map(|python| {
            let dir = python.path().join("site-packages").join(folder);
            let mut libs: Vec<PathBuf> = std::fs::read_dir(dir)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
                })
                .collect();
            libs.sort();
            libs.pop()
        })
}

/// A runtime's shared library for cross-runtime tests: `$variable`, else the one its
/// wheel ships in the venv (`folder`, files named `prefix*`). `None` (with a note)
/// when absent and not required; a panic when required.
fn runtime_library(variable: &str, folder: &str, prefix: &str) -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(variable).filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let found = venv_library(folder, prefix);
    if found.is_none() {
        skip(
            &current_test(),
            Missing::Python,
            &format!(
                "no {prefix}* under .venv/lib/*/site-packages/{folder} (run .ci/run or set {variable})"
            ),
        );
    }
    found
}

/// The onnxruntime shared library for cross-runtime tests: `ORT_DYLIB_PATH`, else the one
/// the venv's onnxruntime wheel ships. `None` (with a note) when absent and not required;
/// a panic when required.
pub fn ort_library() -> Option<PathBuf> {
    runtime_library("ORT_DYLIB_PATH", "onnxruntime/capi", "libonnxruntime.so")
}

/// OpenVINO's C API library for the `openvino` backend's tests: `PIXOR_OPENVINO_LIB`, else
/// the one the venv's openvino wheel ships. `None` (with a note) when absent and not
/// required; a panic when required.
pub fn openvino_library() -> Option<PathBuf> {
    runtime_library("PIXOR_OPENVINO_LIB", "openvino/libs", "libopenvino_c.so")
}

/// Whether `python` imports `module`; a [`skip`] of the running test when it does not.
pub fn python_has(python: &Path, module: &str) -> bool {
    let found = Command::new(python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        skip(
            &current_test(),
            Missing::Python,
            &format!(
                "{} has no {module} (pip install -r tools/requirements.txt)",
                python.display()
            ),
        );
    }
    found
}

/// The running test's name: libtest names each test's thread after it.
pub fn current_test() -> String {
    std::thread::current()
        .name()
        .unwrap_or("a test")
        .to_string()
}
