//! `pixor simulate` end to end: the frames it writes are read by pixor-kitti, `pixor
//! detect`, `pixor render` and `pixor eval`; boxes taken straight from the simulator's
//! scene (LiDAR frame, never through a calib) score AP 1 against the written labels
//! read through the written calib; the output folder is protected and resumable.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pixor_kitti::{read_image_sizes, read_labels, read_velodyne, Calib, Label};
use serde_json::{json, Value};

const SEED: u64 = 7;
const FRAMES: u64 = 2;
const AP_TOLERANCE: f64 = 1e-9;

fn pixor(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

fn run_ok(args: &[&std::ffi::OsStr]) -> String {
    let out = pixor(args);
    assert!(
        out.status.success(),
        "pixor {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

fn simulate(out: &Path, extra: &[&str]) -> Output {
    let (frames, seed) = (FRAMES.to_string(), SEED.to_string());
    let mut args = vec![
        os("simulate"),
        os("--out"),
        out.as_os_str(),
        os("--frames"),
        os(&frames),
        os("--seed"),
        os(&seed),
    ];
    args.extend(extra.iter().map(os));
    pixor(&args)
}

fn frame_names() -> Vec<String> {
    (0..FRAMES).map(|f| format!("{f:06}")).collect()
}

/// Every file of the data set, for byte comparisons.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    for sub in ["velodyne", "calib", "label_2"] {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        files.extend(
            entries
                .into_iter()
                .map(|p| (p.clone(), std::fs::read(p).unwrap())),
        );
    }
    files
}

fn eval(sim: &Path, pred: &Path) -> Value {
    let json_path = pred.with_extension("eval.json");
    run_ok(&[
        os("eval"),
        os("--pred"),
        pred.as_os_str(),
        os("--gt"),
        sim.join("label_2").as_os_str(),
        os("--calib"),
        sim.join("calib").as_os_str(),
        os("--image-sizes"),
        sim.join("image_2_sizes.csv").as_os_str(),
        os("--json"),
        json_path.as_os_str(),
    ]);
    serde_json::from_str(&std::fs::read_to_string(json_path).unwrap()).unwrap()
}

/// JSON predictions (LiDAR frame) of every labelled car, from the simulator's own scene,
/// each moved `shift` metres along LiDAR x.
fn scene_predictions(dir: &Path, shift: f64) {
    std::fs::create_dir_all(dir).unwrap();
    for (frame, name) in frame_names().iter().enumerate() {
        let sim = pixor_sim::simulate_frame(SEED, frame as u64);
        let boxes: Vec<Value> = sim
            .labels
            .iter()
            .filter(|(_, label)| label.kind == "Car")
            .enumerate()
            .map(|(k, (object, _))| {
                let b = sim.scene.objects[*object].label_box.unwrap();
                json!({"x": b.x + shift, "y": b.y, "yaw": b.yaw, "w": b.w, "l": b.l, "score": 1.0 - 0.01 * k as f64})
            })
            .collect();
        std::fs::write(
            dir.join(format!("{name}.json")),
            serde_json::to_string(&boxes).unwrap(),
        )
        .unwrap();
    }
}

fn assert_all_ap(report: &Value, expected: f64, what: &str) {
    let mut defined = 0;
    for bin in ["0-30", "30-50", "50-70", "0-70"] {
        for metric in ["ap_0.7", "ap_avg"] {
            if let Some(ap) = report[metric][bin].as_f64() {
                defined += 1;
                assert!(
                    (ap - expected).abs() < AP_TOLERANCE,
                    "{what}: {metric} {bin} = {ap}, expected {expected}"
                );
            }
        }
    }
    assert!(
        report["ap_0.7"]["0-70"].as_f64().is_some(),
        "{what}: no car in 0-70 m: {report}"
    );
    assert!(defined >= 2);
}

