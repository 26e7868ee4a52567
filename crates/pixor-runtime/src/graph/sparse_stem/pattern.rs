//! Finding the stem in an exported graph: up to two `Conv 3×3 → [BatchNorm] → Relu` units
//! on the input, with their BatchNorms folded into the kernels.

use tract_onnx::pb;

use crate::graph::onnx::{conv_folded, is_plain_conv, sole_consumer, FoldedConv};

/// One `Conv 3×3 (stride 1, pad 1) → [BatchNormalization] → Relu` unit, folded.
#[derive(Debug, Clone)]
pub(crate) struct StemLayer {
    pub in_channels: usize,
    pub out_channels: usize,
    /// Tap-major for the inner loop over output channels: `[ky * 3 + kx][c_in][c_out]`.
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
    /// The ReLU's output name: where the next layer, or tract, starts.
    pub output: String,
}

impl StemLayer {
    /// Tap `tap`'s (`ky * 3 + kx`) weights, `[c_in][c_out]`.
    pub fn tap(&self, tap: usize) -> &[f32] {
        let width = self.in_channels * self.out_channels;
        &self.weights[tap * width..(tap + 1) * width]
    }
}

/// The unit reading `input` (with `in_channels` channels), if it is one.
fn unit(graph: &pb::GraphProto, input: &str, in_channels: usize) -> Option<StemLayer> {
    let conv = sole_consumer(graph, input)?;
    if !is_plain_conv(conv, [3, 3], [1, 1, 1, 1], 1)
        || conv.input.first().map(String::as_str) != Some(input)
    {
        return None;
    }
    let FoldedConv {
        out_channels,
        kernel,
        bias,
        next,
        ..
    } = conv_folded(graph, conv)?;
    let next = next?;
    if kernel.len() != out_channels * in_channels * 9 || next.op_type != "Relu" {
        return None;
    }
    let mut weights = vec![0.0f32; 9 * in_channels * out_channels];
    for o in 0..out_channels {
        for c in 0..in_channels {
            for tap in 0..9 {
                weights[(tap * in_channels + c) * out_channels + o] =
                    kernel[(o * in_channels + c) * 9 + tap];
            }
        }
    }
    Some(StemLayer {
        in_channels,
        out_channels,
        weights,
        bias,
        output: next.output.first()?.clone(),
    })
}

/// The graph's first one or two units on its input (`in_channels` channels).
pub(crate) fn find(proto: &pb::ModelProto, in_channels: usize) -> Option<Vec<StemLayer>> {
    let graph = proto.graph.as_ref()?;
    let first = unit(graph, &graph.input.first()?.name, in_channels)?;
    let second = unit(graph, &first.output, first.out_channels);
    Some(std::iter::once(first).chain(second).collect())
}
