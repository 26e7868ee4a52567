//! tract's plan of a checked model, with the parts the runtime computes itself spliced in.

use std::sync::Arc;

use pixor_config::DetectorConfig;
use tract_onnx::pb;
use tract_onnx::prelude::*;

use crate::error::ModelErrorKind;
use crate::graph::{fused_conv, fused_deconv};
use crate::options::Kernels;

/// The optimized, runnable network of one model.
pub(crate) type Plan = Arc<TypedRunnableModel>;

/// The parts of a graph the runtime's own nodes compute inside tract's plan.
#[derive(Debug, Default)]
pub(crate) struct Replacements {
    pub convs: Vec<fused_conv::ConvUnit>,
    pub deconvs: Vec<fused_deconv::DeconvUnit>,
}

impl Replacements {
    /// Every convolution unit and transposed convolution of `proto` the kernel path `isa`
    /// takes.
    pub(crate) fn find(proto: &pb::ModelProto, isa: Kernels) -> Self {
        Replacements {
            convs: fused_conv::find(proto, isa),
            deconvs: fused_deconv::find(proto, isa),
        }
    }
}

/// What the splices replaced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Spliced {
    pub convs: usize,
    pub deconvs: usize,
}

/// tract's plan of the graph, starting at the tensor `start` (with its shape) instead of
/// the graph input when given (the nodes before it are then left out), with the parts
/// `replaced` lists replaced by the runtime's own nodes; also how many were.
pub(crate) fn tract_plan(
    proto: &pb::ModelProto,
    config: &DetectorConfig,
    start: Option<(&str, [usize; 4])>,
    replaced: &Replacements,
) -> Result<(Plan, Spliced), ModelErrorKind> {
    let tract = |e: TractError| ModelErrorKind::Tract {
        node: None,
        message: format!("{e:#}"),
    };
    let mut model = tract_onnx::onnx()
        .model_for_proto_model(proto)
        .map_err(tract)?;
    let shape = match start {
        Some((name, shape)) => {
            model = model.with_input_names([name]).map_err(tract)?;
            shape
        }
        None => config.input_shape,
    };
    model
        .set_input_fact(0, f32::fact(shape).into())
        .map_err(tract)?;
    let mut model = model.into_typed().map_err(tract)?;
    let spliced = Spliced {
        convs: fused_conv::splice(&mut model, &replaced.convs)?,
        deconvs: fused_deconv::splice(&mut model, &replaced.deconvs)?,
    };
    let plan = model
        .into_optimized()
        .and_then(|m| m.into_runnable())
        .map_err(tract)?;
    Ok((plan, spliced))
}
