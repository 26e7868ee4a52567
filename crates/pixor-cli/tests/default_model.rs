//! The default model: `pixor detect` (and inspect, bench, verify) without `--model` runs the committed
//! `models/pixor-sim.onnx` (built into the binary), which is small, carries trained target
//! statistics, and finds cars on freshly simulated scenes of a seed training never saw.

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// Not the training seed (1000) nor the held-out seed of the recorded numbers (models/README.md).
const TEST_SEED: &str = "31337";
const TEST_FRAMES: &str = "6";
/// The budget for a committed model.
const MAX_MODEL_BYTES: u64 = 10 * 1024 * 1024;
/// The goal for held-out simulated scenes. Scenes and model are deterministic, so
/// this is no gamble on sampling; the committed model gives 0.93 on these six frames
/// (0.94 on the 200 held-out frames of models/README.md), an untrained one about 0.
const MIN_TEST_AP: f64 = 0.8;

fn run_ok(args: &[&OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pixor {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn os<S: AsRef<OsStr> + ?Sized>(s: &S) -> &OsStr {
    s.as_ref()
}

fn committed_model() -> std::path::PathBuf {
    pixor_testkit::workspace_root().join("models/pixor-sim.onnx")
}

fn simulate(dir: &Path) {
    run_ok(&[
        os("simulate"),
        os("--out"),
        dir.as_os_str(),
        os("--frames"),
        os(TEST_FRAMES),
        os("--seed"),
        os(TEST_SEED),
    ]);
}

fn detect(sim: &Path, out: &Path, model: Option<&Path>) {
    let (calib, sizes, velodyne) = (
        sim.join("calib"),
        sim.join("image_2_sizes.csv"),
        sim.join("velodyne"),
    );
    let mut args = vec![
        os("detect"),
        os("--out"),
        out.as_os_str(),
        os("--format"),
        os("kitti"),
    ];
    args.extend([
        os("--calib-dir"),
        calib.as_os_str(),
        os("--image-sizes"),
        sizes.as_os_str(),
    ]);
    if let Some(model) = model {
        args.extend([os("--model"), model.as_os_str()]);
    }
    args.push(velodyne.as_os_str());
    run_ok(&args);
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let path = e.unwrap().path();
            (
                path.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&path).unwrap(),
            )
        })
        .collect();
    entries.sort();
    entries
}

#[test]
fn the_committed_model_is_small_and_trained() {
    let model = committed_model();
    let bytes = std::fs::metadata(&model).unwrap().len();
    assert!(
        bytes <= MAX_MODEL_BYTES,
        "{}: {bytes} bytes",
        model.display()
    );
    let inspect = run_ok(&[os("inspect"), model.as_os_str(), os("--summary-only")]);
    let targets = inspect
        .lines()
        .find(|l| l.starts_with("targets"))
        .expect("inspect prints the targets line");
    // An untrained export has the identity normalization; training records its own.
    assert!(
        !targets.contains("std [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"),
        "{targets}"
    );
}

#[test]
fn detect_without_model_finds_cars_on_fresh_simulated_scenes() {
    let work = tempfile::tempdir().unwrap();
    let sim = work.path().join("sim");
    simulate(&sim);
    let (builtin, explicit) = (work.path().join("builtin"), work.path().join("explicit"));
    detect(&sim, &builtin, None);
    detect(&sim, &explicit, Some(&committed_model()));
    assert_eq!(
        files(&builtin),
        files(&explicit),
        "the built-in model is the committed file"
    );

    let report = work.path().join("eval.json");
    let (gt, calib, sizes) = (
        sim.join("label_2"),
        sim.join("calib"),
        sim.join("image_2_sizes.csv"),
    );
    run_ok(&[
        os("eval"),
        os("--pred"),
        builtin.as_os_str(),
        os("--gt"),
        gt.as_os_str(),
        os("--calib"),
        calib.as_os_str(),
        os("--image-sizes"),
        sizes.as_os_str(),
        os("--json"),
        report.as_os_str(),
    ]);
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let ap = report["ap_0.7"]["0-70"]
        .as_f64()
        .expect("AP over 0-70 m is defined");
    assert!(
        ap >= MIN_TEST_AP,
        "AP_0.7 over 0-70 m is {ap} on seed {TEST_SEED}: {report}"
    );
}

/// The other commands that take a model fall back to the built-in one the same way.
#[test]
fn inspect_bench_and_verify_default_to_the_built_in_model() {
    let model = committed_model();
    assert_eq!(
        run_ok(&[os("inspect")]),
        run_ok(&[os("inspect"), model.as_os_str()]),
        "inspect"
    );

    let work = tempfile::tempdir().unwrap();
    let frame = pixor_testkit::kitti_velodyne_files()
        .into_iter()
        .next()
        .expect("a KITTI sweep in ../shared");
    let bench = work.path().join("bench.json");
    run_ok(&[
        os("bench"),
        os("--backend"),
        os("tract"),
        os("--runs"),
        os("1"),
        os("--warmup"),
        os("0"),
        os("--json"),
        bench.as_os_str(),
        frame.as_os_str(),
    ]);
    let bench: Value = serde_json::from_str(&std::fs::read_to_string(&bench).unwrap()).unwrap();
    assert_eq!(
        bench["model"], "models/pixor-sim.onnx (built in)",
        "{bench}"
    );
    assert!(
        bench["tract"]["network_ms"]
            .as_f64()
            .is_some_and(|ms| ms > 0.0),
        "{bench}"
    );

    let (Some(python), Some(ort)) = (pixor_testkit::python(), pixor_testkit::ort_library()) else {
        return;
    };
    let verify = work.path().join("verify.json");
    run_ok(&[
        os("verify"),
        os("--python"),
        python.as_os_str(),
        os("--ort-lib"),
        ort.as_os_str(),
        os("--json"),
        verify.as_os_str(),
        frame.as_os_str(),
    ]);
    let verify: Value = serde_json::from_str(&std::fs::read_to_string(&verify).unwrap()).unwrap();
    assert_eq!(
        verify["model"], "models/pixor-sim.onnx (built in)",
        "{verify}"
    );
    assert_eq!(verify["ok"], true, "{verify}");
}
