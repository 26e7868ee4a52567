//! Serializing a [`Graph`] and its [`DetectorConfig`] as a standard ONNX model (prost).

use pixor_config::{DetectorConfig, METADATA_KEY};
use tract_onnx::pb;
use tract_onnx::pb::attribute_proto::AttributeType;

use crate::ir::{Graph, Node, Op, Shape};

/// The ONNX IR version the model declares.
pub const IR_VERSION: i64 = 8;
/// The version of the default-domain operator set the model imports.
pub const OPSET: i64 = 17;
const FLOAT: i32 = pb::tensor_proto::DataType::Float as i32;

/// The name of the tensor node `id` produces: a graph output's name, else the node's.
/// Panics if `id` is not a node of `graph`.
pub fn tensor_name(graph: &Graph, id: usize) -> &str {
    graph
        .outputs
        .iter()
        .find(|(_, o)| *o == id)
        .map(|(n, _)| n.as_str())
        .unwrap_or(&graph.nodes[id].name)
}

fn ints(name: &str, values: &[usize]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: values.iter().map(|&v| v as i64).collect(),
        ..Default::default()
    }
}

fn int(name: &str, value: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i: value,
        ..Default::default()
    }
}

fn float(name: &str, value: f32) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: AttributeType::Float as i32,
        f: value,
        ..Default::default()
    }
}

fn attributes(op: &Op) -> Vec<pb::AttributeProto> {
    match op {
        Op::Conv(c) => vec![
            ints("kernel_shape", &c.kernel),
            ints("strides", &c.stride),
            ints("pads", &c.pads),
            ints("dilations", &[1, 1]),
            int("group", 1),
        ],
        // Explicit pads and output_padding, never output_shape: tract and onnxruntime
        // disagree on where output_shape's odd padding goes.
        Op::ConvTranspose(c) => vec![
            ints("kernel_shape", &c.kernel),
            ints("strides", &c.stride),
            ints("pads", &c.pads),
            ints("output_padding", &c.output_padding),
            ints("dilations", &[1, 1]),
            int("group", 1),
        ],
        Op::MaxPool(p) => vec![
            ints("kernel_shape", &p.kernel),
            ints("strides", &p.stride),
            ints("pads", &p.pads),
        ],
        Op::BatchNorm { epsilon } => vec![float("epsilon", *epsilon)],
        Op::Concat => vec![int("axis", 1)],
        Op::Input | Op::Relu | Op::Sigmoid | Op::Add => vec![],
    }
}

/// A tensor's declaration: its element type and dims, `None` for a symbolic one (`N`).
pub(crate) fn tensor_info(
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

fn value_info(name: &str, shape: Shape) -> pb::ValueInfoProto {
    let dims: Vec<Option<i64>> = shape.iter().map(|&d| Some(d as i64)).collect();
    tensor_info(name, pb::tensor_proto::DataType::Float, &dims)
}

fn node_proto(graph: &Graph, id: usize, node: &Node) -> pb::NodeProto {
    let mut input: Vec<String> = node
        .inputs
        .iter()
        .map(|&i| tensor_name(graph, i).to_string())
        .collect();
    input.extend(node.param_names(graph));
    pb::NodeProto {
        input,
        output: vec![tensor_name(graph, id).to_string()],
        name: node.name.clone(),
        op_type: node.op.onnx_type().into(),
        attribute: attributes(&node.op),
        ..Default::default()
    }
}

/// The complete model: opset 17, IR version 8, standard ops only, a static input,
/// every output declared with its shape, and the configuration as metadata.
///
/// Infallible: the graph and configuration are written as they are, unchecked. Copies
/// every parameter into the model, in [`crate::params::Params`] order.
pub fn to_model_proto(graph: &Graph, config: &DetectorConfig) -> pb::ModelProto {
    let mut g = pb::GraphProto {
        name: config.profile.clone(),
        ..Default::default()
    };
    for (id, node) in graph.nodes.iter().enumerate() {
        if node.op == Op::Input {
            g.input.push(value_info(&node.name, node.shape));
        } else {
            g.node.push(node_proto(graph, id, node));
        }
    }
    for (name, id) in &graph.outputs {
        g.output.push(value_info(name, graph.nodes[*id].shape));
    }
    for (name, t) in graph.params.iter() {
        g.initializer.push(pb::TensorProto {
            name: name.into(),
            dims: t.shape.iter().map(|&d| d as i64).collect(),
            data_type: FLOAT,
            raw_data: t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
    }
    pb::ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "pixor".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: format!("PIXOR ({}) exported by the pixor toolchain", config.profile),
        graph: Some(g),
        metadata_props: vec![pb::StringStringEntryProto {
            key: METADATA_KEY.into(),
            value: config.to_json(),
        }],
        ..Default::default()
    }
}

/// [`to_model_proto`] encoded: the contents of a `.onnx` file. Holds the parameters
/// twice besides the graph's while encoding.
pub fn to_bytes(graph: &Graph, config: &DetectorConfig) -> Vec<u8> {
    use prost::Message;
    to_model_proto(graph, config).encode_to_vec()
}
