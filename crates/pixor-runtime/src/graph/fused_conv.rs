//! Convolution units (Conv 1×1 or 3×3 → [BatchNorm] → [Add] → [Relu]) on the runtime's kernels.
//!
//! tract lowers a convolution to a matrix product whose kernel choice suits large inner
//! dimensions, not PIXOR's bottleneck blocks (24 to 96 input channels, few outputs), and
//! runs a single-threaded `Pad` before each 3×3 (BENCHMARKS.md has the figures). A
//! [`FusedConv`] node computes `relu(conv(x, W) + b [+ residual])` for a whole unit: on the
//! AVX-512 kernel path with [`crate::kernels::direct_conv`] (both kernel sizes, stride 1
//! or 2); on the others only the 1×1s, with `matrixmultiply`'s sgemm straight into the
//! output, one block of pixels at a time (one output row at stride 2), bias, residual
//! and ReLU applied while the block is in cache, the 3×3s left to tract. Work is split
//! among tract's threads. At load time [`find`] reads the units in the exported graph
//! and [`splice`] replaces them in tract's typed model; the ONNX file is untouched and
//! `pixor verify` checks the result against onnxruntime running the whole graph.

use std::collections::HashSet;
use std::sync::Arc;

use rayon::prelude::*;
use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::pb;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;

use crate::error::ModelErrorKind;
use crate::graph::onnx::{conv_folded, is_plain_conv, sole_consumer, FoldedConv};
use crate::kernels::direct_conv::{self, ConvGeometry, DirectConv};
use crate::options::Kernels;

/// Pixels per sgemm call: the block of output (channels × pixels) stays in L2 for the
/// epilogue.
const BLOCK: usize = 2048;

/// One `Conv 1×1 or 3×3 → [BatchNormalization] → [Add residual] → [Relu]` unit of the graph.
#[derive(Debug, Clone)]
pub(crate) struct ConvUnit {
    /// The Conv's input tensor, the residual's, and the unit's output tensor.
    pub input: String,
    pub residual: Option<String>,
    pub output: String,
    pub op: FusedConv,
}

#[derive(Debug, Clone)]
pub(crate) struct FusedConv {
    name: String,
    /// Kernel 1, or 3 with padding 1 (then only on [`Kernel::Direct`]); stride 1 or 2.
    geometry: ConvGeometry,
    residual: bool,
    relu: bool,
    kernel: Kernel,
}

/// What computes the unit.
#[derive(Debug, Clone)]
enum Kernel {
    /// The AVX-512 kernel, with its packed weights: wherever the CPU allows.
    Direct(Arc<DirectConv>),
    /// `matrixmultiply`'s sgemm, 1×1 units only: `[out][in]` weights, BatchNorm folded.
    Sgemm {
        weights: Arc<Vec<f32>>,
        bias: Arc<Vec<f32>>,
    },
}

impl PartialEq for FusedConv {
    fn eq(&self, other: &Self) -> bool {
        let same_kernel = match (&self.kernel, &other.kernel) {
            (Kernel::Direct(a), Kernel::Direct(b)) => a == b,
            (
                Kernel::Sgemm {
                    weights: wa,
                    bias: ba,
                },
                Kernel::Sgemm {
                    weights: wb,
                    bias: bb,
                },
            ) => direct_conv::same_bits(wa, wb) && direct_conv::same_bits(ba, bb),
            _ => false,
        };
        (self.name == other.name && self.geometry == other.geometry)
            && (self.residual, self.relu) == (other.residual, other.relu)
            && same_kernel
    }
}

impl Eq for FusedConv {}

/// Every unit of the graph whose intermediate tensors only the unit reads. A node goes to
/// one unit at most, the first in graph order: where a block's Add sums two 1×1 branches
/// (its last convolution and its downsampling shortcut), only one of them takes it. The
/// 3×3 units are taken only where the CPU runs [`DirectConv`].
pub(crate) fn find(proto: &pb::ModelProto, isa: Kernels) -> Vec<ConvUnit> {
    let Some(graph) = proto.graph.as_ref() else {
        return Vec::new();
    };
    let direct = direct_conv::runs_on(isa);
    let mut claimed: HashSet<&str> = HashSet::new();
    let mut units = Vec::new();
    for conv in &graph.node {
        if let Some((unit, nodes)) = unit(graph, conv, &claimed, direct) {
            claimed.extend(nodes);
            units.push(unit);
        }
    }
    units
}

