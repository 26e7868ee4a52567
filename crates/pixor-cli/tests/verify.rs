//! `pixor verify` on the real KITTI frames for the paper and philip-huang profiles,
//! against onnxruntime and OpenVINO, a self-contained export's stages, a further runtime
//! by its adapter, a deliberately broken stage named in the exit, and `detect --backend`
//! on tract, onnxruntime and OpenVINO.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pixor_runtime::Kernels;
use pixor_verify::{compare_detections, BoxSets, Decisions, ScoredBox};

fn pixor<S: AsRef<OsStr>>(args: &[S], ort: Option<&Path>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_pixor"));
    command.args(args).env_remove("ORT_DYLIB_PATH");
    if let Some(lib) = ort {
        command.env("ORT_DYLIB_PATH", lib);
    }
    command.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A model of `profile` with seeded weights and BatchNorm statistics, so every layer
/// shapes the outputs.
fn export(profile: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("model.onnx");
    let o = pixor(
        &[
            OsStr::new("export"),
            "--config".as_ref(),
            profile.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--seed".as_ref(),
            "11".as_ref(),
            "--random-bn-stats".as_ref(),
            "12".as_ref(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn model_profile(name: &str) -> PathBuf {
    pixor_testkit::workspace_root()
        .join("models")
        .join(format!("{name}.toml"))
}

/// Verification environment: the venv's Python and onnxruntime library, or a skip.
fn environment() -> Option<(PathBuf, PathBuf)> {
    Some((pixor_testkit::python()?, pixor_testkit::ort_library()?))
}

/// Every cell passes a threshold of 0: decoding and NMS see the full top-k.
const ALL_CELLS: &str = "0.0";

fn verify(
    model: &Path,
    inputs: &[PathBuf],
    python: &Path,
    ort: &Path,
    extra: &[&str],
) -> (Output, serde_json::Value) {
    let json = model.with_extension("verify.json");
    let mut args: Vec<&OsStr> = vec![
        "verify".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--python".as_ref(),
        python.as_os_str(),
    ];
    args.extend(["--threads", "2", "--score-threshold", ALL_CELLS, "--json"].map(OsStr::new));
    args.push(json.as_os_str());
    args.extend(extra.iter().map(OsStr::new));
    args.extend(inputs.iter().map(|p| p.as_os_str()));
    let o = pixor(&args, Some(ort));
    let report = serde_json::from_str(
        &std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("{e}: {}", stderr(&o))),
    )
    .unwrap();
    (o, report)
}

fn passes_on_every_real_frame(profile: &str) {
    let Some((python, ort)) = environment() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let model = export(&model_profile(profile), dir.path());
    // Every kernel path this host runs, forced.
    let paths = Kernels::PATHS.into_iter().filter(|&k| {
        k == Kernels::Portable
            || pixor_testkit::isa_runs_or_skip(
                "pixor verify on the real frames",
                k.name(),
                k.runs_here(),
            )
    });
    // Full sweeps and camera-view crops share frame names: one run per folder.
    for (kernels, sub) in paths.flat_map(|k| ["velodyne", "velodyne_reduced"].map(|sub| (k, sub))) {
        let (o, report) = verify(
            &model,
            &[pixor_testkit::kitti_dir().join(sub)],
            &python,
            &ort,
            &["--kernels", kernels.name()],
        );
        assert!(
            o.status.success(),
            "{profile} {sub} ({kernels}): {}\n{}",
            stderr(&o),
            String::from_utf8_lossy(&o.stdout)
        );
        assert_eq!(report["ok"], true);
        let ours = report["ours"].as_str().unwrap();
        assert!(ours.contains(&format!("{kernels} kernels")), "{ours}");
        let frames = report["frames"].as_array().unwrap();
        let expected = pixor_testkit::kitti_velodyne_files()
            .iter()
            .filter(|p| p.parent().unwrap().ends_with(sub))
            .count();
        assert_eq!(frames.len(), expected);
        for f in frames {
            assert_eq!(f["voxels"]["differing"], 0, "{f}");
            assert!(f["voxels"]["cells"].as_u64().unwrap() > 0);
            assert_eq!(f["network"]["same_input"], true);
            assert!(
                f["detections"]["matched"].as_u64().unwrap() > 0,
                "threshold 0 keeps boxes: {f}"
            );
        }
    }
}

#[test]
fn verify_passes_on_the_real_frames_with_the_paper_profile() {
    passes_on_every_real_frame("pixor-kitti");
}

#[test]
fn verify_passes_on_the_real_frames_with_the_philip_huang_profile() {
    passes_on_every_real_frame("pixor-ph-kitti");
}

fn golden_tiny() -> PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

#[test]
fn a_broken_stage_fails_verify_and_is_named() {
    let Some((python, ort)) = environment() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tiny.onnx");
    std::fs::copy(golden_tiny(), &model).unwrap();
    let frame = pixor_testkit::kitti_dir().join("velodyne/000008.bin");
    let (clean, _) = verify(&model, std::slice::from_ref(&frame), &python, &ort, &[]);
    assert!(clean.status.success(), "{}", stderr(&clean));
    for stage in ["voxels", "network", "detections"] {
        let (o, report) = verify(
            &model,
            std::slice::from_ref(&frame),
            &python,
            &ort,
            &["--inject-fault", stage],
        );
        assert!(!o.status.success(), "{stage}: a broken stage must fail");
        let message = stderr(&o);
        assert!(
            message.contains(&format!("000008 at {stage}")),
            "{stage}: {message}"
        );
        assert_eq!(report["ok"], false);
        assert_eq!(
            report["frames"][0]["failed_stages"],
            serde_json::json!([stage]),
            "only the broken stage fails"
        );
        let table = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(table.contains("FAIL"), "{table}");
        if stage == "voxels" {
            assert_eq!(report["frames"][0]["voxels"]["differing"], 1);
            assert!(
                table.contains("cell c"),
                "the differing cell is listed: {table}"
            );
        }
    }
}

#[test]
fn a_missing_onnxruntime_library_is_one_clear_error() {
    let frame = pixor_testkit::kitti_dir().join("velodyne/000008.bin");
    let golden = golden_tiny();
    let o = pixor(
        &[
            OsStr::new("verify"),
            "--model".as_ref(),
            golden.as_os_str(),
            frame.as_os_str(),
        ],
        None,
    );
    assert!(!o.status.success());
    let message = stderr(&o);
    assert_eq!(message.trim().lines().count(), 1, "{message}");
    assert!(
        message.contains("--ort-lib") && message.contains("ORT_DYLIB_PATH"),
        "{message}"
    );
    let o = pixor(
        &[
            OsStr::new("detect"),
            "--backend".as_ref(),
            "ort".as_ref(),
            "--ort-lib".as_ref(),
            "/nonexistent/libonnxruntime.so".as_ref(),
            "--model".as_ref(),
            golden.as_os_str(),
            frame.as_os_str(),
        ],
        None,
    );
    assert!(!o.status.success());
    let message = stderr(&o);
    assert!(
        message.contains("/nonexistent/libonnxruntime.so") && message.trim().lines().count() == 1,
        "{message}"
    );
    // Another runtime's library named by mistake: refused in one line, no panic.
    let ort = pixor_testkit::ort_library().map(|p| p.display().to_string());
    let mut cases = vec![
        (None, "--openvino-lib"),
        (
            Some("/nonexistent/libopenvino_c.so"),
            "/nonexistent/libopenvino_c.so",
        ),
    ];
    if let Some(ort) = &ort {
        cases.push((Some(ort.as_str()), "not OpenVINO's C API library"));
    }
    for (flag, expected) in cases {
        let mut args: Vec<&OsStr> = vec![
            "detect".as_ref(),
            "--backend".as_ref(),
            "openvino".as_ref(),
            "--model".as_ref(),
            golden.as_os_str(),
            frame.as_os_str(),
        ];
        if let Some(path) = flag {
            args.extend([OsStr::new("--openvino-lib"), OsStr::new(path)]);
        }
        let o = Command::new(env!("CARGO_BIN_EXE_pixor"))
            .args(&args)
            .env_remove("PIXOR_OPENVINO_LIB")
            .output()
            .unwrap();
        assert!(!o.status.success());
        let message = stderr(&o);
        assert!(
            message.contains(expected) && message.trim().lines().count() == 1,
            "{message}"
        );
    }
}

fn read_boxes(path: &Path) -> Vec<ScoredBox> {
    let detections: Vec<pixor_runtime::Detection> =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    detections
        .iter()
        .map(|d| ScoredBox::new(d.bev_box(), d.score as f64))
        .collect()
}

#[test]
fn detect_gives_the_same_boxes_on_tract_onnxruntime_and_openvino() {
    let Some((_, ort)) = environment() else {
        return;
    };
    let openvino = pixor_testkit::openvino_library();
    let dir = tempfile::tempdir().unwrap();
    let model = export(&model_profile("pixor-ph-kitti"), dir.path());
    let input = pixor_testkit::kitti_dir().join("velodyne");
    let mut outputs = Vec::new();
    let backends = ["tract", "ort", "openvino"];
    for backend in backends
        .iter()
        .filter(|b| **b != "openvino" || openvino.is_some())
    {
        let out = dir.path().join(backend);
        let mut args: Vec<&OsStr> = vec![
            "detect".as_ref(),
            "--backend".as_ref(),
            backend.as_ref(),
            "--model".as_ref(),
            model.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--score-threshold".as_ref(),
            ALL_CELLS.as_ref(),
            "--threads".as_ref(),
            "2".as_ref(),
            input.as_os_str(),
        ];
        if let Some(lib) = &openvino {
            args.extend(["--openvino-lib".as_ref(), lib.as_os_str()]);
        }
        let o = pixor(&args, Some(&ort));
        assert!(o.status.success(), "{backend}: {}", stderr(&o));
        outputs.push(out);
    }
    // detect writes no candidates: the union of the kept sets stands in for them, and
    // its lowest score for the top-k cut (`pre_nms_top_k` = its length marks it full).
    for bin in pixor_testkit::kitti_velodyne_files()
        .iter()
        .filter(|p| p.parent().unwrap().ends_with("velodyne"))
    {
        let name = format!("{}.json", bin.file_stem().unwrap().to_string_lossy());
        for other in &outputs[1..] {
            let (a, b) = (
                read_boxes(&outputs[0].join(&name)),
                read_boxes(&other.join(&name)),
            );
            assert!(!a.is_empty());
            let all: Vec<ScoredBox> = a.iter().chain(&b).copied().collect();
            let decisions = Decisions {
                score_threshold: 0.0,
                nms_iou: 0.1,
                pre_nms_top_k: all.len(),
            };
            let r = compare_detections(
                BoxSets {
                    kept: &a,
                    candidates: &all,
                },
                BoxSets {
                    kept: &b,
                    candidates: &all,
                },
                &decisions,
            );
            assert!(r.ok, "{name}: {r:?}");
            assert!(
                r.matched * 10 >= a.len() * 9,
                "{name}: most boxes match one to one: {} of {}",
                r.matched,
                a.len()
            );
        }
    }
}

/// The verification Python with OpenVINO, or a skip.
fn openvino_python() -> Option<PathBuf> {
    let python = pixor_testkit::python()?;
    pixor_testkit::python_has(&python, "openvino").then_some(python)
}

fn real_frames() -> PathBuf {
    pixor_testkit::kitti_dir().join("velodyne")
}

#[test]
fn verify_against_openvino_passes_on_the_real_frames_for_both_profiles_and_the_default_model() {
    let (Some(python), Some(ort)) = (openvino_python(), pixor_testkit::ort_library()) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for sub in ["a", "b", "c"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
    }
    // A copy: verify writes its report beside the model.
    let default = dir.path().join("c/pixor-sim.onnx");
    std::fs::copy(
        pixor_testkit::workspace_root().join("models/pixor-sim.onnx"),
        &default,
    )
    .unwrap();
    for (name, model) in [
        (
            "pixor-kitti",
            export(&model_profile("pixor-kitti"), &dir.path().join("a")),
        ),
        (
            "pixor-ph-kitti",
            export(&model_profile("pixor-ph-kitti"), &dir.path().join("b")),
        ),
        ("default", default),
    ] {
        let (o, report) = verify(
            &model,
            &[real_frames()],
            &python,
            &ort,
            &["--reference", "openvino"],
        );
        assert!(
            o.status.success(),
            "{name}: {}\n{}",
            stderr(&o),
            String::from_utf8_lossy(&o.stdout)
        );
        assert_eq!(report["reference_runtime"], "openvino");
        let frames = report["frames"].as_array().unwrap();
        assert_eq!(frames.len(), 9, "{name}");
        for f in frames {
            assert_eq!(f["voxels"]["differing"], 0, "{f}");
            assert!(
                f["detections"]["matched"].as_u64().unwrap() > 0,
                "{name}: {f}"
            );
            assert!(
                f["graph_stages"].is_null(),
                "a plain export has no stages: {f}"
            );
        }
    }
}

#[test]
fn verify_runs_a_self_contained_exports_stages_in_either_runtime_and_catches_a_broken_one() {
    let (Some(python), Some(ort)) = (openvino_python(), pixor_testkit::ort_library()) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let default = pixor_testkit::workspace_root().join("models/pixor-sim.onnx");
    let variants = [
        ("full", &["--with-preprocess", "--with-decode"][..]),
        ("preprocess", &["--with-preprocess"][..]),
        ("decode", &["--with-decode"][..]),
    ];
    for (variant, flags) in variants {
        std::fs::create_dir_all(dir.path().join(variant)).unwrap();
        let model = dir.path().join(variant).join("model.onnx");
        let mut args: Vec<&OsStr> = vec![
            "export".as_ref(),
            "--from-model".as_ref(),
            default.as_os_str(),
        ];
        args.extend(flags.iter().map(OsStr::new));
        args.extend(["--out".as_ref(), model.as_os_str()]);
        let o = pixor(&args, None);
        assert!(o.status.success(), "{}", stderr(&o));
        let references: &[&str] = if variant == "full" {
            &["onnxruntime", "openvino"]
        } else {
            &["onnxruntime"]
        };
        for &reference in references {
            let (o, report) = verify(
                &model,
                &[real_frames()],
                &python,
                &ort,
                &["--reference", reference],
            );
            assert!(
                o.status.success(),
                "{variant} {reference}: {}\n{}",
                stderr(&o),
                String::from_utf8_lossy(&o.stdout)
            );
            for f in report["frames"].as_array().unwrap() {
                let g = &f["graph_stages"];
                assert_eq!(g["ok"], true, "{variant} {reference}: {f}");
                assert_eq!(g["voxels"].is_null(), variant == "decode", "{g}");
                assert_eq!(g["decode"].is_null(), variant == "preprocess", "{g}");
                if variant != "decode" {
                    assert_eq!(g["voxels"]["differing"], 0, "{g}");
                    if reference == "onnxruntime" {
                        assert_eq!(g["voxels"]["tolerated"], 0, "onnxruntime has float64: {g}");
                    }
                }
                if variant != "preprocess" {
                    assert_eq!(g["decode"]["rows"], 1000, "{g}");
                    assert_eq!(g["decode"]["scores_equal"], true, "{g}");
                }
            }
        }
    }
    let model = dir.path().join("full/model.onnx");
    let frame = real_frames().join("000008.bin");
    let (o, report) = verify(
        &model,
        &[frame],
        &python,
        &ort,
        &["--inject-fault", "graph-stages"],
    );
    assert!(!o.status.success(), "a broken graph stage must fail");
    assert!(
        stderr(&o).contains("000008 at graph-stages"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        report["frames"][0]["failed_stages"],
        serde_json::json!(["graph-stages"])
    );
}

#[test]
fn a_further_runtime_is_one_adapter_file() {
    let Some((python, ort)) = environment() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let adapters = dir.path().join("adapters");
    std::fs::create_dir(&adapters).unwrap();
    std::fs::write(
        adapters.join("onnxruntime_unoptimized.py"),
        r#""""onnxruntime with every graph optimization off: a second configuration."""
import onnxruntime


def open_model(model, threads):
    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_DISABLE_ALL
    options.intra_op_num_threads = threads
    session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    return lambda feeds: dict(zip(names, session.run(names, feeds)))
"#,
    )
    .unwrap();
    let model = dir.path().join("tiny.onnx");
    std::fs::copy(golden_tiny(), &model).unwrap();
    let frame = real_frames().join("000008.bin");
    let (o, report) = verify(
        &model,
        std::slice::from_ref(&frame),
        &python,
        &ort,
        &[
            "--reference",
            "onnxruntime_unoptimized",
            "--adapters",
            adapters.to_str().unwrap(),
        ],
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        stderr(&o),
        String::from_utf8_lossy(&o.stdout)
    );
    assert_eq!(report["reference_runtime"], "onnxruntime_unoptimized");
    assert_eq!(report["ok"], true);

    let o = pixor(
        &[
            OsStr::new("verify"),
            "--model".as_ref(),
            model.as_os_str(),
            "--python".as_ref(),
            python.as_os_str(),
            "--reference".as_ref(),
            "nosuch".as_ref(),
            frame.as_os_str(),
        ],
        None,
    );
    assert!(!o.status.success());
    let message = stderr(&o);
    assert_eq!(message.trim().lines().count(), 1, "{message}");
    assert!(
        message.contains("no adapter for runtime 'nosuch'"),
        "{message}"
    );
}
