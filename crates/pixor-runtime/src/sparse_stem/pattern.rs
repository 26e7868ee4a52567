//! Finding the stem in an exported graph: up to two `Conv 3×3 → [BatchNorm] → Relu` units
//! on the input, with their BatchNorms folded into the kernels.

use tract_onnx::pb;

/// One `Conv 3×3 (stride 1, pad 1) → [BatchNormalization] → Relu` unit, folded.
#[derive(Debug, Clone)]
pub(super) struct StemLayer {
    pub in_channels: usize,
    pub out_channels: usize,
    /// Tap-major for the inner loop over output channels: `[ky * 3 + kx][c_in][c_out]`.
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
    /// The ReLU's output name: where the next layer, or tract, starts.
    pub output: String,
}

impl StemLayer {
    /// `Σ_c W[tap][c][..] × input[c]` added to `acc`.
    #[inline]
    pub fn accumulate(&self, tap: usize, input: impl Iterator<Item = (usize, f32)>, acc: &mut [f32]) {
        let block = &self.weights[tap * self.in_channels * self.out_channels..(tap + 1) * self.in_channels * self.out_channels];
        for (c, v) in input {
            let w = &block[c * self.out_channels..(c + 1) * self.out_channels];
            for (a, &w) in acc.iter_mut().zip(w) {
                *a += v * w;
            }
        }
    }
}

fn attr<'a>(node: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

fn ints(node: &pb::NodeProto, name: &str) -> Option<Vec<i64>> {
    attr(node, name).map(|a| a.ints.clone())
}

fn float_tensor(graph: &pb::GraphProto, name: &str) -> Option<(Vec<i64>, Vec<f32>)> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    if t.data_type != pb::tensor_proto::DataType::Float as i32 {
        return None;
    }
    let data: Vec<f32> = if !t.float_data.is_empty() {
        t.float_data.clone()
    } else {
        t.raw_data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
    };
    let len = t.dims.iter().try_fold(1i64, |acc, &d| acc.checked_mul(d))?;
    (len == data.len() as i64).then(|| (t.dims.clone(), data))
}

/// The one node reading `tensor`, if exactly one does and it is not a graph output.
fn sole_consumer<'a>(graph: &'a pb::GraphProto, tensor: &str) -> Option<&'a pb::NodeProto> {
    if graph.output.iter().any(|o| o.name == tensor) {
        return None;
    }
    let mut readers = graph.node.iter().filter(|n| n.input.iter().any(|i| i == tensor));
    let first = readers.next()?;
    readers.next().is_none().then_some(first)
}

/// The unit reading `input` (with `in_channels` channels), if it is one.
fn unit(graph: &pb::GraphProto, input: &str, in_channels: usize) -> Option<StemLayer> {
    let conv = sole_consumer(graph, input)?;
    let all = |name: &str, v: i64| ints(conv, name).is_none_or(|x| x.iter().all(|&d| d == v));
    let plain = conv.op_type == "Conv"
        && conv.input.first().map(String::as_str) == Some(input)
        && ints(conv, "kernel_shape") == Some(vec![3, 3])
        && ints(conv, "pads") == Some(vec![1, 1, 1, 1])
        && all("strides", 1)
        && all("dilations", 1)
        && attr(conv, "group").is_none_or(|g| g.i == 1)
        && attr(conv, "auto_pad").is_none_or(|a| a.s.is_empty() || a.s == b"NOTSET");
    if !plain {
        return None;
    }
    let (dims, kernel) = float_tensor(graph, conv.input.get(1)?)?;
    let [out_channels, c, 3, 3] = dims[..] else { return None };
    let out_channels = usize::try_from(out_channels).ok()?;
    if usize::try_from(c).ok()? != in_channels {
        return None;
    }
    let mut bias = match conv.input.get(2).filter(|b| !b.is_empty()) {
        Some(b) => float_tensor(graph, b)?.1,
        None => vec![0.0; out_channels],
    };
    let mut scale = vec![1.0f64; out_channels];
    if bias.len() != out_channels {
        return None;
    }
    let mut next = sole_consumer(graph, conv.output.first()?)?;
    if next.op_type == "BatchNormalization" {
        let per_channel = |i: usize| float_tensor(graph, next.input.get(i)?).map(|t| t.1).filter(|v| v.len() == out_channels);
        let (gamma, beta, mean, var) = (per_channel(1)?, per_channel(2)?, per_channel(3)?, per_channel(4)?);
        if attr(next, "training_mode").is_some_and(|a| a.i != 0) || next.output.len() != 1 {
            return None;
        }
        let eps = attr(next, "epsilon").map_or(1e-5, |a| a.f) as f64;
        for o in 0..out_channels {
            scale[o] = gamma[o] as f64 / (var[o] as f64 + eps).sqrt();
            bias[o] = ((bias[o] as f64 - mean[o] as f64) * scale[o] + beta[o] as f64) as f32;
        }
        next = sole_consumer(graph, next.output.first()?)?;
    }
    if next.op_type != "Relu" {
        return None;
    }
    let mut weights = vec![0.0f32; 9 * in_channels * out_channels];
    for o in 0..out_channels {
        for c in 0..in_channels {
            for tap in 0..9 {
                let w = kernel[(o * in_channels + c) * 9 + tap] as f64 * scale[o];
                weights[(tap * in_channels + c) * out_channels + o] = w as f32;
            }
        }
    }
    Some(StemLayer { in_channels, out_channels, weights, bias, output: next.output.first()?.clone() })
}

/// The graph's first one or two units on its input (`in_channels` channels).
pub(super) fn find(proto: &pb::ModelProto, in_channels: usize) -> Option<Vec<StemLayer>> {
    let graph = proto.graph.as_ref()?;
    let first = unit(graph, &graph.input.first()?.name, in_channels)?;
    let second = unit(graph, &first.output, first.out_channels);
    Some(std::iter::once(first).chain(second).collect())
}
