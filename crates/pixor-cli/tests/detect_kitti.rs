//! `pixor detect` on the real KITTI frames, checked stage by stage against the
//! Python references (voxelizer bit for bit, decoding + shapely NMS), its KITTI
//! output parsed back, and a batch with broken frames.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pixor<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exports `profile` through `pixor export --weights`, with seeded weights whose
/// BatchNorms have non-trivial statistics, so every layer shapes the outputs.
fn export(profile: &str, dir: &Path) -> PathBuf {
    let config = pixor_testkit::workspace_root()
        .join("models")
        .join(format!("{profile}.toml"));
    let mut net =
        pixor_builder::Network::from_profile(&pixor_builder::Profile::load(&config).unwrap(), 11)
            .unwrap();
    net.graph.randomize_batch_norms(12);
    let weights = dir.join(format!("{profile}.safetensors"));
    pixor_builder::weights::export(&net.graph, &weights).unwrap();
    let out = dir.join(format!("{profile}.onnx"));
    let o = pixor(&[
        OsStr::new("export"),
        "--config".as_ref(),
        config.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--weights".as_ref(),
        weights.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

/// Every cell passes a threshold of 0, so decoding and NMS see the full
/// pre_nms_top_k candidates of each frame.
const ALL_CELLS: &str = "0.0";

fn detect_and_verify(profile: &str) {
    let dir = tempfile::tempdir().unwrap();
    let model = export(profile, dir.path());
    // Full sweeps and camera-view crops share frame names: one run per folder.
    for sub in ["velodyne", "velodyne_reduced"] {
        let input = pixor_testkit::kitti_dir().join(sub);
        let (out, dump) = (
            dir.path().join(format!("{sub}.out")),
            dir.path().join(format!("{sub}.dump")),
        );
        let o = pixor(&[
            OsStr::new("detect"),
            "--model".as_ref(),
            model.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--dump".as_ref(),
            dump.as_os_str(),
            "--score-threshold".as_ref(),
            ALL_CELLS.as_ref(),
            "--threads".as_ref(),
            "2".as_ref(),
            input.as_os_str(),
        ]);
        assert!(o.status.success(), "{profile} {sub}: {}", stderr(&o));
        let bins: Vec<PathBuf> = pixor_testkit::kitti_velodyne_files()
            .into_iter()
            .filter(|p| p.parent().unwrap().ends_with(sub))
            .collect();
        for bin in &bins {
            let frame = bin.file_stem().unwrap().to_string_lossy();
            let json: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("{frame}.json"))).unwrap(),
            )
            .unwrap();
            assert!(
                !json.as_array().unwrap().is_empty(),
                "{frame}: threshold 0 keeps some boxes"
            );
        }
        let Some(python) = pixor_testkit::python() else {
            continue;
        };
        let mut args: Vec<&OsStr> = vec![
            "--model".as_ref(),
            model.as_os_str(),
            "--dump".as_ref(),
            dump.as_os_str(),
            "--detections".as_ref(),
            out.as_os_str(),
            "--score-threshold".as_ref(),
            ALL_CELLS.as_ref(),
        ];
        args.extend(bins.iter().map(|b| b.as_os_str()));
        let report: serde_json::Value = serde_json::from_str(&pixor_testkit::run_tool(
            &python,
            "detect_reference.py",
            &args,
        ))
        .unwrap();
        assert_eq!(report["ok"], true, "{report:#}");
        assert_eq!(report["frames"].as_object().unwrap().len(), bins.len());
    }
}

#[test]
fn paper_profile_detect_matches_the_references_on_every_frame() {
    detect_and_verify("pixor-kitti");
}

#[test]
fn philip_huang_profile_detect_matches_the_references_on_every_frame() {
    detect_and_verify("pixor-ph-kitti");
}

#[test]
fn kitti_format_output_parses_and_a_batch_survives_bad_frames() {
    let dir = tempfile::tempdir().unwrap();
    let model = export("pixor-ph-kitti", dir.path());
    let kitti = pixor_testkit::kitti_dir();
    let good = [
        kitti.join("velodyne/000001.bin"),
        kitti.join("velodyne/000008.bin"),
    ];
    let truncated = dir.path().join("000002.bin");
    let bytes = std::fs::read(kitti.join("velodyne/000002.bin")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() - 5]).unwrap();
    let missing = dir.path().join("000003.bin");
    let out = dir.path().join("labels");
    let o = pixor(&[
        OsStr::new("detect"),
        "--model".as_ref(),
        model.as_os_str(),
        "--format".as_ref(),
        "kitti".as_ref(),
        "--calib-dir".as_ref(),
        kitti.join("calib").as_os_str(),
        "--image-sizes".as_ref(),
        kitti.join("image_2_sizes.csv").as_os_str(),
        "--score-threshold".as_ref(),
        ALL_CELLS.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        good[0].as_os_str(),
        truncated.as_os_str(),
        missing.as_os_str(),
        good[1].as_os_str(),
    ]);
    assert!(
        !o.status.success(),
        "some frames failed: the exit code says so"
    );
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains(&format!("{}: ", truncated.display())) && err.contains("16"),
        "names the truncated file and why: {err}"
    );
    assert!(
        err.contains(&format!("{}: ", missing.display())),
        "names the missing file: {err}"
    );
    assert!(err.contains("2 of 4 frame(s) failed"), "{err}");
    for frame in ["000001", "000008"] {
        let labels = pixor_kitti::read_labels(&out.join(format!("{frame}.txt"))).unwrap();
        assert!(!labels.is_empty(), "{frame}");
        for l in &labels {
            assert_eq!(l.kind, "Car");
            assert!(l.score.is_some());
            assert!(l.bbox[0] <= l.bbox[2] && l.bbox[1] <= l.bbox[3], "{l:?}");
        }
    }
    let written: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut written = written;
    written.sort();
    assert_eq!(
        written,
        ["000001.txt", "000008.txt"],
        "no partial or temporary files"
    );
}

#[test]
fn bad_models_are_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bin = pixor_testkit::kitti_dir().join("velodyne/000001.bin");
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, [0x08, 0x08]).unwrap();
    let o = pixor(&[
        OsStr::new("detect"),
        "--model".as_ref(),
        junk.as_os_str(),
        bin.as_os_str(),
    ]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("junk.onnx") && err.contains("pixor.config"),
        "{err}"
    );
}
