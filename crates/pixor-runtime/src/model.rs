//! Loading an exported model: its `pixor.config`, its declared input, and the tract plan.

use std::path::Path;
use std::sync::Arc;

use pixor_config::{DetectorConfig, METADATA_KEY};
use tract_onnx::pb;
use tract_onnx::prelude::*;

use crate::RuntimeError;

/// The optimized, runnable network of one model file.
pub type Plan = Arc<TypedRunnableModel>;

fn model_error(path: &Path, reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Model { path: path.display().to_string(), reason: reason.into() }
}

/// The detector configuration stored in the model's metadata.
pub fn read_config(proto: &pb::ModelProto, path: &Path) -> Result<DetectorConfig, RuntimeError> {
    let entry = proto
        .metadata_props
        .iter()
        .find(|p| p.key == METADATA_KEY)
        .ok_or_else(|| model_error(path, format!("no {METADATA_KEY} in the model's metadata (not exported by `pixor export`?)")))?;
    DetectorConfig::from_json(&entry.value).map_err(|e| model_error(path, e.to_string()))
}

/// The static shape the graph declares for its one input.
fn declared_input_shape(proto: &pb::ModelProto, path: &Path) -> Result<Vec<i64>, RuntimeError> {
    let graph = proto.graph.as_ref().ok_or_else(|| model_error(path, "the model has no graph"))?;
    let initializers: std::collections::HashSet<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&pb::ValueInfoProto> = graph.input.iter().filter(|i| !initializers.contains(i.name.as_str())).collect();
    let [input] = inputs.as_slice() else {
        return Err(model_error(path, format!("the graph has {} inputs, PIXOR has one", inputs.len())));
    };
    let Some(pb::type_proto::Value::TensorType(t)) = input.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return Err(model_error(path, format!("input {} is not a tensor", input.name)));
    };
    let dims = t.shape.as_ref().map(|s| s.dim.as_slice()).unwrap_or_default();
    dims.iter()
        .map(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) => Ok(v),
            _ => Err(model_error(path, format!("input {} has a symbolic dimension; PIXOR models are static", input.name))),
        })
        .collect()
}

/// Reads, checks and optimizes a model. The input fact is set to the configured
/// concrete shape: a symbolic batch makes tract switch to a far slower convolution.
pub fn load(path: &Path) -> Result<(DetectorConfig, Plan), RuntimeError> {
    let bytes = std::fs::read(path).map_err(|e| model_error(path, e.to_string()))?;
    load_bytes(&bytes, path)
}

pub fn load_bytes(bytes: &[u8], path: &Path) -> Result<(DetectorConfig, Plan), RuntimeError> {
    let onnx = tract_onnx::onnx();
    let proto = onnx.proto_model_for_read(&mut &*bytes).map_err(|e| model_error(path, format!("not an ONNX model: {e}")))?;
    let config = read_config(&proto, path)?;
    let declared = declared_input_shape(&proto, path)?;
    let expected: Vec<i64> = config.input_shape.iter().map(|&d| d as i64).collect();
    if declared != expected {
        return Err(model_error(
            path,
            format!("the graph's input shape {declared:?} disagrees with pixor.config's input_shape {expected:?}"),
        ));
    }
    let plan = (|| -> TractResult<Plan> {
        let mut model = onnx.model_for_proto_model(&proto)?;
        model.set_input_fact(0, f32::fact(config.input_shape).into())?;
        model.into_optimized()?.into_runnable()
    })()
    .map_err(|e| model_error(path, format!("tract cannot load it: {e:#}")))?;
    let outputs = plan.model().outputs.len();
    if outputs != 2 {
        return Err(model_error(path, format!("the network has {outputs} outputs, PIXOR has two (cls, reg)")));
    }
    Ok((config, plan))
}
