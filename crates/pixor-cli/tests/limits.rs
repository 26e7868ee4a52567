//! Limits: inputs far larger than any real frame, through the `pixor` binary. Each must
//! finish within a memory bound or fail with a one-line error naming the file; never a
//! panic, a hang or an out-of-memory kill.
//!
//! Every child runs under an address-space limit ([`ADDRESS_SPACE_LIMIT`]) so that a
//! regression fails here instead of pushing the machine into the OOM killer, and its
//! peak resident memory is read from `wait4`'s rusage (`ru_maxrss`).

use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use prost::Message;
use tract_onnx::pb;

const MIB: u64 = 1 << 20;
const GIB: u64 = 1 << 30;
/// A guard, not the bound under test: far above every bound asserted below.
const ADDRESS_SPACE_LIMIT: u64 = 4 * GIB;
/// Longer than any run here takes in a debug build (the slowest, a million predictions,
/// takes ~16 s alone), short enough that a hang fails the test instead of CI.
const TIMEOUT: Duration = Duration::from_secs(180);

/// What a finished child did, and its peak resident memory.
struct Measured {
    success: bool,
    /// The signal that ended it, if one did.
    signal: Option<i32>,
    stderr: String,
    peak_rss: u64,
}

impl Measured {
    fn assert_clean(&self, context: &str) {
        assert_eq!(
            self.signal, None,
            "{context}: killed by a signal; stderr:\n{}",
            self.stderr
        );
        assert!(
            !self.stderr.contains("panicked"),
            "{context}: a panic:\n{}",
            self.stderr
        );
    }

    /// A failure whose stderr has a line naming `file` and every one of `reasons`.
    fn assert_one_line_error(&self, context: &str, file: &Path, reasons: &[&str]) {
        self.assert_clean(context);
        assert!(
            !self.success,
            "{context}: exited 0; stderr:\n{}",
            self.stderr
        );
        let file = file.display().to_string();
        let line = self.stderr.lines().find(|l| l.contains(&file));
        let line =
            line.unwrap_or_else(|| panic!("{context}: no line names {file}:\n{}", self.stderr));
        for reason in reasons {
            assert!(
                line.contains(reason),
                "{context}: {reason:?} not in {line:?}"
            );
        }
    }
}