#[test]
fn simulated_frames_are_read_by_kitti_detect_render_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let out = simulate(&sim, &["--threads", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sizes = read_image_sizes(&sim.join("image_2_sizes.csv")).unwrap();
    let mut cars = 0;
    for name in frame_names() {
        let points = read_velodyne(&sim.join(format!("velodyne/{name}.bin"))).unwrap();
        assert!(
            (100_000..=130_000).contains(&points.len()),
            "{name}: {} points",
            points.len()
        );
        Calib::read(&sim.join(format!("calib/{name}.txt"))).unwrap();
        let labels = read_labels(&sim.join(format!("label_2/{name}.txt"))).unwrap();
        cars += labels.iter().filter(|l| l.kind == "Car").count();
        assert_eq!(sizes[&name], (1242, 375));
    }
    assert!(cars >= 2, "{cars} cars in {FRAMES} frames");

    // The golden tiny model runs on the sweeps and writes KITTI results with the calib.
    let det = dir.path().join("det");
    let model = pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx");
    let (calib_dir, sizes_csv) = (sim.join("calib"), sim.join("image_2_sizes.csv"));
    let mut args = vec![
        os("detect"),
        os("--model"),
        model.as_os_str(),
        os("--calib-dir"),
        calib_dir.as_os_str(),
        os("--image-sizes"),
        sizes_csv.as_os_str(),
        os("--format"),
        os("kitti"),
        os("--out"),
        det.as_os_str(),
    ];
    let inputs: Vec<PathBuf> = frame_names()
        .iter()
        .map(|n| sim.join(format!("velodyne/{n}.bin")))
        .collect();
    args.extend(inputs.iter().map(|p| p.as_os_str()));
    run_ok(&args);
    for name in frame_names() {
        read_labels(&det.join(format!("{name}.txt"))).unwrap();
    }

    let png = dir.path().join("frame.png");
    run_ok(&[
        os("render"),
        os("--points"),
        inputs[0].as_os_str(),
        os("--gt"),
        sim.join("label_2/000000.txt").as_os_str(),
        os("--calib"),
        sim.join("calib/000000.txt").as_os_str(),
        os("--out"),
        png.as_os_str(),
    ]);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);

    // Boxes straight from the scene against labels read through the written calib.
    let exact = dir.path().join("scene-boxes");
    scene_predictions(&exact, 0.0);
    assert_all_ap(&eval(&sim, &exact), 1.0, "scene boxes");
    // The control: the same boxes 1 m off overlap a 3.2-4.9 m car by IoU < 0.7.
    let shifted = dir.path().join("shifted");
    scene_predictions(&shifted, 1.0);
    let report = eval(&sim, &shifted);
    assert_eq!(report["ap_0.7"]["0-70"].as_f64(), Some(0.0), "{report}");

    // The labels themselves as KITTI results, scored.
    let pred = dir.path().join("labels-as-results");
    std::fs::create_dir_all(&pred).unwrap();
    for name in frame_names() {
        let labels = read_labels(&sim.join(format!("label_2/{name}.txt"))).unwrap();
        let lines: String = labels
            .iter()
            .filter(|l| l.kind == "Car")
            .enumerate()
            .map(|(k, l)| {
                Label {
                    score: Some(1.0 - 0.01 * k as f64),
                    ..l.clone()
                }
                .to_line()
                    + "\n"
            })
            .collect();
        std::fs::write(pred.join(format!("{name}.txt")), lines).unwrap();
    }
    let report = eval(&sim, &pred);
    assert_all_ap(&report, 1.0, "labels as results");
    // KITTI's devkit: each of the n true positives serves one of its 41 recall samples,
    // so a perfect set of n < 41 counted cars scores (n - 1)/40 (R40) and ceil(n/4)/11
    // (R11, every fourth sample), and 1 from 41 on.
    for difficulty in ["easy", "moderate", "hard"] {
        let n = report["kitti_bev"]["ground_truth"][difficulty]
            .as_u64()
            .unwrap() as usize;
        let perfect = [
            ("r11", n.min(41).div_ceil(4) as f64 / 11.0),
            ("r40", n.min(41).saturating_sub(1) as f64 / 40.0),
        ];
        for (table, expected) in perfect {
            if let Some(ap) = report["kitti_bev"][table][difficulty].as_f64() {
                assert!(
                    (ap - expected).abs() < AP_TOLERANCE,
                    "{table} {difficulty} = {ap}, expected {expected} ({n} cars)"
                );
            }
        }
    }
}

#[test]
fn output_folder_is_protected_and_runs_resume_identically() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let first = simulate(&sim, &["--threads", "1"]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let before = snapshot(&sim);

    let refused = simulate(&sim, &[]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && err.contains("not empty") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    // An interrupted run: one frame's label missing; --resume redoes only that frame.
    std::fs::remove_file(sim.join("label_2/000001.txt")).unwrap();
    let resumed = simulate(&sim, &["--resume", "--threads", "2"]);
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(
        resumed.status.success() && stdout.contains("simulated 1 frames (1 kept"),
        "{stdout}"
    );
    assert!(snapshot(&sim) == before, "resumed run differs");

    let forced = simulate(&sim, &["--force", "--threads", "2"]);
    assert!(forced.status.success());
    assert!(
        snapshot(&sim) == before,
        "a second run with two threads differs from the first with one"
    );

    let other_seed = pixor(&[
        os("simulate"),
        os("--out"),
        sim.as_os_str(),
        os("--frames"),
        os("2"),
        os("--seed"),
        os("8"),
        os("--resume"),
    ]);
    let err = String::from_utf8_lossy(&other_seed.stderr);
    assert!(
        !other_seed.status.success() && err.contains("simulation.json") && err.contains("seed"),
        "{err}"
    );
}
