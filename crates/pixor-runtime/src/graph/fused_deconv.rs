//! The FPN's upsampling (`ConvTranspose` 3×3, stride 2, padding 1) run by the runtime's own kernel.
//!
//! tract lowers a transposed convolution to a matrix product into a column buffer and a
//! single-threaded scatter (`DeconvSum`); [`crate::kernels::direct_deconv`] computes each output
//! pixel from the taps its parity takes, in parallel. At load time [`find`] reads those
//! nodes in the exported graph and [`splice`] replaces them in tract's typed model, as
//! [`crate::graph::fused_conv`] does for the convolution units; the ONNX file is untouched and
//! `pixor verify` checks the result against onnxruntime running the whole graph.

use std::sync::Arc;

use tract_onnx::pb;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;

use crate::error::ModelErrorKind;
use crate::graph::fused_conv::on_tract_threads;
use crate::graph::onnx::{attr, float_tensor, ints};
use crate::kernels::direct_deconv::DirectDeconv;
use crate::options::Kernels;

/// One `ConvTranspose` of the graph the kernel takes.
#[derive(Debug, Clone)]
pub(crate) struct DeconvUnit {
    pub input: String,
    pub output: String,
    pub op: FusedDeconv,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FusedDeconv {
    name: String,
    kernel: Arc<DirectDeconv>,
}

/// Every 3×3 stride-2 `ConvTranspose` with padding 1 (and output padding 0 or 1), one
/// group, no dilation and constant weights, its kernel packed for the kernel path `isa`.
pub(crate) fn find(proto: &pb::ModelProto, isa: Kernels) -> Vec<DeconvUnit> {
    let Some(graph) = proto.graph.as_ref() else {
        return Vec::new();
    };
    graph
        .node
        .iter()
        .filter_map(|node| unit(graph, node, isa))
        .collect()
}

fn unit(graph: &pb::GraphProto, node: &pb::NodeProto, isa: Kernels) -> Option<DeconvUnit> {
    let all = |name: &str, v: i64| ints(node, name).is_none_or(|x| x.iter().all(|&d| d == v));
    let plain = node.op_type == "ConvTranspose"
        && ints(node, "kernel_shape").as_deref() == Some(&[3, 3][..])
        && ints(node, "pads").as_deref() == Some(&[1, 1, 1, 1][..])
        && ints(node, "strides").as_deref() == Some(&[2, 2][..])
        && all("dilations", 1)
        && attr(node, "group").is_none_or(|g| g.i == 1)
        && attr(node, "output_shape").is_none()
        && attr(node, "auto_pad").is_none_or(|a| a.s.is_empty() || a.s == b"NOTSET");
    if !plain {
        return None;
    }
    let output_padding = match ints(node, "output_padding").as_deref() {
        None => [0, 0],
        Some(&[rows, columns]) if (0..=1).contains(&rows) && (0..=1).contains(&columns) => {
            [rows as usize, columns as usize]
        }
        Some(_) => return None,
    };
    let (dims, weights) = float_tensor(graph, node.input.get(1)?)?;
    let [in_channels, out_channels, 3, 3] = dims[..] else {
        return None;
    };
    let (in_channels, out_channels) = (
        usize::try_from(in_channels).ok()?,
        usize::try_from(out_channels).ok()?,
    );
    let bias = match node.input.get(2).filter(|b| !b.is_empty()) {
        Some(name) => {
            float_tensor(graph, name)
                .filter(|(d, _)| d[..] == [out_channels as i64])?
                .1
        }
        None => vec![0.0; out_channels],
    };
    let kernel = DirectDeconv::new(
        in_channels,
        out_channels,
        &weights,
        &bias,
        output_padding,
        isa,
    )?;
    let op = FusedDeconv {
        name: node.name.clone(),
        kernel: Arc::new(kernel),
    };
    Some(DeconvUnit {
        input: node.input.first()?.clone(),
        output: node.output.first()?.clone(),
        op,
    })
}

/// Replaces each unit whose tensors the typed model holds with one [`FusedDeconv`] node;
/// returns how many it replaced.
pub(crate) fn splice(
    model: &mut TypedModel,
    units: &[DeconvUnit],
) -> Result<usize, ModelErrorKind> {
    let mut replaced = 0;
    for unit in units {
        let spliced = splice_one(model, unit).map_err(|e| ModelErrorKind::Tract {
            node: Some(unit.op.name.clone()),
            message: format!(
                "replacing the transposed convolution {}: {e:#}",
                unit.op.name
            ),
        })?;
        replaced += usize::from(spliced);
    }
    Ok(replaced)
}

fn splice_one(model: &mut TypedModel, unit: &DeconvUnit) -> TractResult<bool> {
    let (Some(input), Some(output)) = (
        model.find_outlet_label(&unit.input),
        model.find_outlet_label(&unit.output),
    ) else {
        return Ok(false);
    };
    let mut patch = TypedModelPatch::default();
    let tapped = patch.tap_model(model, input)?;
    let wired = patch.wire_node(
        format!("{}.fused", unit.op.name),
        unit.op.clone(),
        &[tapped],
    )?;
    crate::graph::fused_conv::shunt_if_same(model, patch, wired[0], output)
}

impl Op for FusedDeconv {
    fn name(&self) -> StaticName {
        "FusedDeconv".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        let k = &self.kernel;
        Ok(vec![format!(
            "{}→{} 3×3 stride 2 transposed, {} direct",
            k.in_channels(),
            k.out_channels(),
            k.isa()
        )])
    }

