//! Self-contained exports: the voxelizer ahead of the network and the decoder after it,
//! in standard ONNX operators, so that any runtime goes from a sweep's points to scored
//! boxes with nothing but the model file (oriented NMS stays outside: ONNX has none).
//!
//! [`add_stages`] rewrites a plain export's graph: with the voxelizer, the network's
//! input becomes an inner tensor and the graph reads [`POINTS_INPUT`]; with the decoder,
//! `cls` and `reg` become inner tensors and the graph writes [`SCORES_OUTPUT`] and
//! [`BOXES_OUTPUT`]. The network's nodes and tensor names stay as they are, every node
//! and initializer of a stage carries its prefix, and the metadata gains [`STAGES_KEY`];
//! `pixor_runtime` takes the network back out by those. Both stages fit the plain
//! export's opset 17 (`ScatterND`'s `reduction` needs 16).

pub mod decode;
mod nodes;
mod preprocess;
mod quotient;

use pixor_config::{
    DetectorConfig, Stages, BEV_NODE, BOXES_OUTPUT, DECODE_PREFIX, POINTS_INPUT, PREPROCESS_PREFIX,
    SCORES_OUTPUT, STAGES_KEY,
};
use tract_onnx::pb;

use crate::onnx_write::tensor_info;
use nodes::StageWriter;

/// Adds `stages` to a plain export's model (as [`crate::onnx_write::to_model_proto`]
/// writes it), in place. The model must hold the network alone: one graph input (the
/// BEV tensor), outputs `cls` then `reg`, the default-domain opset 17. Stages already
/// present are not added twice: a model whose metadata names stages is refused, as is
/// any other shape of graph and a decoder for more than [`decode::MAX_TOP_K`] cells,
/// with the reason.
pub fn add_stages(
    model: &mut pb::ModelProto,
    config: &DetectorConfig,
    stages: Stages,
) -> Result<(), String> {
    use pb::tensor_proto::DataType;
    if model.metadata_props.iter().any(|p| p.key == STAGES_KEY) {
        return Err(format!("the model already names its stages ({STAGES_KEY})"));
    }
    let opsets: Vec<i64> = model
        .opset_import
        .iter()
        .filter(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map(|o| o.version)
        .collect();
    if opsets != [crate::onnx_write::OPSET] {
        return Err(format!(
            "default-domain opset {opsets:?}: the stages are written for opset {} (the plain export's)",
            crate::onnx_write::OPSET
        ));
    }
    if stages.decode && config.pre_nms_top_k > decode::MAX_TOP_K {
        return Err(format!(
            "pre_nms_top_k {} is above the decoder stage's {} (it ranks k x k pairs)",
            config.pre_nms_top_k,
            decode::MAX_TOP_K
        ));
    }
    let graph = model.graph.as_mut().ok_or("the model has no graph")?;
    let outputs: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
    if outputs != ["cls", "reg"] {
        return Err(format!("outputs {outputs:?}, expected [\"cls\", \"reg\"]"));
    }
    let [input] = graph.input.as_slice() else {
        return Err(format!(
            "{} graph inputs, expected the BEV tensor alone",
            graph.input.len()
        ));
    };
    let input = input.name.clone();

    if stages.preprocess {
        let mut w = StageWriter::new(PREPROCESS_PREFIX);
        preprocess::write(&mut w, config, POINTS_INPUT, &input, BEV_NODE);
        graph.input = vec![tensor_info(POINTS_INPUT, DataType::Float, &[None, Some(4)])];
        w.nodes.append(&mut graph.node);
        graph.node = w.nodes;
        graph.initializer.append(&mut w.initializers);
    }
    if stages.decode {
        let mut w = StageWriter::new(DECODE_PREFIX);
        decode::write(
            &mut w,
            config,
            ("cls", "reg"),
            (SCORES_OUTPUT, BOXES_OUTPUT),
        );
        let (h, wd) = config.output_hw();
        let k = config.pre_nms_top_k.min(h * wd) as i64;
        graph.output = vec![
            tensor_info(SCORES_OUTPUT, DataType::Float, &[Some(k)]),
            tensor_info(BOXES_OUTPUT, DataType::Float, &[Some(k), Some(5)]),
        ];
        graph.node.append(&mut w.nodes);
        graph.initializer.append(&mut w.initializers);
    }
    if !stages.is_network_only() {
        model.metadata_props.push(pb::StringStringEntryProto {
            key: STAGES_KEY.into(),
            value: stages.to_string(),
        });
        model.doc_string = format!("{} (stages {stages})", model.doc_string);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Network, Profile};

    fn tiny() -> Network {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/golden/pixor-tiny.toml");
        Network::from_profile(&Profile::load(&path).unwrap(), 0).unwrap()
    }

    fn model(net: &Network) -> pb::ModelProto {
        crate::onnx_write::to_model_proto(&net.graph, &net.config)
    }

    const BOTH: Stages = Stages {
        preprocess: true,
        decode: true,
    };

    #[test]
    fn stages_name_themselves_and_keep_the_network() {
        let net = tiny();
        let plain = model(&net);
        let mut full = plain.clone();
        add_stages(&mut full, &net.config, BOTH).unwrap();
        let graph = full.graph.as_ref().unwrap();
        assert_eq!(graph.input[0].name, POINTS_INPUT);
        let outputs: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(outputs, [SCORES_OUTPUT, BOXES_OUTPUT]);
        let stage =
            |name: &str| name.starts_with(PREPROCESS_PREFIX) || name.starts_with(DECODE_PREFIX);
        let network: Vec<&pb::NodeProto> = graph.node.iter().filter(|n| !stage(&n.name)).collect();
        assert_eq!(
            network,
            plain
                .graph
                .as_ref()
                .unwrap()
                .node
                .iter()
                .collect::<Vec<_>>()
        );
        assert!(graph.node.iter().any(|n| n.name == BEV_NODE));
        let stages = full
            .metadata_props
            .iter()
            .find(|p| p.key == STAGES_KEY)
            .unwrap();
        assert_eq!(stages.value, "preprocess,network,decode");
        let mut none = plain.clone();
        add_stages(&mut none, &net.config, Stages::NETWORK).unwrap();
        assert_eq!(none, plain, "the plain export does not change");
    }

    #[test]
    fn what_cannot_take_stages_is_refused_with_the_reason() {
        let net = tiny();
        let mut twice = model(&net);
        add_stages(&mut twice, &net.config, BOTH).unwrap();
        let e = add_stages(&mut twice, &net.config, BOTH).unwrap_err();
        assert!(e.contains("already names its stages"), "{e}");

        let mut other_opset = model(&net);
        other_opset.opset_import[0].version = 18;
        let e = add_stages(&mut other_opset, &net.config, BOTH).unwrap_err();
        assert!(e.contains("opset [18]") && e.contains("17"), "{e}");

        let mut config = net.config.clone();
        config.pre_nms_top_k = decode::MAX_TOP_K + 1;
        let e = add_stages(&mut model(&net), &config, BOTH).unwrap_err();
        assert!(e.contains("4097") && e.contains("4096"), "{e}");
        // Without the decoder the ranking's bound does not apply.
        let pre = Stages {
            preprocess: true,
            decode: false,
        };
        add_stages(&mut model(&net), &config, pre).unwrap();

        let mut renamed = model(&net);
        renamed.graph.as_mut().unwrap().output[0].name = "scores".into();
        let e = add_stages(&mut renamed, &net.config, BOTH).unwrap_err();
        assert!(e.contains("outputs"), "{e}");
    }
}
