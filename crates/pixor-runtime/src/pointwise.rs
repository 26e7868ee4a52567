//! 1×1 convolutions (with their BatchNorm, residual Add and ReLU) run as one blocked sgemm.
//!
//! tract lowers a 1×1 convolution to a matrix product whose kernel choice suits large
//! inner dimensions; PIXOR's bottleneck blocks have 24 to 96 input channels, where it
//! reached about 8 GFLOP/s here (a 24→96 1×1 over 350×400 cells: 64 ms, against 16 ms
//! for the same product in OpenBLAS). [`PointwiseConv`] computes
//! `relu(W·x + b [+ residual])` with `matrixmultiply`'s sgemm straight into the output,
//! one block of pixels at a time (one output row for the stride-2 shortcuts), and
//! applies the bias, residual and ReLU to the block while it is still in cache; output
//! channels are split among tract's threads. At load time [`find`] reads the units in
//! the exported graph and [`splice`] replaces them in tract's typed model; the ONNX file
//! is untouched and `pixor verify` checks the result against onnxruntime running the
//! whole graph.

use std::collections::HashSet;
use std::sync::Arc;

use rayon::prelude::*;
use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::pb;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;

use crate::onnx_graph::{conv_folded, is_plain_conv, sole_consumer, FoldedConv};

/// Pixels per sgemm call: the block of output (channels × pixels) stays in L2 for the
/// epilogue.
const BLOCK: usize = 2048;

/// One `Conv 1×1 → [BatchNormalization] → [Add residual] → [Relu]` unit of the graph.
#[derive(Debug, Clone)]
pub(crate) struct PointwiseUnit {
    /// The Conv's input tensor, the residual's, and the unit's output tensor.
    pub input: String,
    pub residual: Option<String>,
    pub output: String,
    pub op: PointwiseConv,
}

#[derive(Debug, Clone)]
pub(crate) struct PointwiseConv {
    name: String,
    in_channels: usize,
    out_channels: usize,
    /// `[out][in]`, BatchNorm folded.
    weights: Arc<Vec<f32>>,
    bias: Arc<Vec<f32>>,
    /// 1 or 2, along both axes.
    stride: usize,
    residual: bool,
    relu: bool,
}

impl PartialEq for PointwiseConv {
    fn eq(&self, other: &Self) -> bool {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        (self.name == other.name && self.in_channels == other.in_channels && self.out_channels == other.out_channels)
            && (self.stride, self.residual, self.relu) == (other.stride, other.residual, other.relu)
            && bits(&self.weights) == bits(&other.weights)
            && bits(&self.bias) == bits(&other.bias)
    }
}

impl Eq for PointwiseConv {}

/// Every unit of the graph whose intermediate tensors only the unit reads. A node goes to
/// one unit at most, the first in graph order: where a block's Add sums two 1×1 branches
/// (its last convolution and its downsampling shortcut), only one of them takes it.
pub(crate) fn find(proto: &pb::ModelProto) -> Vec<PointwiseUnit> {
    let Some(graph) = proto.graph.as_ref() else { return Vec::new() };
    let mut claimed: HashSet<&str> = HashSet::new();
    let mut units = Vec::new();
    for conv in &graph.node {
        if let Some((unit, nodes)) = unit(graph, conv, &claimed) {
            claimed.extend(nodes);
            units.push(unit);
        }
    }
    units
}

