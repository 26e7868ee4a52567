//! Convolution units (Conv 1×1 or 3×3 → [BatchNorm] → [Add] → [Relu]) on the runtime's kernels.
//!
//! tract lowers a convolution to a matrix product whose kernel choice suits large inner
//! dimensions, not PIXOR's bottleneck blocks (24 to 96 input channels, few outputs), and
//! runs a single-threaded `Pad` before each 3×3 (BENCHMARKS.md has the figures). A
//! [`FusedConv`] node computes `relu(conv(x, W) + b [+ residual])` for a whole unit with
//! [`crate::kernels::direct_conv`] (both kernel sizes, stride 1 or 2) on the detector's
//! kernel path, its work split among tract's threads. At load time [`find`] reads the
//! units in the exported graph and [`splice`] replaces them in tract's typed model; the
//! ONNX file is untouched and `pixor verify` checks the result against onnxruntime
//! running the whole graph.

use std::collections::HashSet;
use std::sync::Arc;

use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::pb;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;

use crate::error::ModelErrorKind;
use crate::graph::onnx::{conv_folded, is_plain_conv, sole_consumer, FoldedConv};
use crate::kernels::direct_conv::{ConvGeometry, DirectConv, Residual};
use crate::options::Kernels;

/// One `Conv 1×1 or 3×3 → [BatchNormalization] → [Add residual] → [Relu]` unit of the graph.
#[derive(Debug, Clone)]
pub(crate) struct ConvUnit {
    /// The Conv's input tensor, the residual's, and the unit's output tensor.
    pub input: String,
    pub residual: Option<String>,
    pub output: String,
    pub op: FusedConv,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FusedConv {
    name: String,
    /// Kernel 1, or 3 with padding 1; stride 1 or 2.
    geometry: ConvGeometry,
    residual: bool,
    relu: bool,
    /// The kernel, with its weights packed for the kernel path.
    kernel: Arc<DirectConv>,
}

/// Every unit of the graph whose intermediate tensors only the unit reads. A node goes to
/// one unit at most, the first in graph order: where a block's Add sums two 1×1 branches
/// (its last convolution and its downsampling shortcut), only one of them takes it. The
/// kernels are packed for the kernel path `isa`.
pub(crate) fn find(proto: &pb::ModelProto, isa: Kernels) -> Vec<ConvUnit> {
    let Some(graph) = proto.graph.as_ref() else {
        return Vec::new();
    };
    let mut claimed: HashSet<&str> = HashSet::new();
    let mut units = Vec::new();
    for conv in &graph.node {
        if let Some((unit, nodes)) = unit(graph, conv, &claimed, isa) {
            claimed.extend(nodes);
            units.push(unit);
        }
    }
    units
}

/// The unit starting at `conv`, taking no node of `claimed`, and the names of the Add and
/// Relu nodes it takes; its kernel packed for `isa`.
fn unit<'g>(
    graph: &'g pb::GraphProto,
    conv: &pb::NodeProto,
    claimed: &HashSet<&str>,
    isa: Kernels,
) -> Option<(ConvUnit, Vec<&'g str>)> {
    let (kernel, stride) = if let Some(stride) = [1, 2]
        .into_iter()
        .find(|&s| is_plain_conv(conv, [1, 1], [0; 4], s))
    {
        (1, stride as usize)
    } else if let Some(stride) = [1, 2]
        .into_iter()
        .find(|&s| is_plain_conv(conv, [3, 3], [1; 4], s))
    {
        (3, stride as usize)
    } else {
        return None;
    };
    let FoldedConv {
        out_channels,
        kernel: weights,
        bias,
        mut output,
        mut next,
    } = conv_folded(graph, conv)?;
    let in_channels = weights.len() / (out_channels * kernel * kernel).max(1);
    if out_channels == 0 || in_channels * out_channels * kernel * kernel != weights.len() {
        return None;
    }
    let mut residual = None;
    let mut taken = Vec::new();
    let free = |n: &&pb::NodeProto| !claimed.contains(n.name.as_str());
    if let Some(add) = next
        .filter(free)
        .filter(|n| n.op_type == "Add" && n.input.len() == 2)
    {
        let other = add.input.iter().find(|i| **i != output)?.clone();
        if graph.initializer.iter().any(|t| t.name == other) {
            return None;
        }
        residual = Some(other);
        output = add.output.first()?.clone();
        taken.push(add.name.as_str());
        next = sole_consumer(graph, &output);
    }
    let relu = next.filter(free).is_some_and(|n| n.op_type == "Relu");
    if relu {
        let relu = next?;
        output = relu.output.first()?.clone();
        taken.push(relu.name.as_str());
    }
    let geometry = ConvGeometry {
        in_channels,
        out_channels,
        kernel,
        stride,
    };
    let kernel = Arc::new(DirectConv::new(geometry, &weights, &bias, relu, isa)?);
    let op = FusedConv {
        name: conv.name.clone(),
        geometry,
        residual: residual.is_some(),
        relu,
        kernel,
    };
    Some((
        ConvUnit {
            input: conv.input.first()?.clone(),
            residual,
            output,
            op,
        },
        taken,
    ))
}

/// Replaces each unit whose tensors the typed model holds (a unit before the model's
/// start is not there) with one [`FusedConv`] node; returns how many it replaced.
pub(crate) fn splice(model: &mut TypedModel, units: &[ConvUnit]) -> Result<usize, ModelErrorKind> {
    let mut replaced = 0;
    for unit in units {
        let kernel = unit.op.geometry.kernel;
        let spliced = splice_one(model, unit).map_err(|e| ModelErrorKind::Tract {
            node: Some(unit.op.name.clone()),
            message: format!(
                "replacing the {kernel}×{kernel} unit {}: {e:#}",
                unit.op.name
            ),
        })?;
        replaced += usize::from(spliced);
    }
    Ok(replaced)
}

