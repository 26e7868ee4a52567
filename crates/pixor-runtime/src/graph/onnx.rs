//! Reading an exported ONNX graph's structure: attributes, float initializers, consumers,
//! and a convolution's BatchNormalization folded into per-channel scale and bias.
//!
//! What the runtime derives from a graph at load time (the sparse stem, the fused
//! convolution units) finds its patterns with these; a graph that does not match is simply
//! run by tract as it is.

use tract_onnx::pb;

pub(crate) fn attr<'a>(node: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

pub(crate) fn ints(node: &pb::NodeProto, name: &str) -> Option<Vec<i64>> {
    attr(node, name).map(|a| a.ints.clone())
}

/// A float32 initializer's dims and values, if `name` is one.
pub(crate) fn float_tensor(graph: &pb::GraphProto, name: &str) -> Option<(Vec<i64>, Vec<f32>)> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    if t.data_type != pb::tensor_proto::DataType::Float as i32 {
        return None;
    }
    let data: Vec<f32> = if !t.float_data.is_empty() {
        t.float_data.clone()
    } else {
        t.raw_data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    };
    let len = t.dims.iter().try_fold(1i64, |acc, &d| acc.checked_mul(d))?;
    (len == data.len() as i64).then(|| (t.dims.clone(), data))
}

/// The one node reading `tensor`, if exactly one does and it is not a graph output.
pub(crate) fn sole_consumer<'a>(
    graph: &'a pb::GraphProto,
    tensor: &str,
) -> Option<&'a pb::NodeProto> {
    if graph.output.iter().any(|o| o.name == tensor) {
        return None;
    }
    let mut readers = graph
        .node
        .iter()
        .filter(|n| n.input.iter().any(|i| i == tensor));
    let first = readers.next()?;
    readers.next().is_none().then_some(first)
}

/// A Conv without padding tricks: the given kernel and pads, the same `stride` along both
/// axes, dilation 1, one group.
pub(crate) fn is_plain_conv(
    conv: &pb::NodeProto,
    kernel: [i64; 2],
    pads: [i64; 4],
    stride: i64,
) -> bool {
    let all = |name: &str, v: i64| ints(conv, name).is_none_or(|x| x.iter().all(|&d| d == v));
    conv.op_type == "Conv"
        && ints(conv, "kernel_shape").as_deref() == Some(&kernel[..])
        && ints(conv, "pads").map_or(pads == [0; 4], |p| p == pads)
        && all("strides", stride)
        && all("dilations", 1)
        && attr(conv, "group").is_none_or(|g| g.i == 1)
        && attr(conv, "auto_pad").is_none_or(|a| a.s.is_empty() || a.s == b"NOTSET")
}

/// A convolution with the BatchNormalization that alone reads its output (if any) folded
/// in, computed in f64 with the kernel scaled per output channel.
pub(crate) struct FoldedConv<'a> {
    pub out_channels: usize,
    /// `[out][in][kh][kw]`.
    pub kernel: Vec<f32>,
    pub bias: Vec<f32>,
    /// The tensor the folded convolution computes: the BatchNorm's output, or the Conv's.
    pub output: String,
    /// The one node reading `output`, if exactly one does.
    pub next: Option<&'a pb::NodeProto>,
}

pub(crate) fn conv_folded<'a>(
    graph: &'a pb::GraphProto,
    conv: &pb::NodeProto,
) -> Option<FoldedConv<'a>> {
    let (dims, mut kernel) = float_tensor(graph, conv.input.get(1)?)?;
    let out_channels = usize::try_from(*dims.first()?).ok()?;
    if dims.len() != 4 {
        return None;
    }
    let mut bias = match conv.input.get(2).filter(|b| !b.is_empty()) {
        Some(b) => float_tensor(graph, b)?.1,
        None => vec![0.0; out_channels],
    };
    if bias.len() != out_channels {
        return None;
    }
    let mut output = conv.output.first()?.clone();
    let mut next = sole_consumer(graph, &output);
    if let Some(bn) =
        next.filter(|n| n.op_type == "BatchNormalization" && n.input.first() == Some(&output))
    {
        let per_channel = |i: usize| {
            float_tensor(graph, bn.input.get(i)?)
                .map(|t| t.1)
                .filter(|v| v.len() == out_channels)
        };
        let (gamma, beta, mean, var) = (
            per_channel(1)?,
            per_channel(2)?,
            per_channel(3)?,
            per_channel(4)?,
        );
        if attr(bn, "training_mode").is_some_and(|a| a.i != 0) || bn.output.len() != 1 {
            return None;
        }
        let eps = attr(bn, "epsilon").map_or(1e-5, |a| a.f) as f64;
        let per_out = kernel.len() / out_channels;
        for o in 0..out_channels {
            let scale = gamma[o] as f64 / (var[o] as f64 + eps).sqrt();
            bias[o] = ((bias[o] as f64 - mean[o] as f64) * scale + beta[o] as f64) as f32;
            for w in &mut kernel[o * per_out..(o + 1) * per_out] {
                *w = (*w as f64 * scale) as f32;
            }
        }
        output = bn.output.first()?.clone();
        next = sole_consumer(graph, &output);
    }
    Some(FoldedConv {
        out_channels,
        kernel,
        bias,
        output,
        next,
    })
}