/// The unit starting at `conv`, taking no node of `claimed`, and the names of the Add and
/// Relu nodes it takes.
fn unit<'g>(graph: &'g pb::GraphProto, conv: &pb::NodeProto, claimed: &HashSet<&str>) -> Option<(PointwiseUnit, Vec<&'g str>)> {
    let Some(stride) = [1, 2].into_iter().find(|&s| is_plain_conv(conv, [1, 1], [0; 4], s)) else { return None };
    let FoldedConv { out_channels, kernel: weights, bias, mut output, mut next } = conv_folded(graph, conv)?;
    let in_channels = weights.len() / out_channels.max(1);
    if out_channels == 0 || in_channels * out_channels != weights.len() {
        return None;
    }
    let mut residual = None;
    let mut taken = Vec::new();
    let free = |n: &&pb::NodeProto| !claimed.contains(n.name.as_str());
    if let Some(add) = next.filter(free).filter(|n| n.op_type == "Add" && n.input.len() == 2) {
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
    let op = PointwiseConv {
        name: conv.name.clone(),
        in_channels,
        out_channels,
        weights: Arc::new(weights),
        bias: Arc::new(bias),
        stride: stride as usize,
        residual: residual.is_some(),
        relu,
    };
    Some((PointwiseUnit { input: conv.input.first()?.clone(), residual, output, op }, taken))
}

/// Replaces each unit whose tensors the typed model holds (a unit before the model's
/// start is not there) with one [`PointwiseConv`] node; returns how many it replaced.
pub(crate) fn splice(model: &mut TypedModel, units: &[PointwiseUnit]) -> TractResult<usize> {
    let mut replaced = 0;
    for unit in units {
        if splice_one(model, unit).with_context(|| format!("replacing the 1×1 unit {}", unit.op.name))? {
            replaced += 1;
        }
    }
    Ok(replaced)
}

/// Replaces one unit; false if the model does not hold its tensors or the unit would not
/// compute the tensor the graph has there.
fn splice_one(model: &mut TypedModel, unit: &PointwiseUnit) -> TractResult<bool> {
    let outlet = |name: &str| model.find_outlet_label(name);
    let (Some(input), Some(output)) = (outlet(&unit.input), outlet(&unit.output)) else { return Ok(false) };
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
    let wired = patch.wire_node(format!("{}.pointwise", unit.op.name), unit.op.clone(), &inputs)?;
    let (ours, theirs) = (patch.outlet_fact(wired[0])?, model.outlet_fact(output)?);
    if (ours.datum_type, &ours.shape) != (theirs.datum_type, &theirs.shape) {
        // Not the unit the pattern took it for: tract keeps computing it as exported.
        return Ok(false);
    }
    patch.shunt_outside(model, output, wired[0])?;
    patch.apply(model)?;
    Ok(true)
}

impl Op for PointwiseConv {
    fn name(&self) -> StaticName {
        "PointwiseConv".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!(
            "{}→{} 1×1 stride {}, residual {}, relu {}, matrixmultiply sgemm in blocks of {BLOCK} pixels or one output row",
            self.in_channels, self.out_channels, self.stride, self.residual, self.relu
        )])
    }

    op_as_typed_op!();
}

impl TypedOp for PointwiseConv {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = inputs[0].shape.as_concrete().with_context(|| format!("{}: the input shape is not concrete", self.name))?;
        ensure!(shape.len() == 4 && shape[0] == 1 && shape[1] == self.in_channels, "{}: input {shape:?}, expected [1, {}, H, W]", self.name, self.in_channels);
        let grid = self.output_grid(Grid { rows: shape[2], columns: shape[3] });
        let out = [1, self.out_channels, grid.rows, grid.columns];
        if self.residual {
            let r = inputs.get(1).and_then(|f| f.shape.as_concrete()).with_context(|| format!("{}: no concrete residual", self.name))?;
            ensure!(r == out, "{}: residual {r:?}, expected {out:?}", self.name);
        }
        Ok(tvec!(f32::fact(out)))
    }
}

impl EvalOp for PointwiseConv {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let x_view = inputs[0].try_as_plain_ram()?;
        let x = x_view.as_slice::<f32>()?;
        let residual_view = if self.residual { Some(inputs[1].try_as_plain_ram()?) } else { None };
        let residual = match &residual_view {
            Some(view) => Some(view.as_slice::<f32>()?),
            None => None,
        };
        let input = Grid { rows: inputs[0].shape()[2], columns: inputs[0].shape()[3] };
        let output = self.output_grid(input);
        ensure!(x.len() == self.in_channels * input.rows * input.columns, "{}: input of {} floats for {input:?}", self.name, x.len());
        // SAFETY: every element is written before the tensor is read: the blocks of
        // `compute_rows` cover every output pixel of every channel, and sgemm with beta 0
        // writes its whole C without reading it.
        let mut out = unsafe { Tensor::uninitialized::<f32>(&[1, self.out_channels, output.rows, output.columns])? };
        let mut y_view = out.try_as_plain_ram_mut()?;
        let y = y_view.as_slice_mut::<f32>()?;
        let pixels = output.rows * output.columns;
        let executor = current_tract_executor();
        let groups = match &executor {
            Executor::SingleThread => 1,
            Executor::MultiThread(pool) => pool.current_num_threads(),
            Executor::RayonGlobal => rayon::current_num_threads(),
        };
        let rows_per_group = self.out_channels.div_ceil(groups.max(1));
        let job = Job { x, residual, input, output };
        let run = |y: &mut [f32]| {
            y.par_chunks_mut(rows_per_group * pixels).enumerate().for_each(|(g, rows)| self.compute_rows(g * rows_per_group, rows, &job));
        };
        match executor {
            Executor::MultiThread(pool) => pool.install(|| run(y)),
            _ if groups == 1 => self.compute_rows(0, y, &job),
            _ => run(y),
        }
        drop(y_view);
        Ok(tvec!(out.into_tvalue()))
    }
}

