//! Taking the network out of a self-contained export (`pixor export --with-preprocess`,
//! `--with-decode`): the runtime voxelizes and decodes with its own code, so it runs the
//! network part alone, exactly as the plain export would have held it.

use std::collections::HashSet;

use pixor_config::{
    DetectorConfig, Stages, BEV_NODE, DECODE_PREFIX, PREPROCESS_PREFIX, REG_CHANNELS, STAGES_KEY,
};
use tract_onnx::pb;

use crate::error::ModelErrorKind;

fn float_tensor(name: &str, dims: &[usize]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    let dim = dims
        .iter()
        .map(|&d| Dimension {
            value: Some(Value::DimValue(d as i64)),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// Removes the stages the metadata names from `proto`'s graph, restoring the network's
/// input (the BEV tensor of `input_shape`) and outputs (`cls`, `reg`) and dropping
/// [`STAGES_KEY`], so that the result is a plain export; returns the stages removed
/// ([`Stages::NETWORK`]: nothing to do, `proto` untouched). Refuses
/// ([`ModelErrorKind::Stages`]) a graph where the named stages cannot be found, or whose
/// network, once they are gone, reads a tensor nothing writes.
pub(crate) fn take_network_out(
    proto: &mut pb::ModelProto,
    config: &DetectorConfig,
) -> Result<Stages, ModelErrorKind> {
    let stages = Stages::from_metadata(
        proto
            .metadata_props
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str())),
    )
    .map_err(ModelErrorKind::Config)?;
    if stages.is_network_only() {
        return Ok(stages);
    }
    let refuse = |reason: String| ModelErrorKind::Stages {
        stages: stages.to_string(),
        reason,
    };
    let graph = proto.graph.as_mut().ok_or(ModelErrorKind::NoGraph)?;
    let in_stage = |name: &str| {
        (stages.preprocess && name.starts_with(PREPROCESS_PREFIX))
            || (stages.decode && name.starts_with(DECODE_PREFIX))
    };
    if stages.preprocess {
        let bev = graph
            .node
            .iter()
            .find(|n| n.name == BEV_NODE)
            .and_then(|n| n.output.first())
            .ok_or_else(|| refuse(format!("no node {BEV_NODE} writes the network's input")))?;
        graph.input = vec![float_tensor(bev, &config.input_shape)];
    }
    if stages.decode {
        let (h, w) = config.output_hw();
        let produced = |name: &str| {
            graph
                .node
                .iter()
                .any(|n| !in_stage(&n.name) && n.output.iter().any(|o| o == name))
        };
        for map in ["cls", "reg"] {
            if !produced(map) {
                return Err(refuse(format!("no node of the network writes {map}")));
            }
        }
        graph.output = vec![
            float_tensor("cls", &[1, 1, h, w]),
            float_tensor("reg", &[1, REG_CHANNELS, h, w]),
        ];
    }
    graph.node.retain(|n| !in_stage(&n.name));
    graph.initializer.retain(|t| !in_stage(&t.name));
    graph.value_info.retain(|v| !in_stage(&v.name));
    // The network must stand alone: every tensor it reads written by itself, an
    // initializer or its input.
    let mut available: HashSet<&str> = graph
        .initializer
        .iter()
        .map(|t| t.name.as_str())
        .chain(graph.input.iter().map(|i| i.name.as_str()))
        .collect();
    for node in &graph.node {
        if let Some(missing) = node
            .input
            .iter()
            .find(|i| !i.is_empty() && !available.contains(i.as_str()))
        {
            return Err(refuse(format!(
                "node {} of the network reads {missing}, which only a stage writes",
                node.name
            )));
        }
        available.extend(node.output.iter().map(String::as_str));
    }
    proto.metadata_props.retain(|p| p.key != STAGES_KEY);
    if let Some(plain) = proto.doc_string.find(" (stages ") {
        proto.doc_string.truncate(plain);
    }
    Ok(stages)
}