/// Runs `pixor args`, stdout and stderr to files in `dir`, killed after [`TIMEOUT`].
fn pixor<S: AsRef<OsStr>>(dir: &Path, args: &[S]) -> Measured {
    let (stdout, stderr) = (dir.join("stdout"), dir.join("stderr"));
    let mut command = Command::new(env!("CARGO_BIN_EXE_pixor"));
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::fs::File::create(&stderr).unwrap());
    // SAFETY: setrlimit is async-signal-safe and touches no state of the parent.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: ADDRESS_SPACE_LIMIT,
                rlim_max: ADDRESS_SPACE_LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    // Reaped by wait4 below, which std's Child::wait cannot do: it returns no rusage.
    #[allow(clippy::zombie_processes)]
    let child = command.spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let started = Instant::now();
    let (mut status, mut usage) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    loop {
        // SAFETY: pid is our own child, not yet reaped (std's Child is never waited on).
        let reaped = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        assert!(reaped >= 0, "wait4: {}", std::io::Error::last_os_error());
        if reaped == pid {
            break;
        }
        if started.elapsed() > TIMEOUT {
            unsafe {
                libc::kill(pid, libc::SIGKILL);
                libc::wait4(pid, &mut status, 0, &mut usage);
            }
            panic!(
                "pixor {:?} still running after {TIMEOUT:?}: a hang",
                args.iter().map(|a| a.as_ref()).collect::<Vec<_>>()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Measured {
        success: libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        signal: libc::WIFSIGNALED(status).then(|| libc::WTERMSIG(status)),
        stderr: std::fs::read_to_string(&stderr).unwrap(),
        // Linux reports ru_maxrss in KiB.
        peak_rss: usage.ru_maxrss as u64 * 1024,
    }
}

/// `pixor detect --model MODEL [--out OUT] INPUT...` run in `dir`, measured.
fn detect(dir: &Path, model: &Path, out: Option<&Path>, inputs: &[&Path]) -> Measured {
    let mut args = vec![OsStr::new("detect"), "--model".as_ref(), model.as_os_str()];
    if let Some(out) = out {
        args.extend([OsStr::new("--out"), out.as_os_str()]);
    }
    args.extend(inputs.iter().map(|p| p.as_os_str()));
    pixor(dir, &args)
}

fn golden_model() -> PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

/// SplitMix64, for inputs too large to write out by hand.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// Points of the sweep: 16 bytes each, 10 million is 160 MB.
const HUGE_CLOUD_POINTS: usize = 10_000_000;

#[test]
fn ten_million_points_are_detected_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("huge.bin");
    let mut rng = Rng(10_000_000);
    let mut bytes = Vec::with_capacity(16 * HUGE_CLOUD_POINTS);
    for k in 0..HUGE_CLOUD_POINTS {
        // Around the tiny model's 12.8 m ROI, half of it outside; every 1000th point NaN.
        let z = if k % 1000 == 0 {
            f32::NAN
        } else {
            rng.range(-3.0, 2.0)
        };
        for v in [rng.range(-6.4, 19.2), rng.range(-12.8, 12.8), z, rng.unit()] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(&bin, &bytes).unwrap();
    drop(bytes);
    let out = dir.path().join("out");
    let run = detect(dir.path(), &golden_model(), Some(&out), &[&bin]);
    run.assert_clean("10M points");
    assert!(run.success, "10M points: failed:\n{}", run.stderr);
    let detections: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("huge.json")).unwrap()).unwrap();
    assert!(detections.is_array(), "{detections}");
    // Per point the pipeline holds at most the file's bytes and the parsed point (16 B
    // each, not both past parsing), the voxelizer's point code (16 B) and its row and
    // channel entries (12 B): under 60 B, 600 MB for 10M points, plus the tiny model's
    // runtime (~50 MB). 1 GiB leaves room for the allocator; a copy more of the cloud
    // than that reasoning allows would show. The file alone must show: that is the floor.
    let file_size = (16 * HUGE_CLOUD_POINTS) as u64;
    eprintln!("10M points: peak RSS {} MiB", run.peak_rss / MIB);
    assert!(
        run.peak_rss >= file_size,
        "peak RSS {} B is below the file's size: not measured?",
        run.peak_rss
    );
    assert!(
        run.peak_rss < GIB,
        "peak RSS {} MiB for 10M points (bound 1024 MiB)",
        run.peak_rss / MIB
    );
}

/// The golden model with its `pixor.config` rewritten by `edit`; when `shapes` is given,
/// the graph's declared input and output shapes too (so that the config's shape checks
/// pass and only its size remains to refuse).
fn edited_model(path: &Path, edit: impl Fn(&mut serde_json::Value), shapes: Option<[[i64; 4]; 3]>) {
    let mut model = pb::ModelProto::decode(&*std::fs::read(golden_model()).unwrap()).unwrap();
    let entry = model
        .metadata_props
        .iter_mut()
        .find(|p| p.key == "pixor.config")
        .expect("golden model has a config");
    let mut config: serde_json::Value = serde_json::from_str(&entry.value).unwrap();
    edit(&mut config);
    entry.value = config.to_string();
    if let Some(shapes) = shapes {
        let graph = model.graph.as_mut().unwrap();
        let initializers: Vec<String> = graph.initializer.iter().map(|t| t.name.clone()).collect();
        let input = graph
            .input
            .iter_mut()
            .filter(|i| !initializers.contains(&i.name));
        for (value, shape) in input.chain(graph.output.iter_mut()).zip(shapes) {
            let Some(pb::type_proto::Value::TensorType(tensor)) =
                value.r#type.as_mut().and_then(|t| t.value.as_mut())
            else {
                panic!("{} is not a tensor", value.name)
            };
            for (dim, v) in tensor.shape.as_mut().unwrap().dim.iter_mut().zip(shape) {
                dim.value = Some(pb::tensor_shape_proto::dimension::Value::DimValue(v));
            }
        }
    }
    std::fs::write(path, model.encode_to_vec()).unwrap();
}

#[test]
fn a_config_claiming_an_absurd_grid_is_refused_naming_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("empty.bin");
    std::fs::write(&bin, b"").unwrap();
    // A kilometre square at 1 cm: 1e8 cells a side, 3.8e17 floats.
    let model = dir.path().join("absurd.onnx");
    edited_model(
        &model,
        |c| {
            c["roi"]["x"] = serde_json::json!([0.0, 1e6]);
            c["roi"]["y"] = serde_json::json!([0.0, 1e6]);
            c["resolution"]["xy"] = serde_json::json!(0.01);
        },
        None,
    );
    let run = detect(dir.path(), &model, None, &[&bin]);
    run.assert_one_line_error("absurd grid", &model, &["cells along x"]);
    assert!(
        run.peak_rss < 256 * MIB,
        "absurd grid: peak RSS {} MiB before refusing",
        run.peak_rss / MIB
    );
}