#[derive(Debug, Clone, Copy)]
struct Grid {
    rows: usize,
    columns: usize,
}

/// One evaluation's inputs.
struct Job<'a> {
    x: &'a [f32],
    residual: Option<&'a [f32]>,
    input: Grid,
    output: Grid,
}

impl PointwiseConv {
    /// ONNX's output size without padding: floor((n - 1) / stride) + 1 per axis.
    fn output_grid(&self, input: Grid) -> Grid {
        let along = |n: usize| (n.max(1) - 1) / self.stride + 1;
        Grid { rows: along(input.rows), columns: along(input.columns) }
    }

    /// Output channels `first..` (as many as `rows` holds) for every output pixel: blocks
    /// of [`BLOCK`] contiguous pixels at stride 1, one output row at stride 2 (whose input
    /// pixels are every second one of an input row).
    fn compute_rows(&self, first: usize, rows: &mut [f32], job: &Job<'_>) {
        let pixels = job.output.rows * job.output.columns;
        let input_pixels = job.input.rows * job.input.columns;
        let count = rows.len() / pixels;
        let k = self.in_channels;
        let weights = &self.weights[first * k..(first + count) * k];
        assert!(job.x.len() == k * input_pixels && weights.len() == count * k, "{}: shapes checked by eval", self.name);
        // (first output pixel, pixels, first input pixel, input pixel step) of each block.
        let blocks: Box<dyn Iterator<Item = (usize, usize, usize, usize)>> = if self.stride == 1 {
            Box::new((0..pixels).step_by(BLOCK).map(|start| (start, BLOCK.min(pixels - start), start, 1)))
        } else {
            let (s, columns) = (self.stride, job.output.columns);
            Box::new((0..job.output.rows).map(move |r| (r * columns, columns, r * s * job.input.columns, s)))
        };
        for (start, block, input_start, step) in blocks {
            // The block's last input pixel is inside the input (`step` apart, in one row
            // at stride 2), and the output block inside `rows`: checked, as sgemm is unchecked.
            assert!(input_start + (block - 1) * step < input_pixels && start + block <= pixels);
            // SAFETY: A is `count × k` (row stride k) inside `weights`; B is `k × block`
            // (row stride `input_pixels`, column stride `step`) inside `x`, its last element
            // at `(k - 1) * input_pixels + input_start + (block - 1) * step` (asserted in
            // range above); C is `count × block` (row stride `pixels`) inside `rows` from
            // `start`: distinct elements of a slice borrowed mutably.
            unsafe {
                matrixmultiply::sgemm(
                    count, k, block, 1.0,
                    weights.as_ptr(), k as isize, 1,
                    job.x.as_ptr().add(input_start), input_pixels as isize, step as isize,
                    0.0,
                    rows.as_mut_ptr().add(start), pixels as isize, 1,
                );
            }
            for (r, row) in rows.chunks_exact_mut(pixels).enumerate() {
                let channel = first + r;
                let bias = self.bias[channel];
                let values = &mut row[start..start + block];
                match job.residual {
                    Some(res) => {
                        let res = &res[channel * pixels + start..channel * pixels + start + block];
                        for (v, &add) in values.iter_mut().zip(res) {
                            *v = *v + bias + add;
                        }
                    }
                    None => values.iter_mut().for_each(|v| *v += bias),
                }
                if self.relu {
                    values.iter_mut().for_each(|v| *v = v.max(0.0));
                }
            }
        }
    }
}
