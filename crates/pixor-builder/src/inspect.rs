//! What `pixor inspect` reports about a model: layers, shapes, sizes, cost, configuration.

use std::collections::BTreeMap;

use pixor_config::DetectorConfig;
use serde::Serialize;

use crate::ir::{Graph, Op, Shape};
use crate::onnx_write::tensor_name;

/// One row of the per-layer report: a node other than an input.
#[derive(Debug, Clone, Serialize)]
pub struct LayerSummary {
    /// The node's name.
    pub name: String,
    /// The ONNX operator it is written as.
    pub op: &'static str,
    /// The name of the tensor it produces: a graph output's name where it is one.
    pub output: String,
    /// Its output shape.
    pub shape: Shape,
    /// Its trainable parameter values, BatchNorm running statistics excluded.
    pub parameters: usize,
    /// Its multiply-accumulates per forward pass ([`Graph::node_macs`]).
    pub macs: u64,
}

/// Everything `pixor inspect` reports, as text ([`Self::to_text`]) or as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// The profile the model was built from.
    pub profile: String,
    /// The first input's (name, shape); an empty name and a zero shape if there is none.
    pub input: (String, Shape),
    /// Each output's (name, shape).
    pub outputs: Vec<(String, Shape)>,
    /// Every node but the inputs, in graph order.
    pub layers: Vec<LayerSummary>,
    /// How many nodes of each ONNX operator, inputs excluded.
    pub op_counts: BTreeMap<&'static str, usize>,
    /// Trainable parameters (BatchNorm running statistics excluded), as PyTorch counts them.
    pub parameters: usize,
    /// Every stored value, running statistics included.
    pub stored_values: usize,
    /// Multiply-accumulates of one forward pass ([`Graph::macs`]); saturating.
    pub macs: u64,
    /// The model's configuration.
    pub config: DetectorConfig,
}

/// The report on `graph` and its `config`. Infallible on a built or read graph; one
/// whose node ids point past its nodes panics.
pub fn summarize(graph: &Graph, config: &DetectorConfig) -> ModelSummary {
    let input = graph
        .nodes
        .iter()
        .find(|n| n.op == Op::Input)
        .map(|n| (n.name.clone(), n.shape))
        .unwrap_or_default();
    let mut op_counts = BTreeMap::new();
    let layers = graph
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.op != Op::Input)
        .map(|(id, n)| {
            *op_counts.entry(n.op.onnx_type()).or_insert(0) += 1;
            let parameters = n
                .param_names(graph)
                .iter()
                .filter(|p| !crate::params::is_running_stat(p))
                .filter_map(|p| graph.params.get(p))
                .map(|t| t.len())
                .sum();
            LayerSummary {
                name: n.name.clone(),
                op: n.op.onnx_type(),
                output: tensor_name(graph, id).to_string(),
                shape: n.shape,
                parameters,
                macs: graph.node_macs(id),
            }
        })
        .collect();
    ModelSummary {
        profile: config.profile.clone(),
        input,
        outputs: graph
            .outputs
            .iter()
            .map(|(name, id)| (name.clone(), graph.nodes[*id].shape))
            .collect(),
        layers,
        op_counts,
        parameters: graph.trainable_parameter_count(),
        stored_values: graph.params.iter().map(|(_, t)| t.len()).sum(),
        macs: graph.macs(),
        config: config.clone(),
    }
}

fn group_digits(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, ch) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

impl ModelSummary {
    /// The human-readable report; `with_layers` appends the per-layer table.
    pub fn to_text(&self, with_layers: bool) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "profile      {}", self.profile);
        let _ = writeln!(s, "input        {} {:?}", self.input.0, self.input.1);
        for (name, shape) in &self.outputs {
            let _ = writeln!(s, "output       {name} {shape:?}");
        }
        let _ = writeln!(
            s,
            "parameters   {} trainable ({} values stored)",
            group_digits(self.parameters as u64),
            group_digits(self.stored_values as u64)
        );
        let _ = writeln!(
            s,
            "MACs         {} ({:.2} G per frame)",
            group_digits(self.macs),
            self.macs as f64 / 1e9
        );
        let ops: Vec<String> = self
            .op_counts
            .iter()
            .map(|(op, n)| format!("{op} {n}"))
            .collect();
        let _ = writeln!(s, "layers       {} ({})", self.layers.len(), ops.join(", "));
        let c = &self.config;
        let _ = writeln!(
            s,
            "roi          x {:?} y {:?} z {:?} m, {} m cells, {} m slices",
            c.roi.x, c.roi.y, c.roi.z, c.resolution.xy, c.resolution.z
        );
        let _ = writeln!(
            s,
            "channels     {} ({} .. {})",
            c.channels.len(),
            c.channels.first().map_or("", |x| x),
            c.channels.last().map_or("", |x| x)
        );
        let _ = writeln!(
            s,
            "decoding     stride {}, anchor {:?}, score > {}, NMS IoU {}, top {}",
            c.output_stride, c.cell_anchor, c.score_threshold, c.nms_iou, c.pre_nms_top_k
        );
        let _ = writeln!(
            s,
            "targets      mean {:?} std {:?}",
            c.target_mean, c.target_std
        );
        if with_layers {
            let _ = writeln!(
                s,
                "\n{:<40} {:<20} {:>22} {:>10} {:>16}",
                "layer", "op", "output shape", "params", "MACs"
            );
            for l in &self.layers {
                let _ = writeln!(
                    s,
                    "{:<40} {:<20} {:>22} {:>10} {:>16}",
                    l.name,
                    l.op,
                    format!("{:?}", l.shape),
                    l.parameters,
                    group_digits(l.macs)
                );
            }
        }
        s
    }
}