/// The unit starting at `conv`, taking no node of `claimed`, and the names of the Add and
/// Relu nodes it takes; `direct`: whether [`DirectConv`] runs here.
fn unit<'g>(
    graph: &'g pb::GraphProto,
    conv: &pb::NodeProto,
    claimed: &HashSet<&str>,
    direct: bool,
) -> Option<(ConvUnit, Vec<&'g str>)> {
    let (kernel, stride) = if let Some(stride) = [1, 2]
        .into_iter()
        .find(|&s| is_plain_conv(conv, [1, 1], [0; 4], s))
    {
        (1, stride as usize)
    } else if let Some(stride) = [1, 2]
        .into_iter()
        .find(|&s| direct && is_plain_conv(conv, [3, 3], [1; 4], s))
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
    // The direct kernel wherever it runs: alone, the narrowing 1×1s (192→48) were a little
    // slower than the sgemm, but over the whole network the direct kernel on every unit
    // was faster.
    let geometry = ConvGeometry {
        in_channels,
        out_channels,
        kernel,
        stride,
    };
    let kernel = match direct
        .then(|| DirectConv::new(geometry, &weights, &bias, relu))
        .flatten()
    {
        Some(d) => Kernel::Direct(Arc::new(d)),
        None if kernel == 1 => Kernel::Sgemm {
            weights: Arc::new(weights),
            bias: Arc::new(bias),
        },
        None => return None,
    };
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
        let kernel = match self.kernel {
            Kernel::Direct(_) => "AVX-512 direct convolution".to_string(),
            Kernel::Sgemm { .. } => {
                format!("matrixmultiply sgemm in blocks of {BLOCK} pixels or one output row")
            }
        };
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

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let x_view = inputs[0].try_as_plain_ram()?;
        let x = x_view.as_slice::<f32>()?;
        let residual_view = if self.residual {
            Some(inputs[1].try_as_plain_ram()?)
        } else {
            None
        };
        let residual = match &residual_view {
            Some(view) => Some(view.as_slice::<f32>()?),
            None => None,
        };
        let g = self.geometry;
        let input = Grid {
            rows: inputs[0].shape()[2],
            columns: inputs[0].shape()[3],
        };
        let (rows, columns) = g.output_grid((input.rows, input.columns));
        let output = Grid { rows, columns };
        ensure!(
            x.len() == g.in_channels * input.rows * input.columns,
            "{}: input of {} floats for {input:?}",
            self.name,
            x.len()
        );
        // SAFETY: every element is written before the tensor is read: the direct kernel's
        // tiles, like the blocks of `compute_rows`, cover every output pixel of every
        // channel, and sgemm with beta 0 writes its whole C without reading it.
        let mut out = unsafe {
            Tensor::uninitialized::<f32>(&[1, g.out_channels, output.rows, output.columns])?
        };
        let mut y_view = out.try_as_plain_ram_mut()?;
        let y = y_view.as_slice_mut::<f32>()?;
        let pixels = output.rows * output.columns;
        let executor = current_tract_executor();
        let groups = match &executor {
            Executor::SingleThread => 1,
            Executor::MultiThread(pool) => pool.current_num_threads(),
            Executor::RayonGlobal => rayon::current_num_threads(),
        };
        let run = |y: &mut [f32]| match &self.kernel {
            Kernel::Direct(direct) => {
                direct.run((input.rows, input.columns), x, residual, y, groups)
            }
            Kernel::Sgemm { weights, bias } => {
                let job = Job {
                    x,
                    residual,
                    input,
                    output,
                    weights,
                    bias,
                };
                if groups <= 1 {
                    self.compute_rows(0, y, &job)
                } else {
                    let rows_per_group = g.out_channels.div_ceil(groups);
                    y.par_chunks_mut(rows_per_group * pixels)
                        .enumerate()
                        .for_each(|(i, rows)| self.compute_rows(i * rows_per_group, rows, &job))
                }
            }
        };
        match executor {
            Executor::MultiThread(pool) => pool.install(|| run(y)),
            _ => run(y),
        }
        Ok(tvec!(out.into_tvalue()))
    }
}

#[derive(Debug, Clone, Copy)]
struct Grid {
    rows: usize,
    columns: usize,
}

/// One evaluation's inputs on the sgemm path.
struct Job<'a> {
    x: &'a [f32],
    residual: Option<&'a [f32]>,
    input: Grid,
    output: Grid,
    /// `[out][in]`, and the bias per output channel.
    weights: &'a [f32],
    bias: &'a [f32],
}

impl FusedConv {
    /// Output channels `first..` (as many as `rows` holds) for every output pixel: blocks
    /// of [`BLOCK`] contiguous pixels at stride 1, one output row at stride 2 (whose input
    /// pixels are every second one of an input row).
    fn compute_rows(&self, first: usize, rows: &mut [f32], job: &Job<'_>) {
        let pixels = job.output.rows * job.output.columns;
        let input_pixels = job.input.rows * job.input.columns;
        let count = rows.len() / pixels;
        let k = self.geometry.in_channels;
        let weights = &job.weights[first * k..(first + count) * k];
        assert!(
            job.x.len() == k * input_pixels && weights.len() == count * k,
            "{}: shapes checked by eval",
            self.name
        );
        // (first output pixel, pixels, first input pixel, input pixel step) of each block.
        let blocks: Box<dyn Iterator<Item = (usize, usize, usize, usize)>> =
            if self.geometry.stride == 1 {
                Box::new(
                    (0..pixels)
                        .step_by(BLOCK)
                        .map(|start| (start, BLOCK.min(pixels - start), start, 1)),
                )
            } else {
                let (s, columns) = (self.geometry.stride, job.output.columns);
                Box::new(
                    (0..job.output.rows)
                        .map(move |r| (r * columns, columns, r * s * job.input.columns, s)),
                )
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
                    count,
                    k,
                    block,
                    1.0,
                    weights.as_ptr(),
                    k as isize,
                    1,
                    job.x.as_ptr().add(input_start),
                    input_pixels as isize,
                    step as isize,
                    0.0,
                    rows.as_mut_ptr().add(start),
                    pixels as isize,
                    1,
                );
            }
            for (r, row) in rows.chunks_exact_mut(pixels).enumerate() {
                let channel = first + r;
                let bias = job.bias[channel];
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
