//! The typed graph IR: nodes, their ops, and shape inference whose errors name the node.

use crate::params::Params;
use crate::BuildError;

/// A 4-D activation shape, NCHW (batch is always 1 in PIXOR).
pub type Shape = [usize; 4];

/// Index of a node in [`Graph::nodes`].
pub type NodeId = usize;

/// A 2-D convolution (ONNX `Conv`, one group, no dilation); the input channels are
/// the input's.
#[derive(Clone, Debug, PartialEq)]
pub struct Conv {
    /// Output channels: dim 0 of the weight.
    pub out_channels: usize,
    /// Kernel size, (height, width).
    pub kernel: [usize; 2],
    /// Stride, (height, width).
    pub stride: [usize; 2],
    /// ONNX order: [top, left, bottom, right].
    pub pads: [usize; 4],
    /// Whether the node has a `<name>.bias` parameter.
    pub bias: bool,
}

/// A 2-D transposed convolution (ONNX `ConvTranspose`, one group, no dilation).
#[derive(Clone, Debug, PartialEq)]
pub struct ConvTranspose {
    /// Output channels: dim 1 of the weight.
    pub out_channels: usize,
    /// Kernel size, (height, width).
    pub kernel: [usize; 2],
    /// Stride, (height, width).
    pub stride: [usize; 2],
    /// ONNX order: [top, left, bottom, right].
    pub pads: [usize; 4],
    /// Extra output rows and columns at the end, (height, width); each below the stride.
    pub output_padding: [usize; 2],
    /// Whether the node has a `<name>.bias` parameter.
    pub bias: bool,
}

/// A 2-D max pool (ONNX `MaxPool`).
#[derive(Clone, Debug, PartialEq)]
pub struct MaxPool {
    /// Window size, (height, width).
    pub kernel: [usize; 2],
    /// Stride, (height, width).
    pub stride: [usize; 2],
    /// ONNX order: [top, left, bottom, right].
    pub pads: [usize; 4],
}

/// What a node computes: the ONNX operators the builder writes and reads back.
#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// A network input; its shape is given, not inferred.
    Input,
    /// A convolution: parameters `weight` and, if it has one, `bias`.
    Conv(Conv),
    /// A transposed convolution: parameters `weight` and, if it has one, `bias`.
    ConvTranspose(ConvTranspose),
    /// Inference-mode batch normalization, parameters [`BN_SUFFIXES`].
    BatchNorm {
        /// Added to the variance before its square root.
        epsilon: f32,
    },
    /// Element-wise max(x, 0).
    Relu,
    /// Element-wise logistic function.
    Sigmoid,
    /// Element-wise sum of two inputs of the same shape (no broadcasting).
    Add,
    /// Concatenation along channels.
    Concat,
    /// A max pool.
    MaxPool(MaxPool),
}

impl Op {
    /// The ONNX operator this op is written as.
    pub fn onnx_type(&self) -> &'static str {
        match self {
            Op::Input => "Input",
            Op::Conv(_) => "Conv",
            Op::ConvTranspose(_) => "ConvTranspose",
            Op::BatchNorm { .. } => "BatchNormalization",
            Op::Relu => "Relu",
            Op::Sigmoid => "Sigmoid",
            Op::Add => "Add",
            Op::Concat => "Concat",
            Op::MaxPool(_) => "MaxPool",
        }
    }

    /// The parameters this op owns, as (suffix appended to the node name, shape),
    /// in the order ONNX takes them as inputs; `input` is the shape of its first input.
    pub fn param_specs(&self, input: &Shape) -> Vec<(&'static str, Vec<usize>)> {
        let c_in = input[1];
        match self {
            Op::Conv(c) => {
                let mut v = vec![(
                    "weight",
                    vec![c.out_channels, c_in, c.kernel[0], c.kernel[1]],
                )];
                if c.bias {
                    v.push(("bias", vec![c.out_channels]));
                }
                v
            }
            Op::ConvTranspose(c) => {
                let mut v = vec![(
                    "weight",
                    vec![c_in, c.out_channels, c.kernel[0], c.kernel[1]],
                )];
                if c.bias {
                    v.push(("bias", vec![c.out_channels]));
                }
                v
            }
            Op::BatchNorm { .. } => BN_SUFFIXES.iter().map(|s| (*s, vec![c_in])).collect(),
            _ => vec![],
        }
    }

    fn arity(&self) -> std::ops::RangeInclusive<usize> {
        match self {
            Op::Input => 0..=0,
            Op::Add => 2..=2,
            Op::Concat => 1..=usize::MAX,
            _ => 1..=1,
        }
    }
}

/// BatchNormalization parameters in ONNX input order, named as PyTorch names them.
pub const BN_SUFFIXES: [&str; 4] = ["weight", "bias", "running_mean", "running_var"];

