//! Every profile exports to ONNX that onnx's full checker accepts, that reads back
//! into the same graph, and on which tract agrees with onnxruntime.

mod common;

use common::*;
use pixor_builder::{onnx_read, Network};
use pixor_config::METADATA_KEY;

fn export_and_compare(profile_name: &str) {
    let profile = profile(profile_name);
    let mut net = Network::from_profile(&profile, 7).unwrap();
    net.graph.randomize_batch_norms(8);
    let dir = tempfile::tempdir().unwrap();
    let path = export(&net, dir.path(), profile_name);

    let (graph, config) = onnx_read::read(&path).unwrap();
    assert_eq!(config, net.config);
    assert_eq!(graph.nodes, net.graph.nodes);
    assert_eq!(graph.params, net.graph.params);

    let [_, _, h, w] = config.input_shape;
    let input = sparse_input(config.input_shape, 3);
    let (cls, reg) = run_tract(&path, &input);
    assert_eq!(cls.shape(), [1, 1, h / 4, w / 4]);
    assert_eq!(reg.shape(), [1, 6, h / 4, w / 4]);

    if let Some(report) = check_against_onnxruntime(&path, &input, &cls, &reg) {
        eprintln!("{profile_name}: {}", report["comparisons"]);
        assert_eq!(report["ok"], true, "{report:#}");
        assert_eq!(report["checker"], "passed");
        assert_eq!(report["ir_version"], 8);
        assert_eq!(report["opset"]["ai.onnx"], 17);
        assert_eq!(
            report["outputs"]["cls"],
            serde_json::json!([1, 1, h / 4, w / 4])
        );
        assert_eq!(
            report["outputs"]["reg"],
            serde_json::json!([1, 6, h / 4, w / 4])
        );
    }
}

#[test]
fn paper_profile_exports_and_runtimes_agree() {
    export_and_compare("pixor-kitti");
}

#[test]
fn philip_huang_profile_exports_and_runtimes_agree() {
    export_and_compare("pixor-ph-kitti");
}

#[test]
fn tor4d_profile_exports_and_runtimes_agree() {
    export_and_compare("pixor-tor4d");
}

#[test]
fn metadata_carries_the_whole_configuration() {
    let net = Network::from_profile(&profile("pixor-ph-kitti"), 0).unwrap();
    let model = onnx_read::decode(&net.onnx_bytes(), "m.onnx".as_ref()).unwrap();
    let entry = model
        .metadata_props
        .iter()
        .find(|p| p.key == METADATA_KEY)
        .unwrap();
    let v: serde_json::Value = serde_json::from_str(&entry.value).unwrap();
    assert_eq!(v["profile"], "pixor-ph-kitti");
    assert_eq!(v["roi"]["x"], serde_json::json!([0.0, 70.0]));
    assert_eq!(v["roi"]["y"], serde_json::json!([-40.0, 40.0]));
    assert_eq!(v["roi"]["z"], serde_json::json!([-2.5, 1.0]));
    assert_eq!(v["resolution"]["xy"], 0.1);
    assert_eq!(v["channels"].as_array().unwrap().len(), 36);
    assert_eq!(v["output_stride"], 4);
    assert_eq!(v["cell_anchor"], "corner");
    assert_eq!(v["target_std"][4], 0.09);
    for key in [
        "yaw_convention",
        "score_threshold",
        "nms_iou",
        "pre_nms_top_k",
        "input_shape",
    ] {
        assert!(!v[key].is_null(), "{key}");
    }
}

#[test]
fn header_variants_have_close_parameter_counts_and_run() {
    use pixor_builder::profile::HeaderVariant;
    let dir = tempfile::tempdir().unwrap();
    let mut counts = Vec::new();
    for variant in [
        HeaderVariant::FullyShared,
        HeaderVariant::PartiallyShared,
        HeaderVariant::NonSharing,
    ] {
        let mut p = small_paper_profile();
        p.header.variant = variant;
        let mut net = Network::from_profile(&p, 1).unwrap();
        net.graph.randomize_batch_norms(2);
        counts.push(net.graph.trainable_parameter_count() as f64);
        let path = export(&net, dir.path(), &format!("{variant:?}"));
        let input = sparse_input(net.config.input_shape, 1);
        let (cls, reg) = run_tract(&path, &input);
        if let Some(report) = check_against_onnxruntime(&path, &input, &cls, &reg) {
            assert_eq!(report["ok"], true, "{variant:?}: {report:#}");
        }
    }
    let (lo, hi) = (
        counts.iter().cloned().fold(f64::MAX, f64::min),
        counts.iter().cloned().fold(0.0, f64::max),
    );
    // The paper compares the variants at similar size; ours differ by under 2%.
    assert!(hi / lo < 1.02, "{counts:?}");
}
