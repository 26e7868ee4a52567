//! The BatchNorm-folding pass: each Conv → BatchNorm pair becomes one Conv with bias.

use crate::ir::{Graph, Op};
use crate::params::Tensor;
use crate::BuildError;

/// Folds every BatchNorm whose input is a Conv read by nothing else:
/// w' = w·γ/√(σ²+ε) per output channel, b' = (b − μ)·γ/√(σ²+ε) + β.
/// The folded Conv keeps the Conv's name; the BatchNorm node disappears. Returns
/// how many were folded. Arithmetic in f64, so the only error is the final rounding.
///
/// Refuses ([`BuildError::Shape`]) a pair whose parameters are missing, and what
/// [`Graph::infer_all`] refuses after folding; an error may leave the pairs before it
/// folded. Each BatchNorm found scans every node for its Conv's readers.
pub fn fold_batch_norms(graph: &mut Graph) -> Result<usize, BuildError> {
    let mut folded = 0;
    let mut id = 0;
    while id < graph.nodes.len() {
        let Op::BatchNorm { epsilon } = graph.nodes[id].op else {
            id += 1;
            continue;
        };
        let conv_id = graph.nodes[id].inputs[0];
        let sole_reader =
            graph.consumers(conv_id) == [id] && !graph.outputs.iter().any(|(_, o)| *o == conv_id);
        let Op::Conv(conv) = &graph.nodes[conv_id].op else {
            id += 1;
            continue;
        };
        if !sole_reader {
            id += 1;
            continue;
        }
        let (bn, cv) = (
            graph.nodes[id].name.clone(),
            graph.nodes[conv_id].name.clone(),
        );
        let get = |g: &Graph, n: &str| {
            g.params.get(n).cloned().ok_or_else(|| BuildError::Shape {
                node: bn.clone(),
                op: "BatchNormalization",
                detail: format!("parameter {n} is missing"),
            })
        };
        let gamma = get(graph, &format!("{bn}.weight"))?;
        let beta = get(graph, &format!("{bn}.bias"))?;
        let mean = get(graph, &format!("{bn}.running_mean"))?;
        let var = get(graph, &format!("{bn}.running_var"))?;
        let weight = get(graph, &format!("{cv}.weight"))?;
        let out_channels = weight.shape[0];
        let per_out = weight.len() / out_channels;
        let bias = if conv.bias {
            get(graph, &format!("{cv}.bias"))?.data
        } else {
            vec![0.0; out_channels]
        };

        let mut new_weight = weight.data.clone();
        let mut new_bias = vec![0.0f32; out_channels];
        for o in 0..out_channels {
            let scale = gamma.data[o] as f64 / (var.data[o] as f64 + epsilon as f64).sqrt();
            for w in &mut new_weight[o * per_out..(o + 1) * per_out] {
                *w = (*w as f64 * scale) as f32;
            }
            new_bias[o] =
                ((bias[o] as f64 - mean.data[o] as f64) * scale + beta.data[o] as f64) as f32;
        }
        graph.params.insert(
            format!("{cv}.weight"),
            Tensor {
                shape: weight.shape.clone(),
                data: new_weight,
            },
        );
        graph.params.insert(
            format!("{cv}.bias"),
            Tensor {
                shape: vec![out_channels],
                data: new_bias,
            },
        );
        for suffix in crate::ir::BN_SUFFIXES {
            graph.params.remove(&format!("{bn}.{suffix}"));
        }
        if let Op::Conv(c) = &mut graph.nodes[conv_id].op {
            c.bias = true;
        }
        remove_node(graph, id, conv_id);
        folded += 1;
    }
    graph.infer_all()?;
    Ok(folded)
}

/// Removes node `id`, redirecting its readers to `replacement`.
fn remove_node(graph: &mut Graph, id: usize, replacement: usize) {
    graph.nodes.remove(id);
    let remap = |i: usize| {
        if i == id {
            replacement
        } else if i > id {
            i - 1
        } else {
            i
        }
    };
    for node in &mut graph.nodes {
        for input in &mut node.inputs {
            *input = remap(*input);
        }
    }
    for (_, out) in &mut graph.outputs {
        *out = remap(*out);
    }
}
