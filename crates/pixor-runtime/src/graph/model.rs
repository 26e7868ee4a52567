//! Reading an exported model: its `pixor.config`, and its declared input and outputs checked against it.

use pixor_config::DetectorConfig;
use tract_onnx::pb;
use tract_onnx::prelude::*;

use crate::error::ModelErrorKind;

/// The detector configuration stored in the model's metadata.
pub(crate) fn read_config(proto: &pb::ModelProto) -> Result<DetectorConfig, ModelErrorKind> {
    DetectorConfig::from_metadata(
        proto
            .metadata_props
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str())),
    )
    .map_err(ModelErrorKind::Config)
}

fn static_dims(vi: &pb::ValueInfoProto) -> Result<Vec<i64>, ModelErrorKind> {
    let name = || vi.name.clone();
    let Some(pb::type_proto::Value::TensorType(t)) =
        vi.r#type.as_ref().and_then(|t| t.value.as_ref())
    else {
        return Err(ModelErrorKind::NotTensor { name: name() });
    };
    if t.elem_type != pb::tensor_proto::DataType::Float as i32 {
        return Err(ModelErrorKind::NotFloat { name: name() });
    }
    let dims = t
        .shape
        .as_ref()
        .map(|s| s.dim.as_slice())
        .unwrap_or_default();
    dims.iter()
        .map(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) => Ok(v),
            _ => Err(ModelErrorKind::SymbolicDimension { name: name() }),
        })
        .collect()
}

fn graph(proto: &pb::ModelProto) -> Result<&pb::GraphProto, ModelErrorKind> {
    proto.graph.as_ref().ok_or(ModelErrorKind::NoGraph)
}

/// The outputs must be `cls` (1, 1, H/4, W/4) then `reg` (1, 6, H/4, W/4), as declared.
fn check_outputs(proto: &pb::ModelProto, config: &DetectorConfig) -> Result<(), ModelErrorKind> {
    let graph = graph(proto)?;
    let (h, w) = config.output_hw();
    let expected = [
        ("cls", vec![1, 1, h as i64, w as i64]),
        (
            "reg",
            vec![1, pixor_config::REG_CHANNELS as i64, h as i64, w as i64],
        ),
    ];
    let names: Vec<&str> = graph.output.iter().map(|o| o.name.as_str()).collect();
    if names != ["cls", "reg"] {
        return Err(ModelErrorKind::OutputNames {
            found: names.into_iter().map(String::from).collect(),
        });
    }
    for (vi, (name, shape)) in graph.output.iter().zip(expected) {
        let declared = static_dims(vi)?;
        if declared != shape {
            return Err(ModelErrorKind::OutputShape {
                name,
                declared,
                expected: shape,
            });
        }
    }
    Ok(())
}

/// The graph's one input that is not an initializer.
fn the_input(proto: &pb::ModelProto) -> Result<&pb::ValueInfoProto, ModelErrorKind> {
    let graph = graph(proto)?;
    let initializers: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&pb::ValueInfoProto> = graph
        .input
        .iter()
        .filter(|i| !initializers.contains(i.name.as_str()))
        .collect();
    match inputs.as_slice() {
        [input] => Ok(input),
        _ => Err(ModelErrorKind::InputCount {
            found: inputs.len(),
        }),
    }
}

/// The name of the graph's one input (a backend that feeds inputs by name needs it).
#[cfg_attr(not(feature = "openvino"), allow(dead_code))]
pub(crate) fn input_name(proto: &pb::ModelProto) -> Result<String, ModelErrorKind> {
    the_input(proto).map(|i| i.name.clone())
}

/// The static shape the graph declares for its one input.
fn declared_input_shape(proto: &pb::ModelProto) -> Result<Vec<i64>, ModelErrorKind> {
    static_dims(the_input(proto)?)
}

/// A model read and checked: its configuration, its graph (the network alone), and, when
/// stages were taken out of a self-contained export, the network's own bytes.
pub(crate) struct CheckedModel {
    pub(crate) config: DetectorConfig,
    pub(crate) proto: pb::ModelProto,
    pub(crate) stages: pixor_config::Stages,
    pub(crate) network_bytes: Option<Vec<u8>>,
}

/// Parses a model, takes the network out of a self-contained export
/// ([`super::stages::take_network_out`]) and checks it against its own `pixor.config`:
/// one static float input of the configured shape, outputs `cls` and `reg` of the shapes
/// the config implies. Every backend runs only models that pass this.
pub(crate) fn check_bytes(bytes: &[u8]) -> Result<CheckedModel, ModelErrorKind> {
    let mut proto = tract_onnx::onnx()
        .proto_model_for_read(&mut &*bytes)
        .map_err(|e| ModelErrorKind::NotOnnx {
            reason: e.to_string(),
        })?;
    let config = read_config(&proto)?;
    let stages = super::stages::take_network_out(&mut proto, &config)?;
    let network_bytes = (!stages.is_network_only()).then(|| {
        use prost::Message;
        proto.encode_to_vec()
    });
    let declared = declared_input_shape(&proto)?;
    let expected: Vec<i64> = config.input_shape.iter().map(|&d| d as i64).collect();
    if declared != expected {
        return Err(ModelErrorKind::InputShape { declared, expected });
    }
    check_outputs(&proto, &config)?;
    Ok(CheckedModel {
        config,
        proto,
        stages,
        network_bytes,
    })
}