/// One operation of a [`Graph`].
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Unique; also the prefix of the node's parameter names (`<name>.weight`).
    pub name: String,
    /// What it computes.
    pub op: Op,
    /// The nodes it reads, in operand order.
    pub inputs: Vec<NodeId>,
    /// Its output shape, as last inferred.
    pub shape: Shape,
}

impl Node {
    /// The names of this node's parameters (`<name>.<suffix>`), in ONNX input order;
    /// none for a node without inputs. Panics if its first input is not in `graph`.
    pub fn param_names(&self, graph: &Graph) -> Vec<String> {
        match self.inputs.first() {
            Some(&i) => self
                .op
                .param_specs(&graph.nodes[i].shape)
                .into_iter()
                .map(|(suffix, _)| format!("{}.{suffix}", self.name))
                .collect(),
            None => vec![],
        }
    }
}

/// A PIXOR network: nodes in topological order, named outputs, parameters.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    /// Every node, each after the nodes it reads.
    pub nodes: Vec<Node>,
    /// The network outputs as (output name, node producing it).
    pub outputs: Vec<(String, NodeId)>,
    /// Every node's parameters, named `<node>.<suffix>`.
    pub params: Params,
}

fn shape_error(node: &str, op: &Op, detail: String) -> BuildError {
    BuildError::Shape {
        node: node.to_string(),
        op: op.onnx_type(),
        detail,
    }
}

/// Output extent of a window op; `None` when the window does not fit or the
/// arithmetic would overflow (sizes from a file can be anything).
fn spatial_out(input: usize, kernel: usize, stride: usize, pad: usize) -> Option<usize> {
    let padded = input.checked_add(pad)?;
    // A kernel of 0 (a MaxPool without kernel_shape) over usize::MAX padded cells
    // overflows the + 1.
    (padded >= kernel && stride > 0)
        .then(|| ((padded - kernel) / stride).checked_add(1))
        .flatten()
}

/// Output shape of `op` named `node` applied to `inputs`, checking the parameters'
/// shapes in `params` where the op has any.
///
/// Refuses ([`BuildError::Shape`], naming `node`) a wrong number of inputs, a missing
/// or misshapen parameter, a window that does not fit its input, transposed-conv pads
/// or output padding that give no output, Add operands of different shapes, Concat
/// inputs that differ outside the channel axis, sizes that overflow, and any
/// [`Op::Input`], whose shape is given rather than inferred.
pub fn infer_shape(
    node: &str,
    op: &Op,
    inputs: &[Shape],
    params: &Params,
) -> Result<Shape, BuildError> {
    if !op.arity().contains(&inputs.len()) {
        return Err(shape_error(
            node,
            op,
            format!("takes {:?} inputs, got {}", op.arity(), inputs.len()),
        ));
    }
    if let Some(first) = inputs.first() {
        for (suffix, expected) in op.param_specs(first) {
            let name = format!("{node}.{suffix}");
            match params.get(&name) {
                None => {
                    return Err(shape_error(
                        node,
                        op,
                        format!("parameter {name} is missing"),
                    ))
                }
                Some(t) if t.shape != expected => {
                    return Err(shape_error(
                        node,
                        op,
                        format!(
                        "parameter {name} has shape {:?} but input {first:?} needs {expected:?}",
                        t.shape
                    ),
                    ))
                }
                Some(_) => {}
            }
        }
    }
    let spatial = |x: &Shape,
                   k: [usize; 2],
                   s: [usize; 2],
                   p: [usize; 4]|
     -> Result<[usize; 2], BuildError> {
        let out = |axis: usize| {
            spatial_out(
                x[2 + axis],
                k[axis],
                s[axis],
                p[axis].checked_add(p[axis + 2])?,
            )
        };
        match (out(0), out(1)) {
            (Some(h), Some(w)) => Ok([h, w]),
            _ => Err(shape_error(
                node,
                op,
                format!("kernel {k:?} with pads {p:?} does not fit input {x:?}"),
            )),
        }
    };
    let shape = match op {
        Op::Input => {
            return Err(shape_error(
                node,
                op,
                "an input has no inferred shape".into(),
            ))
        }
        Op::Conv(c) => {
            let [h, w] = spatial(&inputs[0], c.kernel, c.stride, c.pads)?;
            [inputs[0][0], c.out_channels, h, w]
        }
        Op::MaxPool(p) => {
            let [h, w] = spatial(&inputs[0], p.kernel, p.stride, p.pads)?;
            [inputs[0][0], inputs[0][1], h, w]
        }
        Op::ConvTranspose(c) => {
            let x = &inputs[0];
            let mut hw = [0; 2];
            for axis in 0..2 {
                let full = (x[2 + axis].max(1) - 1)
                    .checked_mul(c.stride[axis])
                    .and_then(|v| v.checked_add(c.kernel[axis]))
                    .and_then(|v| v.checked_add(c.output_padding[axis]));
                let pads = c.pads[axis].checked_add(c.pads[axis + 2]);
                let (Some(full), Some(pads)) = (full, pads) else {
                    return Err(shape_error(
                        node,
                        op,
                        format!(
                            "sizes overflow: stride {:?}, kernel {:?}, pads {:?}",
                            c.stride, c.kernel, c.pads
                        ),
                    ));
                };
                if c.output_padding[axis] >= c.stride[axis] || full <= pads {
                    return Err(shape_error(
                        node,
                        op,
                        format!(
                            "output_padding {:?} and pads {:?} are invalid for stride {:?} on input {x:?}",
                            c.output_padding, c.pads, c.stride
                        ),
                    ));
                }
                hw[axis] = full - pads;
            }
            [x[0], c.out_channels, hw[0], hw[1]]
        }
        Op::BatchNorm { .. } | Op::Relu | Op::Sigmoid => inputs[0],
        Op::Add => {
            if inputs[0] != inputs[1] {
                return Err(shape_error(
                    node,
                    op,
                    format!("operand shapes differ: {:?} and {:?}", inputs[0], inputs[1]),
                ));
            }
            inputs[0]
        }
        Op::Concat => {
            let mut out = inputs[0];
            for s in &inputs[1..] {
                if (s[0], s[2], s[3]) != (out[0], out[2], out[3]) {
                    return Err(shape_error(
                        node,
                        op,
                        format!(
                            "inputs {:?} and {s:?} differ outside the channel axis",
                            inputs[0]
                        ),
                    ));
                }
                out[1] = out[1].checked_add(s[1]).ok_or_else(|| {
                    shape_error(
                        node,
                        op,
                        format!("the channels of its {} inputs overflow", inputs.len()),
                    )
                })?;
            }
            out
        }
    };
    Ok(shape)
}

