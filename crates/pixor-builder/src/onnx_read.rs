//! Reading a model written by [`crate::onnx_write`] back into the graph IR.
//!
//! Only the op set and conventions the writer uses are understood; anything else is
//! an error naming the node and the attribute or input that does not fit.

use std::collections::HashMap;
use std::path::Path;

use pixor_config::DetectorConfig;
use prost::Message;
use tract_onnx::pb;

use crate::ir::{Conv, ConvTranspose, Graph, MaxPool, Node, Op, Shape};
use crate::params::Tensor;
use crate::BuildError;

struct Reader<'a> {
    path: &'a Path,
}

impl Reader<'_> {
    fn err(&self, reason: String) -> BuildError {
        BuildError::Onnx {
            path: self.path.display().to_string(),
            reason,
        }
    }

    fn attr<'n>(&self, node: &'n pb::NodeProto, name: &str) -> Option<&'n pb::AttributeProto> {
        node.attribute.iter().find(|a| a.name == name)
    }

    /// A 2-element INTS attribute (or 4 for `pads`), defaulting when absent.
    fn ints<const N: usize>(
        &self,
        node: &pb::NodeProto,
        name: &str,
        default: [usize; N],
    ) -> Result<[usize; N], BuildError> {
        let Some(a) = self.attr(node, name) else {
            return Ok(default);
        };
        let values: Vec<usize> = a
            .ints
            .iter()
            .map(|&v| usize::try_from(v))
            .collect::<Result<_, _>>()
            .map_err(|_| {
                self.err(format!(
                    "node {}: attribute {name} has a negative value {:?}",
                    node.name, a.ints
                ))
            })?;
        values.try_into().map_err(|v: Vec<usize>| {
            self.err(format!(
                "node {}: attribute {name} needs {N} values, has {}",
                node.name,
                v.len()
            ))
        })
    }

    /// As [`Self::ints`] for an attribute the op cannot do without.
    fn required_ints<const N: usize>(
        &self,
        node: &pb::NodeProto,
        name: &str,
    ) -> Result<[usize; N], BuildError> {
        if self.attr(node, name).is_none() {
            return Err(self.err(format!("node {}: attribute {name} is required", node.name)));
        }
        self.ints(node, name, [0; N])
    }

    fn float(&self, node: &pb::NodeProto, name: &str, default: f32) -> f32 {
        self.attr(node, name).map(|a| a.f).unwrap_or(default)
    }

    fn require_default(
        &self,
        node: &pb::NodeProto,
        name: &str,
        default: i64,
    ) -> Result<(), BuildError> {
        match self.attr(node, name) {
            Some(a) if a.i != default => Err(self.err(format!(
                "node {}: attribute {name} = {} is not supported",
                node.name, a.i
            ))),
            _ => Ok(()),
        }
    }

    fn op(&self, node: &pb::NodeProto, has_bias: bool) -> Result<Op, BuildError> {
        Ok(match node.op_type.as_str() {
            "Conv" | "ConvTranspose" => {
                self.require_default(node, "group", 1)?;
                if self.ints(node, "dilations", [1, 1])? != [1, 1] {
                    return Err(self.err(format!(
                        "node {}: attribute dilations must be [1, 1]",
                        node.name
                    )));
                }
                if self.attr(node, "output_shape").is_some()
                    || self.attr(node, "auto_pad").is_some()
                {
                    return Err(self.err(format!(
                        "node {}: output_shape/auto_pad are not supported; use pads",
                        node.name
                    )));
                }
                let kernel = self.ints(node, "kernel_shape", [0, 0])?;
                let stride = self.ints(node, "strides", [1, 1])?;
                let pads = self.ints(node, "pads", [0; 4])?;
                if node.op_type == "Conv" {
                    Op::Conv(Conv {
                        out_channels: 0,
                        kernel,
                        stride,
                        pads,
                        bias: has_bias,
                    })
                } else {
                    let output_padding = self.ints(node, "output_padding", [0, 0])?;
                    Op::ConvTranspose(ConvTranspose {
                        out_channels: 0,
                        kernel,
                        stride,
                        pads,
                        output_padding,
                        bias: has_bias,
                    })
                }
            }
            "MaxPool" => Op::MaxPool(MaxPool {
                kernel: self.required_ints(node, "kernel_shape")?,
                stride: self.ints(node, "strides", [1, 1])?,
                pads: self.ints(node, "pads", [0; 4])?,
            }),
            "BatchNormalization" => Op::BatchNorm {
                epsilon: self.float(node, "epsilon", 1e-5),
            },
            "Relu" => Op::Relu,
            "Sigmoid" => Op::Sigmoid,
            "Add" => Op::Add,
            "Concat" => {
                self.require_default(node, "axis", 1)?;
                Op::Concat
            }
            other => {
                return Err(self.err(format!(
                    "node {}: op {other} is not one the PIXOR builder writes",
                    node.name
                )))
            }
        })
    }
}

