//! The BatchNorm-folding pass changes the graph, not what it computes.

mod common;

use common::*;
use pixor_builder::ir::Op;
use pixor_builder::Network;

/// Folding rounds each weight once more in f32; over ~60 layers that stays within
/// this fraction of the output's scale.
const FOLD_RTOL: f32 = 1e-4;

#[test]
fn folded_model_computes_what_the_unfolded_one_does() {
    let mut net = Network::from_profile(&small_paper_profile(), 5).unwrap();
    net.graph.randomize_batch_norms(6);
    let batch_norms = net
        .graph
        .nodes
        .iter()
        .filter(|n| matches!(n.op, Op::BatchNorm { .. }))
        .count();
    let dir = tempfile::tempdir().unwrap();
    let plain = export(&net, dir.path(), "plain");
    let mut folded_net = net.clone();
    assert_eq!(
        folded_net.fold_batch_norms().unwrap(),
        batch_norms,
        "every BN follows a conv here"
    );
    assert!(!folded_net
        .graph
        .nodes
        .iter()
        .any(|n| matches!(n.op, Op::BatchNorm { .. })));
    let folded = export(&folded_net, dir.path(), "folded");

    let input = sparse_input(net.config.input_shape, 2);
    let (cls_a, reg_a) = run_tract(&plain, &input);
    let (cls_b, reg_b) = run_tract(&folded, &input);
    for (name, a, b) in [("cls", &cls_a, &cls_b), ("reg", &reg_a, &reg_b)] {
        let (diff, scale) = max_diff(b, a);
        assert!(
            diff <= FOLD_RTOL * scale.max(1.0),
            "{name}: max |folded - plain| {diff} at scale {scale}"
        );
    }
    // The folded model is a valid standard model too, and onnxruntime agrees on it.
    if let Some(report) = check_against_onnxruntime(&folded, &input, &cls_b, &reg_b) {
        assert_eq!(report["ok"], true, "{report:#}");
    }
}
