//! The `pixor export` and `pixor inspect` commands, run as a user runs them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pixor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

fn model_config(name: &str) -> String {
    pixor_testkit::workspace_root()
        .join("models")
        .join(name)
        .display()
        .to_string()
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn export_then_inspect_reports_the_reference_parameter_count() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ph.onnx");
    let o = pixor(&[
        "export",
        "--config",
        &model_config("pixor-ph-kitti.toml"),
        "--out",
        path_str(&out),
        "--seed",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pixor(&["inspect", path_str(&out), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["parameters"], 2_134_667);
    assert_eq!(
        report["input"],
        serde_json::json!(["bev", [1, 36, 800, 700]])
    );
    assert_eq!(
        report["outputs"],
        serde_json::json!([["cls", [1, 1, 200, 175]], ["reg", [1, 6, 200, 175]]])
    );
    assert_eq!(report["config"]["profile"], "pixor-ph-kitti");
    let text = pixor(&["inspect", path_str(&out)]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("2,134,667 trainable"));
}

#[test]
fn fold_bn_export_removes_batch_norms() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("folded.onnx");
    let o = pixor(&[
        "export",
        "--config",
        &model_config("pixor-kitti.toml"),
        "--out",
        path_str(&out),
        "--fold-bn",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_slice(&pixor(&["inspect", path_str(&out), "--json"]).stdout).unwrap();
    assert!(
        report["op_counts"].get("BatchNormalization").is_none(),
        "{}",
        report["op_counts"]
    );
    assert!(report["op_counts"]["Conv"].as_u64().unwrap() > 50);
}

fn assert_one_line_failure(o: &Output, needles: &[&str]) {
    assert!(!o.status.success());
    let err = stderr(o);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

#[test]
fn a_failed_export_leaves_no_file_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.onnx");
    let bad_weights = dir.path().join("w.safetensors");
    std::fs::write(&bad_weights, b"definitely not safetensors").unwrap();
    let o = pixor(&[
        "export",
        "--config",
        &model_config("pixor-kitti.toml"),
        "--out",
        path_str(&out),
        "--weights",
        path_str(&bad_weights),
    ]);
    assert_one_line_failure(&o, &["w.safetensors", "not a safetensors file"]);
    let left: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(left, vec![bad_weights], "nothing but the input remains");

    let o = pixor(&[
        "export",
        "--config",
        "no/such.toml",
        "--out",
        path_str(&out),
    ]);
    assert_one_line_failure(&o, &["no/such.toml", "No such file"]);
    let o = pixor(&[
        "export",
        "--config",
        &model_config("pixor-kitti.toml"),
        "--out",
        "/nonexistent-dir/m.onnx",
    ]);
    assert_one_line_failure(&o, &["/nonexistent-dir/m.onnx"]);
}

#[test]
fn inspect_refuses_a_model_without_pixor_config() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, [0x08, 0x08]).unwrap(); // a valid ModelProto with only ir_version
    assert_one_line_failure(
        &pixor(&["inspect", path_str(&junk)]),
        &["junk.onnx", "pixor.config"],
    );
}

/// Found by the `profile_toml` fuzz target: a string value holding a newline (a TOML
/// escape) was quoted as it is, and the error took two lines.
#[test]
fn an_error_quoting_a_newline_from_the_file_stays_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("anchor.toml");
    let text = std::fs::read_to_string(model_config("pixor-kitti.toml")).unwrap();
    std::fs::write(
        &profile,
        text.replace("cell_anchor = \"center\"", "cell_anchor = \"c\\nter\""),
    )
    .unwrap();
    let out = dir.path().join("m.onnx");
    let o = pixor(&[
        "export",
        "--config",
        path_str(&profile),
        "--out",
        path_str(&out),
    ]);
    assert_one_line_failure(&o, &["anchor.toml", "c\\nter"]);
}

#[test]
fn inspect_says_which_kernels_this_machine_runs_and_what_it_derives() {
    let report = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["inspect", "--json"];
        args.extend_from_slice(extra);
        let o = pixor(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["runtime"].clone()
    };
    let available: Vec<String> = pixor_runtime::Kernels::available()
        .iter()
        .map(|k| k.name().to_string())
        .collect();
    let auto = report(&[]);
    assert_eq!(auto["kernels"], available[0].as_str(), "{auto}");
    assert_eq!(auto["available"], serde_json::json!(available));
    // The default model: two stem layers, its units and the FPN's two upsamplings.
    assert_eq!(auto["sparse_stem_layers"], 2, "{auto}");
    assert!(auto["fused_convs"].as_u64().unwrap() > 10, "{auto}");
    assert_eq!(auto["fused_deconvs"], 2, "{auto}");
    let forced = report(&["--kernels", "portable"]);
    assert_eq!(forced["kernels"], "portable");
    assert_eq!(forced["fused_convs"], auto["fused_convs"]);
}

#[test]
fn a_self_contained_export_keeps_the_network_and_names_its_stages() {
    let dir = tempfile::tempdir().unwrap();
    let default = pixor_testkit::workspace_root().join("models/pixor-sim.onnx");
    let plain = pixor(&["inspect", path_str(&default), "--json"]);
    let plain: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    assert_eq!(plain["stages"], "network");
    for (flags, stages) in [
        (&["--with-preprocess"][..], "preprocess,network"),
        (&["--with-decode"][..], "network,decode"),
        (
            &["--with-preprocess", "--with-decode"][..],
            "preprocess,network,decode",
        ),
    ] {
        let out = dir.path().join(format!("{stages}.onnx"));
        let mut args = vec![
            "export",
            "--from-model",
            path_str(&default),
            "--out",
            path_str(&out),
        ];
        args.extend(flags);
        let o = pixor(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = pixor(&["inspect", path_str(&out), "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["stages"], stages);
        for key in ["parameters", "macs", "input", "outputs", "config"] {
            assert_eq!(report[key], plain[key], "{stages}: {key}");
        }
        let text = pixor(&["inspect", "--summary-only", path_str(&out)]);
        assert!(String::from_utf8_lossy(&text.stdout).contains(&format!("stages       {stages}")));
    }
    // Stages are added to a plain export once, not to a model that has them.
    let twice = pixor(&[
        "export",
        "--from-model",
        path_str(&dir.path().join("network,decode.onnx")),
        "--with-preprocess",
        "--out",
        path_str(&dir.path().join("twice.onnx")),
    ]);
    assert!(!twice.status.success());
    assert!(
        stderr(&twice).contains("already names its stages"),
        "{}",
        stderr(&twice)
    );
    assert!(!dir.path().join("twice.onnx").exists());
}
