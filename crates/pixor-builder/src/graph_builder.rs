//! Building a [`Graph`] layer by layer, initializing each layer's parameters as it is added.

use crate::ir::{infer_shape, Conv, ConvTranspose, Graph, MaxPool, Node, NodeId, Op, Shape};
use crate::params::{kaiming_normal, Tensor};
use crate::BuildError;

/// PyTorch's BatchNorm2d default.
pub const BN_EPSILON: f32 = 1e-5;

/// The most parameter values a built network may hold: 2^28, 1 GiB as float32, over 100
/// times the paper's network. A profile is a file from anyone, and its widths and depths
/// multiply: without a cap, a valid profile could ask for any amount of memory.
pub const MAX_PARAMETER_VALUES: usize = 1 << 28;
/// The most nodes a built network may have (the paper's has 136): a cap on build time.
pub const MAX_NODES: usize = 1 << 16;

/// Builds a [`Graph`] node by node, each after its inputs: it creates and initializes
/// each node's parameters, infers its shape, and caps the network's size
/// ([`MAX_NODES`], [`MAX_PARAMETER_VALUES`]).
pub struct GraphBuilder {
    graph: Graph,
    seed: u64,
    /// Names taken so far, for the duplicate check (a linear search made deep profiles quadratic).
    names: std::collections::HashSet<String>,
    parameter_values: usize,
}

impl GraphBuilder {
    /// An empty builder; each parameter's initial values depend only on `seed` and the
    /// parameter's name.
    pub fn new(seed: u64) -> Self {
        GraphBuilder {
            graph: Graph::default(),
            seed,
            names: Default::default(),
            parameter_values: 0,
        }
    }

    /// The output shape of node `id`. Panics if `id` is not a node of this builder.
    pub fn shape(&self, id: NodeId) -> Shape {
        self.graph.nodes[id].shape
    }

    /// Adds a network input named `name` of shape `shape`. Unchecked, unlike
    /// [`Self::add`]: neither the name nor the node count is tested, as inputs come first.
    pub fn input(&mut self, name: &str, shape: Shape) -> NodeId {
        self.names.insert(name.into());
        self.graph.nodes.push(Node {
            name: name.into(),
            op: Op::Input,
            inputs: vec![],
            shape,
        });
        self.graph.nodes.len() - 1
    }

    /// Adds a node, creating and initializing its parameters: convolution weights
    /// Kaiming-normal, biases zero, BatchNorm the identity (weight 1, bias 0, mean 0,
    /// var 1). Architectures may adjust a layer's start afterwards (the residual
    /// branches' last BN starts at zero, the score head at the focal-loss prior).
    ///
    /// Refuses ([`BuildError::Shape`], naming the node) a name already taken, a node
    /// past [`MAX_NODES`], parameters that take the network past
    /// [`MAX_PARAMETER_VALUES`], and what [`infer_shape`] refuses. A refused node's
    /// parameters may already be in the graph: a builder that refused is to be dropped.
    /// Panics if an input id is not a node of this builder.
    pub fn add(&mut self, name: &str, op: Op, inputs: &[NodeId]) -> Result<NodeId, BuildError> {
        let refuse = |detail: String| BuildError::Shape {
            node: name.into(),
            op: op.onnx_type(),
            detail,
        };
        if self.names.contains(name) {
            return Err(refuse("duplicate node name".into()));
        }
        if self.graph.nodes.len() >= MAX_NODES {
            return Err(refuse(format!(
                "the network would have more than {MAX_NODES} nodes (the limit of a built network)"
            )));
        }
        let shapes: Vec<Shape> = inputs.iter().map(|&i| self.graph.nodes[i].shape).collect();
        if let Some(first) = shapes.first() {
            for (suffix, shape) in op.param_specs(first) {
                let pname = format!("{name}.{suffix}");
                let values = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
                match values.and_then(|v| v.checked_add(self.parameter_values)) {
                    Some(total) if total <= MAX_PARAMETER_VALUES => self.parameter_values = total,
                    _ => {
                        return Err(refuse(format!(
                            "parameter {pname} {shape:?} takes the network past {MAX_PARAMETER_VALUES} parameter values (1 GiB as float32, the limit of a built network)"
                        )))
                    }
                }
                let tensor = match (suffix, &op) {
                    ("weight", Op::Conv(_) | Op::ConvTranspose(_)) => {
                        kaiming_normal(shape, self.seed, &pname)
                    }
                    ("weight" | "running_var", Op::BatchNorm { .. }) => Tensor::filled(shape, 1.0),
                    _ => Tensor::zeros(shape),
                };
                self.graph.params.insert(pname, tensor);
            }
        }
        let shape = infer_shape(name, &op, &shapes, &self.graph.params)?;
        self.names.insert(name.into());
        self.graph.nodes.push(Node {
            name: name.into(),
            op,
            inputs: inputs.to_vec(),
            shape,
        });
        Ok(self.graph.nodes.len() - 1)
    }

    /// A square convolution with symmetric padding `pad`; refuses as [`Self::add`].
    // The arguments are the ones a Conv2d reads as; a struct would only rename them.
    #[allow(clippy::too_many_arguments)]
    pub fn conv(
        &mut self,
        name: &str,
        x: NodeId,
        out: usize,
        kernel: usize,
        stride: usize,
        pad: usize,
        bias: bool,
    ) -> Result<NodeId, BuildError> {
        let op = Op::Conv(Conv {
            out_channels: out,
            kernel: [kernel; 2],
            stride: [stride; 2],
            pads: [pad; 4],
            bias,
        });
        self.add(name, op, &[x])
    }

