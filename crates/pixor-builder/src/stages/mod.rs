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

mod decode;
mod nodes;
mod preprocess;
mod quotient;

use pixor_config::{
    DetectorConfig, Stages, BEV_NODE, BOXES_OUTPUT, DECODE_PREFIX, POINTS_INPUT, PREPROCESS_PREFIX,
    SCORES_OUTPUT, STAGES_KEY,
};
use tract_onnx::pb;

use nodes::StageWriter;

fn tensor_info(
    name: &str,
    data_type: pb::tensor_proto::DataType,
    dims: &[Option<i64>],
) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Some(v) => Value::DimValue(*v),
                None => Value::DimParam("N".into()),
            }),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: data_type as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// Adds `stages` to a plain export's model (as [`crate::onnx_write::to_model_proto`]
/// writes it), in place. The model must hold the network alone: one graph input (the
/// BEV tensor), outputs `cls` then `reg`. Stages already present are not added twice:
/// a model whose metadata names stages is refused, as is any other shape of graph, with
/// the reason.
pub fn add_stages(
    model: &mut pb::ModelProto,
    config: &DetectorConfig,
    stages: Stages,
) -> Result<(), String> {
    use pb::tensor_proto::DataType;
    if model.metadata_props.iter().any(|p| p.key == STAGES_KEY) {
        return Err(format!("the model already names its stages ({STAGES_KEY})"));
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