    op_as_typed_op!();
}

impl TypedOp for FusedDeconv {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = inputs[0]
            .shape
            .as_concrete()
            .with_context(|| format!("{}: the input shape is not concrete", self.name))?;
        let channels = self.kernel.in_channels();
        ensure!(
            shape.len() == 4 && shape[0] == 1 && shape[1] == channels,
            "{}: input {shape:?}, expected [1, {channels}, H, W]",
            self.name
        );
        let (rows, columns) = self.kernel.output_grid((shape[2], shape[3]));
        Ok(tvec!(f32::fact([
            1,
            self.kernel.out_channels(),
            rows,
            columns
        ])))
    }
}

impl EvalOp for FusedDeconv {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let x_view = inputs[0].try_as_plain_ram()?;
        let x = x_view.as_slice::<f32>()?;
        let input = (inputs[0].shape()[2], inputs[0].shape()[3]);
        let (rows, columns) = self.kernel.output_grid(input);
        ensure!(
            x.len() == self.kernel.in_channels() * input.0 * input.1,
            "{}: input of {} floats for {input:?}",
            self.name,
            x.len()
        );
        // SAFETY: every element is written before the tensor is read: the kernel's tiles
        // cover every output pixel of every channel.
        let mut out = unsafe {
            Tensor::uninitialized::<f32>(&[1, self.kernel.out_channels(), rows, columns])?
        };
        let mut y_view = out.try_as_plain_ram_mut()?;
        let y = y_view.as_slice_mut::<f32>()?;
        on_tract_threads(|threads| self.kernel.run(input, x, y, threads));
        Ok(tvec!(out.into_tvalue()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn golden() -> pb::ModelProto {
        let path = pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx");
        let bytes = std::fs::read(path).unwrap();
        tract_onnx::onnx()
            .proto_model_for_read(&mut &*bytes)
            .unwrap()
    }

    #[test]
    fn the_golden_models_two_upsamplings_are_taken_and_spliced_on_every_path() {
        let proto = golden();
        let config = crate::graph::model::read_config(&proto).unwrap();
        for isa in crate::kernels::paths_under_test("transposed convolutions spliced") {
            let units = find(&proto, isa);
            let names: Vec<&str> = units.iter().map(|u| u.op.name.as_str()).collect();
            assert_eq!(names, ["backbone.deconv1", "backbone.deconv2"], "{isa}");
            // Both replaced in tract's model (a splice that silently fell back to tract,
            // say after tract renamed its outlets, would leave the numerical tests passing).
            let replaced = crate::graph::plan::Replacements {
                convs: Vec::new(),
                deconvs: units,
            };
            let (_, spliced) =
                crate::graph::plan::tract_plan(&proto, &config, None, &replaced).unwrap();
            assert_eq!(spliced.deconvs, 2, "{isa}");
        }
    }

    #[test]
    fn other_transposed_convolutions_are_left_to_tract() {
        let proto = golden();
        let graph = proto.graph.as_ref().unwrap();
        let deconv = graph
            .node
            .iter()
            .find(|n| n.op_type == "ConvTranspose")
            .unwrap();
        assert!(
            unit(graph, deconv, Kernels::Portable).is_some(),
            "the unchanged node is taken"
        );
        let with = |name: &str, ints: Vec<i64>| {
            let mut node = deconv.clone();
            node.attribute.retain(|a| a.name != name);
            node.attribute.push(pb::AttributeProto {
                name: name.into(),
                ints,
                r#type: pb::attribute_proto::AttributeType::Ints as i32,
                ..Default::default()
            });
            node
        };
        for (name, value) in [
            ("strides", vec![1, 1]),
            ("pads", vec![0, 0, 0, 0]),
            ("output_padding", vec![2, 0]),
            ("dilations", vec![2, 2]),
            ("output_shape", vec![10, 10]),
        ] {
            assert!(
                unit(graph, &with(name, value.clone()), Kernels::Portable).is_none(),
                "{name} {value:?} is taken"
            );
        }
        let mut grouped = deconv.clone();
        grouped.attribute.retain(|a| a.name != "group");
        grouped.attribute.push(pb::AttributeProto {
            name: "group".into(),
            i: 2,
            r#type: pb::attribute_proto::AttributeType::Int as i32,
            ..Default::default()
        });
        assert!(
            unit(graph, &grouped, Kernels::Portable).is_none(),
            "group 2 is taken"
        );
        let mut same = deconv.clone();
        same.attribute.push(pb::AttributeProto {
            name: "auto_pad".into(),
            s: b"SAME_UPPER".to_vec(),
            r#type: pb::attribute_proto::AttributeType::String as i32,
            ..Default::default()
        });
        assert!(
            unit(graph, &same, Kernels::Portable).is_none(),
            "auto_pad SAME_UPPER is taken"
        );
        let mut computed_weights = deconv.clone();
        computed_weights.input[1] = "not_an_initializer".into();
        assert!(
            unit(graph, &computed_weights, Kernels::Portable).is_none(),
            "weights that are not an initializer are taken"
        );
    }
}
