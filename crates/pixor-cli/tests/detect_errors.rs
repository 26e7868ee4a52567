//! `pixor detect` refuses inconsistent models and broken calibration in one line, naming the file.

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

use pixor_builder::{onnx_write, Network, Profile};

fn pixor<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

fn one_line_error(o: &Output, needles: &[&str]) {
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

fn small_paper_network() -> Network {
    let path = pixor_testkit::workspace_root().join("models/pixor-kitti.toml");
    let mut profile = Profile::load(&path).unwrap();
    profile.detector.roi.x = [0.0, 12.8];
    profile.detector.roi.y = [-6.4, 6.4];
    Network::from_profile(&profile, 0).unwrap()
}

#[test]
fn a_model_whose_input_disagrees_with_its_config_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let net = small_paper_network();
    // A valid configuration, but for the full 800 × 700 grid the graph was not built for.
    let full = Profile::load(&pixor_testkit::workspace_root().join("models/pixor-kitti.toml"))
        .unwrap()
        .detector_config();
    let model = dir.path().join("mismatch.onnx");
    std::fs::write(&model, onnx_write::to_bytes(&net.graph, &full)).unwrap();
    let bin = pixor_testkit::kitti_dir().join("velodyne/000001.bin");
    let o = pixor(&[
        OsStr::new("detect"),
        "--model".as_ref(),
        model.as_os_str(),
        bin.as_os_str(),
    ]);
    one_line_error(
        &o,
        &["mismatch.onnx", "[1, 38, 128, 128]", "[1, 38, 800, 700]"],
    );
}

#[test]
fn missing_and_malformed_calibration_name_the_calib_file() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("small.onnx");
    small_paper_network().write_onnx(&model).unwrap();
    let calib_dir = dir.path().join("calib");
    std::fs::create_dir(&calib_dir).unwrap();
    let real =
        std::fs::read_to_string(pixor_testkit::kitti_dir().join("calib/000001.txt")).unwrap();
    let broken: String = real
        .lines()
        .filter(|l| !l.starts_with("Tr_velo_to_cam"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(calib_dir.join("000001.txt"), broken).unwrap();
    let kitti = pixor_testkit::kitti_dir();
    let out = dir.path().join("out");
    let o = pixor(&[
        OsStr::new("detect"),
        "--model".as_ref(),
        model.as_os_str(),
        "--format".as_ref(),
        "kitti".as_ref(),
        "--calib-dir".as_ref(),
        calib_dir.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        kitti.join("velodyne/000001.bin").as_os_str(),
        kitti.join("velodyne/000002.bin").as_os_str(),
    ]);
    let malformed = calib_dir.join("000001.txt");
    let missing = calib_dir.join("000002.txt");
    one_line_error(
        &o,
        &[
            &malformed.display().to_string(),
            "Tr_velo_to_cam",
            &missing.display().to_string(),
            "2 of 2 frame(s) failed",
        ],
    );
    assert!(!Path::new(&out.join("000001.txt")).exists());
}

#[test]
fn kitti_format_without_calibration_is_a_usage_error() {
    let o = pixor(&["detect", "--model", "m.onnx", "--format", "kitti", "x.bin"]);
    one_line_error(&o, &["--calib-dir"]);
}

#[test]
fn a_mistyped_kernel_choice_or_a_retired_variable_is_refused_in_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("small.onnx");
    small_paper_network().write_onnx(&model).unwrap();
    let bin = pixor_testkit::kitti_dir().join("velodyne/000001.bin");
    let detect = |env: &[(&str, &str)]| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_pixor"));
        command.env_remove("PIXOR_KERNELS");
        for (k, v) in env {
            command.env(k, v);
        }
        command
            .args([
                OsStr::new("detect"),
                "--model".as_ref(),
                model.as_os_str(),
                "--out".as_ref(),
                dir.path().join("out").as_os_str(),
                bin.as_os_str(),
            ])
            .output()
            .unwrap()
    };
    for (variable, value, needle) in [
        (
            "PIXOR_KERNELS",
            "avx-512",
            "auto, avx512, avx2, neon, portable",
        ),
        (
            "PIXOR_KERNELS",
            "sse4.1",
            "auto, avx512, avx2, neon, portable",
        ),
        ("PIXOR_VOXELIZE_SIMD", "sse4.1", "no longer read"),
        ("PIXOR_DIRECT_CONV", "0", "no longer read"),
    ] {
        let o = detect(&[(variable, value)]);
        one_line_error(&o, &[&format!("{variable}=\"{value}\""), needle]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(
            !dir.path().join("out/000001.json").exists(),
            "{variable}={value}: detect wrote output anyway"
        );
    }
    // A path the CPU lacks is refused naming what it runs; the ones it has run.
    for kernels in ["auto", "avx512", "avx2", "neon", "portable"] {
        let o = detect(&[("PIXOR_KERNELS", kernels)]);
        let runs = kernels
            .parse::<pixor_runtime::Kernels>()
            .unwrap()
            .runs_here();
        if runs {
            assert!(
                o.status.success(),
                "{kernels}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        } else {
            one_line_error(
                &o,
                &[&format!("the {kernels} kernels do not run on this CPU")],
            );
        }
    }
}
