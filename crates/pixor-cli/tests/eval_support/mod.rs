//! Shared by the `pixor eval` tests: the shared KITTI frames, prediction folders made
//! from their labels, and running the binary.

// Each test crate including this module uses a different part of it.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pixor_kitti::{Calib, Label};
use serde_json::Value;

pub struct KittiFrame {
    pub name: String,
    pub labels: Vec<Label>,
    pub calib: Calib,
    pub size: (u32, u32),
}

pub fn frames() -> Vec<KittiFrame> {
    let dir = pixor_testkit::kitti_dir();
    let sizes = pixor_kitti::read_image_sizes(&dir.join("image_2_sizes.csv")).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(dir.join("label_2"))
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|name| KittiFrame {
            labels: pixor_kitti::read_labels(&dir.join(format!("label_2/{name}.txt"))).unwrap(),
            calib: Calib::read(&dir.join(format!("calib/{name}.txt"))).unwrap(),
            size: sizes[&name],
            name,
        })
        .collect()
}

#[derive(Clone, Copy, PartialEq)]
pub enum Format {
    Json,
    Kitti,
}

/// Writes one prediction file per frame with the Car labels `keep` accepts (by their
/// index over all frames), each scored by a distinct descending score.
pub fn write_predictions(dir: &Path, format: Format, keep: impl Fn(usize) -> bool) {
    std::fs::create_dir_all(dir).unwrap();
    let mut index = 0;
    for frame in frames() {
        let mut json = Vec::new();
        let mut lines = String::new();
        for label in frame.labels.iter().filter(|l| l.kind == "Car") {
            let score = 1.0 - 0.001 * index as f64;
            if keep(index) {
                let b = frame.calib.label_to_lidar(label);
                json.push(serde_json::json!({"x": b.x, "y": b.y, "yaw": b.yaw, "w": b.w, "l": b.l, "score": score}));
                lines += &Label {
                    score: Some(score),
                    ..label.clone()
                }
                .to_line();
                lines += "\n";
            }
            index += 1;
        }
        let (name, text) = match format {
            Format::Json => (
                format!("{}.json", frame.name),
                serde_json::to_string(&json).unwrap(),
            ),
            Format::Kitti => (format!("{}.txt", frame.name), lines),
        };
        std::fs::write(dir.join(name), text).unwrap();
    }
}

pub fn pixor<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs `pixor eval` on the shared labels and returns stdout and the JSON report.
pub fn eval(pred: &Path, extra: &[&OsStr]) -> (String, Value) {
    let kitti = pixor_testkit::kitti_dir();
    let json = pred.with_extension("eval.json");
    let mut args: Vec<PathBuf> = ["eval", "--pred"].iter().map(PathBuf::from).collect();
    args.push(pred.into());
    for (flag, path) in [
        ("--gt", "label_2"),
        ("--calib", "calib"),
        ("--image-sizes", "image_2_sizes.csv"),
    ] {
        args.extend([PathBuf::from(flag), kitti.join(path)]);
    }
    args.extend([PathBuf::from("--json"), json.clone()]);
    args.extend(extra.iter().map(PathBuf::from));
    let out = pixor(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pixor eval failed: {stderr}");
    let report = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (String::from_utf8_lossy(&out.stdout).into_owned(), report)
}

pub fn one_line_error(o: &Output, needles: &[&str]) {
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("panicked") && err.trim().lines().count() == 1,
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}