fn static_shape(vi: &pb::ValueInfoProto) -> Option<Shape> {
    let Some(pb::type_proto::Value::TensorType(t)) = vi.r#type.as_ref()?.value.as_ref() else {
        return None;
    };
    let dims: Vec<usize> = t
        .shape
        .as_ref()?
        .dim
        .iter()
        .map(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) => usize::try_from(v).ok(),
            _ => None,
        })
        .collect::<Option<_>>()?;
    dims.try_into().ok()
}

fn tensor_data(t: &pb::TensorProto) -> Option<Vec<f32>> {
    if t.data_type != pb::tensor_proto::DataType::Float as i32 {
        return None;
    }
    if !t.raw_data.is_empty() {
        if !t.raw_data.len().is_multiple_of(4) {
            return None;
        }
        return Some(
            t.raw_data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        );
    }
    Some(t.float_data.clone())
}

/// The `pixor.config` of a model, without building its graph; refuses
/// ([`BuildError::Onnx`]) a model without one, or one that does not parse or validate.
pub fn read_config(model: &pb::ModelProto, path: &Path) -> Result<DetectorConfig, BuildError> {
    DetectorConfig::from_metadata(
        model
            .metadata_props
            .iter()
            .map(|p| (p.key.as_str(), p.value.as_str())),
    )
    .map_err(|e| BuildError::Onnx {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// Decodes the bytes of an ONNX file; `path` only names it in errors. Refuses
/// ([`BuildError::Onnx`]) bytes that are not an ONNX model. Copies the whole model out
/// of `bytes`.
pub fn decode(bytes: &[u8], path: &Path) -> Result<pb::ModelProto, BuildError> {
    pb::ModelProto::decode(bytes).map_err(|e| BuildError::Onnx {
        path: path.display().to_string(),
        reason: format!("not an ONNX model: {e}"),
    })
}

/// Reads the graph and configuration of a PIXOR ONNX model.
///
/// Reads the whole file; refuses ([`BuildError::File`]) one that cannot be read, and
/// what [`decode`] and [`from_model_proto`] refuse.
pub fn read(path: &Path) -> Result<(Graph, DetectorConfig), BuildError> {
    let bytes = std::fs::read(path).map_err(|e| BuildError::file(path, e))?;
    from_model_proto(&decode(&bytes, path)?, path)
}

/// The graph and configuration of a decoded model; `path` only names it in errors.
///
/// Refuses ([`BuildError::Onnx`]) what [`read_config`] refuses; a model without a
/// graph; an input without a static 4-D shape; a node name used twice; an input no
/// earlier node produces; an op, attribute or attribute value the writer never writes;
/// parameter inputs the op does not take; an initializer that is not float32 or whose
/// dims do not match its values; a node whose shape inference fails; and an output no
/// node produces or that is declared with another shape than it computes.
/// Initializers no node reads are ignored. Copies every parameter it reads.
pub fn from_model_proto(
    model: &pb::ModelProto,
    path: &Path,
) -> Result<(Graph, DetectorConfig), BuildError> {
    let r = Reader { path };
    let config = read_config(model, path)?;
    let g = model
        .graph
        .as_ref()
        .ok_or_else(|| r.err("the model has no graph".into()))?;
    let initializers: HashMap<&str, &pb::TensorProto> =
        g.initializer.iter().map(|t| (t.name.as_str(), t)).collect();
    let mut graph = Graph::default();
    let mut producer: HashMap<String, usize> = HashMap::new();
    let mut names = std::collections::HashSet::new();
    for vi in g
        .input
        .iter()
        .filter(|vi| !initializers.contains_key(vi.name.as_str()))
    {
        let shape = static_shape(vi)
            .ok_or_else(|| r.err(format!("input {} has no static 4-D float shape", vi.name)))?;
        producer.insert(vi.name.clone(), graph.nodes.len());
        names.insert(vi.name.clone());
        graph.nodes.push(Node {
            name: vi.name.clone(),
            op: Op::Input,
            inputs: vec![],
            shape,
        });
    }
    for node in &g.node {
        let name = if node.name.is_empty() {
            node.output.first().cloned().unwrap_or_default()
        } else {
            node.name.clone()
        };
        // Parameters are stored under node names: two nodes of one name would mix them.
        if !names.insert(name.clone()) {
            return Err(r.err(format!("node name {name:?} is used twice")));
        }
        let (activations, param_inputs): (Vec<&String>, Vec<&String>) = node
            .input
            .iter()
            .filter(|i| !i.is_empty())
            .partition(|i| !initializers.contains_key(i.as_str()));
        let inputs = activations
            .iter()
            .map(|i| {
                producer.get(i.as_str()).copied().ok_or_else(|| {
                    r.err(format!(
                        "node {name}: input {i} is produced by no earlier node"
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut op = r.op(node, param_inputs.len() >= 2)?;
        let first_shape = inputs
            .first()
            .map(|&i| graph.nodes[i].shape)
            .unwrap_or_default();
        // Parameters are taken by position and stored under the IR's names.
        // The output width is the weight's dim 0 for Conv, dim 1 for ConvTranspose.
        let weight_dims = param_inputs
            .first()
            .and_then(|n| initializers.get(n.as_str()))
            .map(|w| w.dims.as_slice());
        match (&mut op, weight_dims) {
            (Op::Conv(c), Some(&[o, _, _, _])) => c.out_channels = o.max(0) as usize,
            (Op::ConvTranspose(c), Some(&[_, o, _, _])) => c.out_channels = o.max(0) as usize,
            _ => {}
        }
        let specs = op.param_specs(&first_shape);
        if specs.len() != param_inputs.len() {
            return Err(r.err(format!(
                "node {name}: {} parameter inputs, the op takes {}",
                param_inputs.len(),
                specs.len()
            )));
        }
        for ((suffix, _), init_name) in specs.iter().zip(&param_inputs) {
            let t = initializers[init_name.as_str()];
            let data = tensor_data(t).ok_or_else(|| {
                r.err(format!(
                    "node {name}: initializer {init_name} is not float32 data"
                ))
            })?;
            let shape: Vec<usize> = t.dims.iter().map(|&d| d.max(0) as usize).collect();
            let elements = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
            if elements != Some(data.len()) {
                return Err(r.err(format!(
                    "initializer {init_name}: dims {shape:?} but {} values",
                    data.len()
                )));
            }
            graph
                .params
                .insert(format!("{name}.{suffix}"), Tensor { shape, data });
        }
        let in_shapes: Vec<Shape> = inputs.iter().map(|&i| graph.nodes[i].shape).collect();
        // A model that does not fit together is a fault of the file: say which file.
        let shape =
            crate::ir::infer_shape(&name, &op, &in_shapes, &graph.params).map_err(|e| match e {
                BuildError::Shape { .. } => r.err(e.to_string()),
                other => other,
            })?;
        for out in &node.output {
            producer.insert(out.clone(), graph.nodes.len());
        }
        graph.nodes.push(Node {
            name,
            op,
            inputs,
            shape,
        });
    }
    for out in &g.output {
        let id = *producer
            .get(&out.name)
            .ok_or_else(|| r.err(format!("output {} is produced by no node", out.name)))?;
        if let Some(declared) = static_shape(out) {
            if declared != graph.nodes[id].shape {
                return Err(r.err(format!(
                    "output {} is declared {declared:?} but computes {:?}",
                    out.name, graph.nodes[id].shape
                )));
            }
        }
        graph.outputs.push((out.name.clone(), id));
    }
    Ok((graph, config))
}
