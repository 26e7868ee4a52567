//! A small writer of ONNX nodes and initializers for the stages: every name it makes
//! carries the stage's prefix, every initializer it adds says its type.

use tract_onnx::pb;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::tensor_proto::DataType;

/// An attribute of a node.
pub(crate) enum Attr {
    Int(&'static str, i64),
    Ints(&'static str, Vec<i64>),
    /// A one-element tensor, as `ConstantOfShape`'s `value`.
    Tensor(&'static str, Box<pb::TensorProto>),
}

impl Attr {
    fn proto(self) -> pb::AttributeProto {
        match self {
            Attr::Int(name, i) => pb::AttributeProto {
                name: name.into(),
                r#type: AttributeType::Int as i32,
                i,
                ..Default::default()
            },
            Attr::Ints(name, ints) => pb::AttributeProto {
                name: name.into(),
                r#type: AttributeType::Ints as i32,
                ints,
                ..Default::default()
            },
            Attr::Tensor(name, t) => pb::AttributeProto {
                name: name.into(),
                r#type: AttributeType::Tensor as i32,
                t: Some(*t),
                ..Default::default()
            },
        }
    }
}

/// A string attribute (ScatterND's `reduction`).
pub(crate) fn string_attr(name: &str, value: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: AttributeType::String as i32,
        s: value.as_bytes().to_vec(),
        ..Default::default()
    }
}

/// A tensor of `dims` holding `values` little-endian, of ONNX type `data_type`.
fn tensor(name: String, dims: &[i64], data_type: DataType, raw_data: Vec<u8>) -> pb::TensorProto {
    pb::TensorProto {
        name,
        dims: dims.to_vec(),
        data_type: data_type as i32,
        raw_data,
        ..Default::default()
    }
}

/// A one-element tensor of type `data_type`: the fill value of `ConstantOfShape`.
pub(crate) fn fill_value(data_type: DataType, value: f64) -> pb::TensorProto {
    let raw = match data_type {
        DataType::Double => value.to_le_bytes().to_vec(),
        DataType::Float => (value as f32).to_le_bytes().to_vec(),
        _ => (value as i64).to_le_bytes().to_vec(),
    };
    tensor(String::new(), &[1], data_type, raw)
}

/// The nodes and initializers of one stage, in the order they are added (which is a
/// topological order: a node only reads tensors that exist when it is added).
pub(crate) struct StageWriter {
    prefix: &'static str,
    pub(crate) nodes: Vec<pb::NodeProto>,
    pub(crate) initializers: Vec<pb::TensorProto>,
    count: usize,
}

impl StageWriter {
    pub(crate) fn new(prefix: &'static str) -> Self {
        StageWriter {
            prefix,
            nodes: Vec::new(),
            initializers: Vec::new(),
            count: 0,
        }
    }

    fn fresh(&mut self, what: &str) -> String {
        self.count += 1;
        format!("{}{what}_{}", self.prefix, self.count)
    }

    /// Node `op` reading `inputs`, with one output named after the op and numbered;
    /// returns the output's name (the node's too).
    pub(crate) fn op(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>) -> String {
        let out = self.fresh(&op.to_ascii_lowercase());
        self.op_into(op, inputs, attrs, &[&out], &out.clone());
        out
    }

    /// Node `op` writing the named `outputs`; the node itself is called `node`.
    pub(crate) fn op_into(
        &mut self,
        op: &str,
        inputs: &[&str],
        attrs: Vec<Attr>,
        outputs: &[&str],
        node: &str,
    ) {
        self.op_with(
            op,
            inputs,
            attrs.into_iter().map(Attr::proto).collect(),
            outputs,
            node,
        )
    }

    /// As [`Self::op_into`] with attributes already in protobuf form.
    pub(crate) fn op_with(
        &mut self,
        op: &str,
        inputs: &[&str],
        attribute: Vec<pb::AttributeProto>,
        outputs: &[&str],
        node: &str,
    ) {
        let name = if node.starts_with(self.prefix) {
            node.to_string()
        } else {
            format!("{}{node}", self.prefix)
        };
        self.nodes.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            name,
            op_type: op.into(),
            attribute,
            ..Default::default()
        });
    }

    /// A float32 initializer of shape `dims`.
    pub(crate) fn f32s(&mut self, what: &str, dims: &[i64], values: &[f32]) -> String {
        let name = self.fresh(what);
        let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers
            .push(tensor(name.clone(), dims, DataType::Float, raw));
        name
    }

    /// A float64 initializer of shape `dims`.
    pub(crate) fn f64s(&mut self, what: &str, dims: &[i64], values: &[f64]) -> String {
        let name = self.fresh(what);
        let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers
            .push(tensor(name.clone(), dims, DataType::Double, raw));
        name
    }

    /// An int64 initializer of shape `dims`.
    pub(crate) fn i64s(&mut self, what: &str, dims: &[i64], values: &[i64]) -> String {
        let name = self.fresh(what);
        let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers
            .push(tensor(name.clone(), dims, DataType::Int64, raw));
        name
    }

    /// A float32 scalar initializer.
    pub(crate) fn f32_scalar(&mut self, what: &str, value: f32) -> String {
        self.f32s(what, &[], &[value])
    }

    /// An int64 scalar initializer.
    pub(crate) fn i64_scalar(&mut self, what: &str, value: i64) -> String {
        self.i64s(what, &[], &[value])
    }

    /// `Cast` to `to`.
    pub(crate) fn cast(&mut self, input: &str, to: DataType) -> String {
        self.op("Cast", &[input], vec![Attr::Int("to", to as i64)])
    }

    /// `Gather` along `axis`.
    pub(crate) fn gather(&mut self, data: &str, indices: &str, axis: i64) -> String {
        self.op("Gather", &[data, indices], vec![Attr::Int("axis", axis)])
    }

    /// Column `index` of a 2-D tensor along `axis`, as a 1-D tensor.
    pub(crate) fn pick(&mut self, data: &str, index: i64, axis: i64) -> String {
        let i = self.i64_scalar("index", index);
        self.gather(data, &i, axis)
    }

    /// The 1-D int64 indices where the 1-D boolean `mask` is true.
    pub(crate) fn indices_where(&mut self, mask: &str) -> String {
        let nonzero = self.op("NonZero", &[mask], vec![]);
        let axis0 = self.i64s("axes", &[1], &[0]);
        self.op("Squeeze", &[&nonzero, &axis0], vec![])
    }

    /// A tensor of shape `shape` (a 1-D int64 tensor's name) filled with `value`.
    pub(crate) fn filled(&mut self, shape: &str, data_type: DataType, value: f64) -> String {
        self.op(
            "ConstantOfShape",
            &[shape],
            vec![Attr::Tensor(
                "value",
                Box::new(fill_value(data_type, value)),
            )],
        )
    }

    /// `ScatterND` with `reduction = "add"` (opset 16).
    pub(crate) fn scatter_add(&mut self, data: &str, indices: &str, updates: &str) -> String {
        self.scatter_with(data, indices, updates, "add")
    }

    /// `ScatterND` with the given `reduction` (`none`: every index written once).
    pub(crate) fn scatter_with(
        &mut self,
        data: &str,
        indices: &str,
        updates: &str,
        reduction: &str,
    ) -> String {
        let out = self.fresh("scatternd");
        self.op_with(
            "ScatterND",
            &[data, indices, updates],
            vec![string_attr("reduction", reduction)],
            &[&out],
            &out.clone(),
        );
        out
    }
}