#[test]
fn a_grid_within_the_config_limits_but_beyond_memory_fails_cleanly() {
    // The largest input `pixor.config` admits: 2 channels × 32768 × 32768 = 2^31 floats
    // (8 GiB), exported as a real graph of that size, so that tract accepts it and only
    // memory remains to refuse it. Under the 4 GiB address-space limit its allocations
    // must fail, and a failed allocation must be an error.
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("empty.bin");
    std::fs::write(&bin, b"").unwrap();
    let golden = std::fs::read_to_string(
        pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.toml"),
    )
    .unwrap();
    let profile = golden
        .replace(
            r#"roi = { x = [0.0, 12.8], y = [-6.4, 6.4], z = [-2.5, 1.0] }"#,
            r#"roi = { x = [0.0, 3276.8], y = [0.0, 3276.8], z = [-2.5, 1.0] }"#,
        )
        .replace(
            "resolution = { xy = 0.1, z = 0.1 }",
            "resolution = { xy = 0.1, z = 3.5 }",
        )
        .replace(r#"out_of_range = "channels""#, r#"out_of_range = "drop""#);
    assert_ne!(
        profile, golden,
        "the golden profile's lines changed: update this test"
    );
    let (toml, model) = (
        dir.path().join("huge-grid.toml"),
        dir.path().join("huge-grid.onnx"),
    );
    std::fs::write(&toml, profile).unwrap();
    let export = pixor(
        dir.path(),
        &[
            OsStr::new("export"),
            "--config".as_ref(),
            toml.as_os_str(),
            "--seed".as_ref(),
            "1".as_ref(),
            "--out".as_ref(),
            model.as_os_str(),
        ],
    );
    assert!(
        export.success,
        "exporting the 2^31-float profile: {}",
        export.stderr
    );
    let run = detect(dir.path(), &model, None, &[&bin]);
    run.assert_one_line_error("2^31-float grid", &model, &["allocate"]);
}

#[test]
fn a_large_grid_on_a_graph_that_cannot_take_it_is_refused_before_allocating_the_grid() {
    // 2 channels × 16384 × 16384 declared, but the golden graph's first conv takes 38.
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("empty.bin");
    std::fs::write(&bin, b"").unwrap();
    let model = dir.path().join("wrong-graph.onnx");
    let side = 16384i64;
    edited_model(
        &model,
        |c| {
            c["roi"] =
                serde_json::json!({ "x": [0.0, 1638.4], "y": [0.0, 1638.4], "z": [-2.5, 1.0] });
            c["resolution"] = serde_json::json!({ "xy": 0.1, "z": 3.5 });
            c["channels"] = serde_json::json!(["occupancy_z00", "reflectance_mean"]);
            c["input_shape"] = serde_json::json!([1, 2, side, side]);
        },
        Some([
            [1, 2, side, side],
            [1, 1, side / 4, side / 4],
            [1, 6, side / 4, side / 4],
        ]),
    );
    let run = detect(dir.path(), &model, None, &[&bin]);
    run.assert_one_line_error("graph refusing the grid", &model, &["tract"]);
    assert!(
        run.peak_rss < 512 * MIB,
        "peak RSS {} MiB to refuse the model",
        run.peak_rss / MIB
    );
}

/// A synthetic KITTI label line: a car at (x, z) in the camera frame.
fn label_line(rng: &mut Rng, score: bool) -> String {
    let (x, z, ry) = (
        rng.range(-20.0, 20.0),
        rng.range(5.0, 70.0),
        rng.range(-3.1, 3.1),
    );
    let line = format!(
        "Car 0.00 0 0.00 100.00 150.00 200.00 250.00 1.50 1.60 3.90 {x:.2} 1.50 {z:.2} {ry:.2}"
    );
    if score {
        format!("{line} {:.4}\n", rng.unit())
    } else {
        line + "\n"
    }
}

/// Writes `gt/000001.txt` and `pred/000001.txt` with these many lines; the frame's
/// calibration is the shared KITTI frame 000001's, read where it lies.
fn eval_frame(dir: &Path, gt_lines: usize, pred_lines: usize) -> [PathBuf; 2] {
    let mut rng = Rng(gt_lines as u64 ^ (pred_lines as u64) << 32);
    let [gt, pred] = ["gt", "pred"].map(|d| dir.join(d));
    for (folder, lines, score) in [(&gt, gt_lines, false), (&pred, pred_lines, true)] {
        std::fs::create_dir(folder).unwrap();
        let text: String = (0..lines).map(|_| label_line(&mut rng, score)).collect();
        std::fs::write(folder.join("000001.txt"), text).unwrap();
    }
    [gt, pred]
}

fn eval(dir: &Path, gt: &Path, pred: &Path) -> Measured {
    let calib = pixor_testkit::kitti_dir().join("calib");
    pixor(
        dir,
        &[
            OsStr::new("eval"),
            "--gt".as_ref(),
            gt.as_os_str(),
            "--pred".as_ref(),
            pred.as_os_str(),
            "--calib".as_ref(),
            calib.as_os_str(),
        ],
    )
}

/// Lines of the oversized label files: KITTI frames have tens of objects.
const MILLION: usize = 1_000_000;
/// A million labels take ~80 MB of text and ~150 B each parsed (~230 MB together),
/// plus per ground truth and detection the evaluator's bookkeeping; 1 GiB bounds it.
const EVAL_MEMORY_BOUND: u64 = GIB;

#[test]
fn a_million_ground_truth_lines_without_predictions_evaluate_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let [gt, pred] = eval_frame(dir.path(), MILLION, 0);
    let run = eval(dir.path(), &gt, &pred);
    run.assert_clean("1M ground truths");
    assert!(run.success, "1M ground truths: failed:\n{}", run.stderr);
    eprintln!(
        "1M ground truths, no detections: peak RSS {} MiB",
        run.peak_rss / MIB
    );
    assert!(
        run.peak_rss < EVAL_MEMORY_BOUND,
        "peak RSS {} MiB",
        run.peak_rss / MIB
    );
}

