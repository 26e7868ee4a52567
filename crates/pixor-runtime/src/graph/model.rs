//! Loading an exported model: its `pixor.config`, its declared input, and the tract plan.

use std::path::Path;
use std::sync::Arc;

use pixor_config::DetectorConfig;
use tract_onnx::pb;
use tract_onnx::prelude::*;

use crate::RuntimeError;

/// The optimized, runnable network of one model file.
pub type Plan = Arc<TypedRunnableModel>;

pub(crate) fn model_error(path: &Path, reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Model {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

/// The detector configuration stored in the model's metadata.
pub fn read_config(proto: &pb::ModelProto, path: &Path) -> Result<DetectorConfig, RuntimeError> {
    DetectorConfig::from_metadata(
        proto
            .metadata_props
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str())),
    )
    .map_err(|e| model_error(path, e.to_string()))
}

fn static_dims(vi: &pb::ValueInfoProto, path: &Path) -> Result<Vec<i64>, RuntimeError> {
    let Some(pb::type_proto::Value::TensorType(t)) =
        vi.r#type.as_ref().and_then(|t| t.value.as_ref())
    else {
        return Err(model_error(path, format!("{} is not a tensor", vi.name)));
    };
    if t.elem_type != pb::tensor_proto::DataType::Float as i32 {
        return Err(model_error(path, format!("{} is not float32", vi.name)));
    }
    let dims = t
        .shape
        .as_ref()
        .map(|s| s.dim.as_slice())
        .unwrap_or_default();
    dims.iter()
        .map(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) => Ok(v),
            _ => Err(model_error(
                path,
                format!(
                    "{} has a symbolic dimension; PIXOR models are static",
                    vi.name
                ),
            )),
        })
        .collect()
}

/// The outputs must be `cls` (1, 1, H/4, W/4) then `reg` (1, 6, H/4, W/4), as declared.
fn check_outputs(
    proto: &pb::ModelProto,
    config: &DetectorConfig,
    path: &Path,
) -> Result<(), RuntimeError> {
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| model_error(path, "the model has no graph"))?;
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
        return Err(model_error(
            path,
            format!("the graph's outputs are {names:?}, PIXOR's are [\"cls\", \"reg\"]"),
        ));
    }
    for (vi, (name, shape)) in graph.output.iter().zip(expected) {
        let declared = static_dims(vi, path)?;
        if declared != shape {
            return Err(model_error(
                path,
                format!("output {name} is declared {declared:?}, pixor.config implies {shape:?}"),
            ));
        }
    }
    Ok(())
}

/// The static shape the graph declares for its one input.
fn declared_input_shape(proto: &pb::ModelProto, path: &Path) -> Result<Vec<i64>, RuntimeError> {
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| model_error(path, "the model has no graph"))?;
    let initializers: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&pb::ValueInfoProto> = graph
        .input
        .iter()
        .filter(|i| !initializers.contains(i.name.as_str()))
        .collect();
    let [input] = inputs.as_slice() else {
        return Err(model_error(
            path,
            format!("the graph has {} inputs, PIXOR has one", inputs.len()),
        ));
    };
    static_dims(input, path)
}

/// Reads, checks and optimizes a model for tract. The input fact is set to the configured
/// concrete shape: a symbolic batch makes tract switch to a far slower convolution.
pub fn load(path: &Path) -> Result<(DetectorConfig, Plan), RuntimeError> {
    let bytes = read_bytes(path)?;
    load_bytes(&bytes, path)
}

/// As [`load`], with the graph's convolution units and transposed convolutions replaced
/// by the runtime's own nodes, as a [`crate::Detector`] runs them (the sparse stem left out).
pub fn load_with_fused_convs(path: &Path) -> Result<(DetectorConfig, Plan), RuntimeError> {
    let bytes = read_bytes(path)?;
    let (config, proto) = check_bytes(&bytes, path)?;
    let (plan, _) = tract_plan(&proto, &config, path, None, &Replacements::find(&proto))?;
    Ok((config, plan))
}

pub fn load_bytes(bytes: &[u8], path: &Path) -> Result<(DetectorConfig, Plan), RuntimeError> {
    let (config, proto) = check_bytes(bytes, path)?;
    let (plan, _) = tract_plan(&proto, &config, path, None, &Replacements::default())?;
    Ok((config, plan))
}

pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, RuntimeError> {
    std::fs::read(path).map_err(|e| model_error(path, e.to_string()))
}

/// Parses a model and checks it against its own `pixor.config`: one static float input of
/// the configured shape, outputs `cls` and `reg` of the shapes the config implies. Every
/// backend runs only models that pass this.
pub fn check_bytes(
    bytes: &[u8],
    path: &Path,
) -> Result<(DetectorConfig, pb::ModelProto), RuntimeError> {
    let proto = tract_onnx::onnx()
        .proto_model_for_read(&mut &*bytes)
        .map_err(|e| model_error(path, format!("not an ONNX model: {e}")))?;
    let config = read_config(&proto, path)?;
    let declared = declared_input_shape(&proto, path)?;
    let expected: Vec<i64> = config.input_shape.iter().map(|&d| d as i64).collect();
    if declared != expected {
        return Err(model_error(
            path,
            format!("the graph's input shape {declared:?} disagrees with pixor.config's input_shape {expected:?}"),
        ));
    }
    check_outputs(&proto, &config, path)?;
    Ok((config, proto))
}

/// The parts of a graph the runtime's own nodes compute inside tract's plan.
#[derive(Debug, Default)]
pub(crate) struct Replacements {
    pub convs: Vec<crate::graph::fused_conv::ConvUnit>,
    pub deconvs: Vec<crate::graph::fused_deconv::DeconvUnit>,
}

impl Replacements {
    /// Every convolution unit and transposed convolution of `proto` the runtime's kernels take.
    pub(crate) fn find(proto: &pb::ModelProto) -> Self {
        Replacements {
            convs: crate::graph::fused_conv::find(proto),
            deconvs: crate::graph::fused_deconv::find(proto),
        }
    }
}

/// tract's plan of the graph, starting at the tensor `start` (with its shape) instead of
/// the graph input when given (the nodes before it are then left out), with the parts
/// `replaced` lists replaced by the runtime's own nodes; also how many were.
pub(crate) fn tract_plan(
    proto: &pb::ModelProto,
    config: &DetectorConfig,
    path: &Path,
    start: Option<(&str, [usize; 4])>,
    replaced: &Replacements,
) -> Result<(Plan, usize), RuntimeError> {
    // Every way of loading a plan (the Detector, `load*`, the profiler's) refuses a
    // mistyped kernel override before the graph is built with the default kernels.
    crate::environment::check()?;
    (|| -> TractResult<(Plan, usize)> {
        let mut model = tract_onnx::onnx().model_for_proto_model(proto)?;
        let shape = match start {
            Some((name, shape)) => {
                model = model.with_input_names([name])?;
                shape
            }
            None => config.input_shape,
        };
        model.set_input_fact(0, f32::fact(shape).into())?;
        let mut model = model.into_typed()?;
        let spliced = crate::graph::fused_conv::splice(&mut model, &replaced.convs)?
            + crate::graph::fused_deconv::splice(&mut model, &replaced.deconvs)?;
        Ok((model.into_optimized()?.into_runnable()?, spliced))
    })()
    .map_err(|e| model_error(path, format!("tract cannot load it: {e:#}")))
}