    /// A BatchNorm with PyTorch's epsilon ([`BN_EPSILON`]); refuses as [`Self::add`].
    pub fn batch_norm(&mut self, name: &str, x: NodeId) -> Result<NodeId, BuildError> {
        self.add(
            name,
            Op::BatchNorm {
                epsilon: BN_EPSILON,
            },
            &[x],
        )
    }

    /// A ReLU; refuses as [`Self::add`].
    pub fn relu(&mut self, name: &str, x: NodeId) -> Result<NodeId, BuildError> {
        self.add(name, Op::Relu, &[x])
    }

    /// The element-wise sum `a + b` ([`Op::Add`]); refuses as [`Self::add`], operands of
    /// different shapes included.
    pub fn sum(&mut self, name: &str, a: NodeId, b: NodeId) -> Result<NodeId, BuildError> {
        self.add(name, Op::Add, &[a, b])
    }

    /// A 2×2 stride-2 max pool; an odd side is padded at its end so that no input row
    /// is lost (what PyTorch calls `ceil_mode`, written with explicit pads). Refuses as
    /// [`Self::add`].
    pub fn max_pool2(&mut self, name: &str, x: NodeId) -> Result<NodeId, BuildError> {
        let s = self.shape(x);
        let pads = [0, 0, s[2] % 2, s[3] % 2];
        self.add(
            name,
            Op::MaxPool(MaxPool {
                kernel: [2, 2],
                stride: [2, 2],
                pads,
            }),
            &[x],
        )
    }

    /// A square transposed convolution whose output is exactly `target` (H, W).
    ///
    /// Padding is chosen as PyTorch's `padding = kernel / 2` with `output_padding`
    /// where that reaches the target; otherwise the end padding is adjusted (ONNX
    /// allows asymmetric pads). Pads and output_padding are always written explicitly.
    ///
    /// Refuses ([`BuildError::Shape`]) a target that no such padding reaches, and what
    /// [`Self::add`] refuses.
    pub fn conv_transpose_to(
        &mut self,
        name: &str,
        x: NodeId,
        out: usize,
        kernel: usize,
        stride: usize,
        target: [usize; 2],
    ) -> Result<NodeId, BuildError> {
        let input = self.shape(x);
        let begin = kernel / 2;
        let mut pads = [begin, begin, begin, begin];
        let mut output_padding = [0; 2];
        for axis in 0..2 {
            let full = (input[2 + axis].max(1) - 1) * stride + kernel;
            // target = full - begin - end + output_padding, with 0 <= output_padding < stride.
            let excess = full as i64 - (begin + target[axis]) as i64; // = end - output_padding
            let (begin_i, stride_i) = (begin as i64, stride as i64);
            let (end, op) = if (0..stride_i).contains(&(begin_i - excess)) {
                (begin_i, begin_i - excess)
            } else if excess >= 0 {
                (excess, 0)
            } else if -excess < stride_i {
                (0, -excess)
            } else {
                return Err(BuildError::Shape {
                    node: name.into(),
                    op: "ConvTranspose",
                    detail: format!("cannot upsample {input:?} to {target:?} with kernel {kernel} stride {stride}"),
                });
            };
            let (end, op) = (end as usize, op as usize);
            pads[2 + axis] = end;
            output_padding[axis] = op;
        }
        let op = Op::ConvTranspose(ConvTranspose {
            out_channels: out,
            kernel: [kernel; 2],
            stride: [stride; 2],
            pads,
            output_padding,
            bias: true,
        });
        let id = self.add(name, op, &[x])?;
        let got = self.shape(id);
        if [got[2], got[3]] != target {
            return Err(BuildError::Shape {
                node: name.into(),
                op: "ConvTranspose",
                detail: format!("reached {got:?}, wanted {target:?}"),
            });
        }
        Ok(id)
    }

    /// Declares node `node` the network output `name`. Unchecked: `node` must be a node
    /// of this builder and not yet an output, and `name` no other tensor's name, or the
    /// ONNX model written from the graph is invalid.
    pub fn output(&mut self, name: &str, node: NodeId) {
        self.graph.outputs.push((name.into(), node));
    }

    /// The graph built so far.
    pub fn finish(self) -> Graph {
        self.graph
    }

    /// The parameters created so far, for architectures to adjust a layer's start (see
    /// [`Self::add`]).
    pub fn params_mut(&mut self) -> &mut crate::params::Params {
        &mut self.graph.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv_transpose_solver_prefers_pytorch_padding() {
        let mut b = GraphBuilder::new(0);
        let x = b.input("x", [1, 128, 100, 88]);
        let d = b.conv_transpose_to("d", x, 96, 3, 2, [200, 175]).unwrap();
        let Op::ConvTranspose(c) = &b.graph.nodes[d].op else {
            unreachable!()
        };
        assert_eq!((c.pads, c.output_padding), ([1, 1, 1, 1], [1, 0]));
        // 63 -> 125 and 62 -> 125 both reachable; the second needs asymmetric pads.
        let y = b.input("y", [1, 8, 25, 62]);
        let e = b.conv_transpose_to("e", y, 4, 3, 2, [50, 125]).unwrap();
        assert_eq!(b.shape(e), [1, 4, 50, 125]);
        assert!(b.conv_transpose_to("f", y, 4, 3, 2, [50, 200]).is_err());
    }

    #[test]
    fn odd_pooling_pads_the_end() {
        let mut b = GraphBuilder::new(0);
        let x = b.input("x", [1, 8, 50, 125]);
        let p = b.max_pool2("p", x).unwrap();
        assert_eq!(b.shape(p), [1, 8, 25, 63]);
    }
}