/// Replaces one unit; false if the model does not hold its tensors or the unit would not
/// compute the tensor the graph has there.
fn splice_one(model: &mut TypedModel, unit: &ConvUnit) -> TractResult<bool> {
    let outlet = |name: &str| model.find_outlet_label(name);
    let (Some(input), Some(output)) = (outlet(&unit.input), outlet(&unit.output)) else {
        return Ok(false);
    };
    let residual = match &unit.residual {
        Some(name) => match outlet(name) {
            Some(r) => Some(r),
            None => return Ok(false),
        },
        None => None,
    };
    let mut patch = TypedModelPatch::default();
    let mut inputs = tvec![patch.tap_model(model, input)?];
    if let Some(r) = residual {
        inputs.push(patch.tap_model(model, r)?);
    }
    let wired = patch.wire_node(format!("{}.fused", unit.op.name), unit.op.clone(), &inputs)?;
    shunt_if_same(model, patch, wired[0], output)
}

/// Applies `patch`, its node's outlet `wired` in place of the model's `output`, if the two
/// are tensors of one type and shape; false, the model untouched, if not (not the part
/// the pattern took it for: tract keeps computing it as exported).
pub(crate) fn shunt_if_same(
    model: &mut TypedModel,
    mut patch: TypedModelPatch,
    wired: OutletId,
    output: OutletId,
) -> TractResult<bool> {
    let (ours, theirs) = (patch.outlet_fact(wired)?, model.outlet_fact(output)?);
    if (ours.datum_type, &ours.shape) != (theirs.datum_type, &theirs.shape) {
        return Ok(false);
    }
    patch.shunt_outside(model, output, wired)?;
    patch.apply(model)?;
    Ok(true)
}

impl Op for FusedConv {
    fn name(&self) -> StaticName {
        "FusedConv".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        let kernel = format!("{} direct convolution", self.kernel.isa());
        let g = self.geometry;
        Ok(vec![format!(
            "{}→{} {}×{} stride {}, residual {}, relu {}, {kernel}",
            g.in_channels, g.out_channels, g.kernel, g.kernel, g.stride, self.residual, self.relu
        )])
    }

    op_as_typed_op!();
}

impl TypedOp for FusedConv {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = inputs[0]
            .shape
            .as_concrete()
            .with_context(|| format!("{}: the input shape is not concrete", self.name))?;
        let g = self.geometry;
        ensure!(
            shape.len() == 4 && shape[0] == 1 && shape[1] == g.in_channels,
            "{}: input {shape:?}, expected [1, {}, H, W]",
            self.name,
            g.in_channels
        );
        let (rows, columns) = g.output_grid((shape[2], shape[3]));
        let out = [1, g.out_channels, rows, columns];
        if self.residual {
            let r = inputs
                .get(1)
                .and_then(|f| f.shape.as_concrete())
                .with_context(|| format!("{}: no concrete residual", self.name))?;
            ensure!(r == out, "{}: residual {r:?}, expected {out:?}", self.name);
        }
        Ok(tvec!(f32::fact(out)))
    }
}

impl EvalOp for FusedConv {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, mut inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        // A residual no other node reads becomes the output, summed into in place.
        let in_place = (self.residual && inputs[1].is_exclusive())
            .then(|| inputs.pop().map(|r| r.into_tensor()))
            .flatten();
        let x_view = inputs[0].try_as_plain_ram()?;
        let x = x_view.as_slice::<f32>()?;
        let residual_view = match (self.residual, &in_place) {
            (true, None) => Some(inputs[1].try_as_plain_ram()?),
            _ => None,
        };
        let residual = match (&residual_view, &in_place) {
            (Some(view), _) => Residual::Separate(view.as_slice::<f32>()?),
            (None, Some(_)) => Residual::InOutput,
            (None, None) => Residual::None,
        };
        let g = self.geometry;
        let input = (inputs[0].shape()[2], inputs[0].shape()[3]);
        let (rows, columns) = g.output_grid(input);
        ensure!(
            x.len() == g.in_channels * input.0 * input.1,
            "{}: input of {} floats for {input:?}",
            self.name,
            x.len()
        );
        let shape = [1, g.out_channels, rows, columns];
        let mut out = match in_place {
            Some(r) => {
                ensure!(
                    r.shape() == shape,
                    "{}: residual {:?}, expected {shape:?}",
                    self.name,
                    r.shape()
                );
                r
            }
            // SAFETY: every element is written before the tensor is read: the kernel's
            // tiles cover every output pixel of every channel.
            None => unsafe { Tensor::uninitialized::<f32>(&shape)? },
        };
        let mut y_view = out.try_as_plain_ram_mut()?;
        let y = y_view.as_slice_mut::<f32>()?;
        on_tract_threads(|threads| self.kernel.run(input, x, residual, y, threads));
        Ok(tvec!(out.into_tvalue()))
    }
}

/// Runs `work` with the thread count of tract's current executor, inside its pool when it
/// has one: how the runtime's nodes split their work among the plan's threads.
pub(crate) fn on_tract_threads(work: impl FnOnce(usize) + Send) {
    let executor = current_tract_executor();
    match executor {
        Executor::SingleThread => work(1),
        Executor::MultiThread(pool) => pool.install(|| work(pool.current_num_threads())),
        Executor::RayonGlobal => work(rayon::current_num_threads()),
    }
}