#[test]
fn a_million_prediction_lines_evaluate_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let [gt, pred] = eval_frame(dir.path(), 10, MILLION);
    let run = eval(dir.path(), &gt, &pred);
    run.assert_clean("1M predictions");
    assert!(run.success, "1M predictions: failed:\n{}", run.stderr);
    eprintln!(
        "1M predictions, 10 ground truths: peak RSS {} MiB",
        run.peak_rss / MIB
    );
    assert!(
        run.peak_rss < EVAL_MEMORY_BOUND,
        "peak RSS {} MiB",
        run.peak_rss / MIB
    );
}

/// Detections in a frame as `pixor detect` may write them: `pre_nms_top_k` of the profiles.
const DETECTIONS_PER_FRAME: usize = 1000;

#[test]
fn a_million_ground_truth_lines_with_a_frame_of_detections_evaluate_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let [gt, pred] = eval_frame(dir.path(), MILLION, DETECTIONS_PER_FRAME);
    let run = eval(dir.path(), &gt, &pred);
    run.assert_clean("1M ground truths, 1000 detections");
    assert!(run.success, "failed:\n{}", run.stderr);
    eprintln!(
        "1M ground truths, 1000 detections: peak RSS {} MiB",
        run.peak_rss / MIB
    );
    assert!(
        run.peak_rss < EVAL_MEMORY_BOUND,
        "peak RSS {} MiB",
        run.peak_rss / MIB
    );
}

#[test]
fn a_cut_bin_is_a_one_line_error_and_an_empty_bin_an_empty_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, empty) = (dir.path().join("cut.bin"), dir.path().join("empty.bin"));
    std::fs::write(&cut, [0u8; 33]).unwrap();
    std::fs::write(&empty, b"").unwrap();
    let out = dir.path().join("out");
    let run = detect(dir.path(), &golden_model(), Some(&out), &[&cut, &empty]);
    run.assert_one_line_error("33-byte .bin", &cut, &["33 bytes"]);
    assert!(
        run.stderr.contains("1 of 2 frame(s) failed"),
        "{}",
        run.stderr
    );
    assert!(
        !out.join("cut.json").exists(),
        "a frame that failed left an output"
    );
    let detections: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("empty.json")).unwrap()).unwrap();
    assert!(detections.is_array(), "empty sweep: {detections}");
}