impl Graph {
    /// The id of the node named `name`, if any; a linear search.
    pub fn node_id(&self, name: &str) -> Option<NodeId> {
        self.nodes.iter().position(|n| n.name == name)
    }

    /// The shape of the output named `name`, if the graph has one.
    pub fn output_shape(&self, name: &str) -> Option<Shape> {
        self.outputs
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, id)| self.nodes[*id].shape)
    }

    /// Re-runs shape inference over the whole graph, refreshing each node's shape;
    /// used after passes and after reading a graph from a file.
    ///
    /// Refuses ([`BuildError::Shape`]) a node that reads a node not before it, and what
    /// [`infer_shape`] refuses; the nodes before the refused one keep their new shapes.
    pub fn infer_all(&mut self) -> Result<(), BuildError> {
        for id in 0..self.nodes.len() {
            let node = &self.nodes[id];
            if node.op == Op::Input {
                continue;
            }
            if let Some(&bad) = node.inputs.iter().find(|&&i| i >= id) {
                return Err(shape_error(
                    &node.name,
                    &node.op,
                    format!("input {bad} is not computed before it"),
                ));
            }
            let inputs: Vec<Shape> = node.inputs.iter().map(|&i| self.nodes[i].shape).collect();
            let shape = infer_shape(&node.name, &node.op, &inputs, &self.params)?;
            self.nodes[id].shape = shape;
        }
        Ok(())
    }

    /// Ids of the nodes that read node `id`'s output; a scan of every node.
    pub fn consumers(&self, id: NodeId) -> Vec<NodeId> {
        (0..self.nodes.len())
            .filter(|&n| self.nodes[n].inputs.contains(&id))
            .collect()
    }

    /// Multiply-accumulates of one forward pass (convolutions only).
    pub fn macs(&self) -> u64 {
        (0..self.nodes.len()).map(|id| self.node_macs(id)).sum()
    }

    /// Multiply-accumulates of node `id`: each output of a Conv reads C_in × kernel
    /// inputs; each input of a ConvTranspose is scattered to C_out × kernel outputs.
    /// Panics if `id` is not a node of the graph.
    pub fn node_macs(&self, id: NodeId) -> u64 {
        let n = &self.nodes[id];
        let input = n
            .inputs
            .first()
            .map(|&i| self.nodes[i].shape)
            .unwrap_or_default();
        // Saturating: a graph read from a file may claim absurd sizes.
        let product = |v: &[usize]| v.iter().fold(1u64, |n, &d| n.saturating_mul(d as u64));
        match &n.op {
            Op::Conv(c) => {
                product(&n.shape).saturating_mul(product(&[input[1], c.kernel[0], c.kernel[1]]))
            }
            Op::ConvTranspose(c) => {
                product(&input).saturating_mul(product(&[c.out_channels, c.kernel[0], c.kernel[1]]))
            }
            _ => 0,
        }
    }

    /// Count of trainable parameters: everything but BatchNorm running statistics.
    pub fn trainable_parameter_count(&self) -> usize {
        self.params
            .iter()
            .filter(|(name, _)| !crate::params::is_running_stat(name))
            .map(|(_, t)| t.len())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Tensor;

    fn conv(out: usize, k: usize, s: usize, p: usize) -> Op {
        Op::Conv(Conv {
            out_channels: out,
            kernel: [k; 2],
            stride: [s; 2],
            pads: [p; 4],
            bias: false,
        })
    }

    fn params_with(name: &str, shape: Vec<usize>) -> Params {
        let mut p = Params::default();
        p.insert(name.into(), Tensor::zeros(shape));
        p
    }

    #[test]
    fn conv_shapes_follow_the_onnx_formula() {
        let p = params_with("c.weight", vec![24, 32, 3, 3]);
        assert_eq!(
            infer_shape("c", &conv(24, 3, 2, 1), &[[1, 32, 800, 700]], &p).unwrap(),
            [1, 24, 400, 350]
        );
        assert_eq!(
            infer_shape("c", &conv(24, 3, 2, 1), &[[1, 32, 175, 175]], &p).unwrap(),
            [1, 24, 88, 88]
        );
    }

    #[test]
    fn conv_transpose_reaches_the_lateral_size() {
        let op = Op::ConvTranspose(ConvTranspose {
            out_channels: 96,
            kernel: [3, 3],
            stride: [2, 2],
            pads: [1, 1, 1, 1],
            output_padding: [1, 0],
            bias: true,
        });
        let mut p = params_with("d.weight", vec![128, 96, 3, 3]);
        p.insert("d.bias".into(), Tensor::zeros(vec![96]));
        assert_eq!(
            infer_shape("d", &op, &[[1, 128, 100, 88]], &p).unwrap(),
            [1, 96, 200, 175]
        );
    }

    #[test]
    fn errors_name_the_node_and_the_shapes() {
        let p = params_with("backbone.conv1.weight", vec![32, 36, 3, 3]);
        let err = infer_shape(
            "backbone.conv1",
            &conv(32, 3, 1, 1),
            &[[1, 38, 800, 700]],
            &p,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("backbone.conv1")
                && err.contains("[32, 36, 3, 3]")
                && err.contains("[32, 38, 3, 3]"),
            "{err}"
        );

        let err = infer_shape(
            "p5",
            &Op::Add,
            &[[1, 128, 100, 88], [1, 128, 100, 87]],
            &Params::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("p5") && err.contains("Add") && err.contains("[1, 128, 100, 87]"),
            "{err}"
        );

        let err = infer_shape(
            "tiny",
            &Op::MaxPool(MaxPool {
                kernel: [5, 5],
                stride: [1, 1],
                pads: [0; 4],
            }),
            &[[1, 4, 3, 3]],
            &Params::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("tiny") && err.contains("[1, 4, 3, 3]"),
            "{err}"
        );

        let err = infer_shape(
            "c",
            &conv(32, 3, 1, 1),
            &[[1, 36, 8, 8]],
            &Params::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("c.weight is missing"), "{err}");
    }

    #[test]
    fn absurd_sizes_from_a_file_are_errors_not_overflows() {
        let p = params_with("c.weight", vec![1, 1, 3, 3]);
        let huge = Op::Conv(Conv {
            out_channels: 1,
            kernel: [3; 2],
            stride: [1; 2],
            pads: [usize::MAX; 4],
            bias: false,
        });
        assert!(infer_shape("c", &huge, &[[1, 1, 8, 8]], &p).is_err());
        let mut p = params_with("d.weight", vec![1, 1, 3, 3]);
        p.insert("d.bias".into(), Tensor::zeros(vec![1]));
        let op = Op::ConvTranspose(ConvTranspose {
            out_channels: 1,
            kernel: [3; 2],
            stride: [usize::MAX; 2],
            pads: [0; 4],
            output_padding: [0; 2],
            bias: true,
        });
        let err = infer_shape("d", &op, &[[1, 1, 8, 8]], &p)
            .unwrap_err()
            .to_string();
        assert!(err.contains("node d") && err.contains("overflow"), "{err}");
    }

    #[test]
    fn concat_adds_channels_and_checks_the_rest() {
        let p = Params::default();
        assert_eq!(
            infer_shape("cat", &Op::Concat, &[[1, 1, 4, 5], [1, 6, 4, 5]], &p).unwrap(),
            [1, 7, 4, 5]
        );
        assert!(infer_shape("cat", &Op::Concat, &[[1, 1, 4, 5], [1, 6, 4, 6]], &p).is_err());
    }
}
