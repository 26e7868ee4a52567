//! `pixor bench`: the per-stage table of both backends on a real frame, its JSON, and
//! its refusals of bad input (one line naming the file, never a panic).

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

const STAGE_KEYS: [&str; 4] = ["voxelize", "network", "nms", "total"];

fn pixor<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .env_remove("ORT_DYLIB_PATH")
        .output()
        .unwrap()
}

fn tiny_model() -> PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

fn frame(name: &str) -> PathBuf {
    pixor_testkit::kitti_dir()
        .join("velodyne")
        .join(format!("{name}.bin"))
}

fn stdout(o: &Output) -> String {
    assert!(
        o.status.success(),
        "pixor bench failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn ms(table: &Value, key: &str) -> f64 {
    table[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing or not a number in {table}"))
}

/// One backend's table: positive, finite, ordered spread; the total (a per-sample sum
/// of the three stages) has a median at least each stage's.
fn check_backend_table(table: &Value, samples: u64) {
    for key in STAGE_KEYS {
        let [min, p10, median, p90, max] = ["_min_ms", "_p10_ms", "_ms", "_p90_ms", "_max_ms"]
            .map(|suffix| ms(table, &format!("{key}{suffix}")));
        assert!(min > 0.0 && max.is_finite(), "{key}: {min} .. {max}");
        assert!(
            min <= p10 && p10 <= median && median <= p90 && p90 <= max,
            "{key}: {min} {p10} {median} {p90} {max}"
        );
    }
    for key in ["voxelize", "network", "nms"] {
        assert!(
            ms(table, "total_ms") >= ms(table, &format!("{key}_ms")),
            "total below {key} in {table}"
        );
    }
    assert_eq!(table["samples"], samples);
}

fn stage_lines(out: &str) -> Vec<&str> {
    ["voxelize ", "network ", "decode+nms ", "total "]
        .iter()
        .map(|stage| {
            out.lines()
                .find(|l| l.starts_with(stage))
                .unwrap_or_else(|| panic!("no {stage:?} row in\n{out}"))
        })
        .collect()
}

#[test]
fn both_backends_side_by_side_with_ratio_and_json() {
    let Some(ort) = pixor_testkit::ort_library() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let bin = frame("000002");
    let o = bench(
        &[
            "--ort-lib",
            ort.to_str().unwrap(),
            "--runs",
            "3",
            "--warmup",
            "1",
        ],
        Some(&json),
        &[&bin],
    );
    let out = stdout(&o);
    let header = out
        .lines()
        .find(|l| l.starts_with("stage"))
        .unwrap_or_else(|| panic!("no header in\n{out}"));
    for column in ["tract", "ort", "tract/ort"] {
        assert!(header.contains(column), "{column:?} not in {header:?}");
    }
    for line in stage_lines(&out) {
        // Two "median [p10–p90]" cells and the ratio.
        assert_eq!(line.matches('[').count(), 2, "{line}");
        assert!(line.trim_end().ends_with('×'), "{line}");
    }
    assert!(out.contains("peak resident memory"), "{out}");

    let v = read_json(&json);
    check_backend_table(&v["tract"], 3);
    check_backend_table(&v["ort"], 3);
    for key in STAGE_KEYS {
        let ratio = v["tract_over_ort"][key].as_f64().unwrap();
        let expected = ms(&v["tract"], &format!("{key}_ms")) / ms(&v["ort"], &format!("{key}_ms"));
        assert!(
            (ratio - expected).abs() <= 1e-9 * expected,
            "{key}: {ratio} vs {expected}"
        );
    }
    assert_eq!(v["threads"], 1);
    assert_eq!(v["frames"], serde_json::json!([bin.display().to_string()]));
    if cfg!(target_os = "linux") {
        // At least the 38×128×128 float input tensor of each backend's frame.
        assert!(
            v["peak_rss_mib"].as_f64().unwrap() > 1.0,
            "{}",
            v["peak_rss_mib"]
        );
    }
}

#[test]
fn tract_alone_counts_runs_times_frames_and_needs_no_onnxruntime() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("out.json");
    let (a, b) = (frame("000000"), frame("000001"));
    let o = bench(
        &["--backend", "tract", "--threads", "2", "--runs", "2"],
        Some(&json),
        &[&a, &b],
    );
    let out = stdout(&o);
    for line in stage_lines(&out) {
        assert_eq!(line.matches('[').count(), 1, "{line}");
    }
    let v = read_json(&json);
    check_backend_table(&v["tract"], 4);
    assert!(v["ort"].is_null() && v["tract_over_ort"].is_null(), "{v}");
    assert_eq!(v["threads"], 2);
    assert_eq!(v["frames"].as_array().unwrap().len(), 2);
}

fn one_line_error(o: &Output, needles: &[&str]) {
    assert!(
        !o.status.success(),
        "succeeded: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

/// `pixor bench --model <the tiny golden model> OPTIONS [--json JSON] INPUT...`.
fn bench(options: &[&str], json: Option<&Path>, inputs: &[&Path]) -> Output {
    let model = tiny_model();
    let mut args: Vec<&OsStr> = vec!["bench".as_ref(), "--model".as_ref(), model.as_os_str()];
    args.extend(options.iter().map(OsStr::new));
    if let Some(json) = json {
        args.extend([OsStr::new("--json"), json.as_os_str()]);
    }
    args.extend(inputs.iter().map(|p| p.as_os_str()));
    pixor(&args)
}

fn bench_tract(model: &Path, inputs: &[&Path]) -> Output {
    let mut args: Vec<&OsStr> = vec![
        "bench".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--backend".as_ref(),
        "tract".as_ref(),
    ];
    args.extend(inputs.iter().map(|p| p.as_os_str()));
    pixor(&args)
}

#[test]
fn a_missing_or_truncated_frame_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.bin");
    one_line_error(
        &bench_tract(&tiny_model(), &[&missing]),
        &["nope.bin", "cannot read"],
    );
    let truncated = dir.path().join("short.bin");
    std::fs::write(&truncated, [0u8; 17]).unwrap();
    one_line_error(
        &bench_tract(&tiny_model(), &[&frame("000000"), &truncated]),
        &["short.bin", "multiple of 16"],
    );
}

#[test]
fn a_bad_model_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("garbage.onnx");
    std::fs::write(&model, b"not a model").unwrap();
    one_line_error(&bench_tract(&model, &[&frame("000000")]), &["garbage.onnx"]);
    one_line_error(
        &bench_tract(&dir.path().join("absent.onnx"), &[&frame("000000")]),
        &["absent.onnx"],
    );
}

#[test]
fn onnxruntime_without_a_library_and_an_unwritable_json_are_refused() {
    let bin = frame("000000");
    let o = bench(&[], None, &[&bin]);
    one_line_error(&o, &["--ort-lib", "ORT_DYLIB_PATH"]);
    let json = Path::new("/nonexistent-dir/bench.json");
    let o = bench(&["--backend", "tract", "--runs", "1"], Some(json), &[&bin]);
    one_line_error(&o, &["/nonexistent-dir/bench.json"]);
}

#[test]
fn zero_runs_is_a_usage_error() {
    let bin = frame("000000");
    let o = bench(&["--runs", "0"], None, &[&bin]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("--runs"));
}
