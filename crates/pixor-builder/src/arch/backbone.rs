//! Backbones: the paper's residual network and the "vgg16-half" of its TOR4D setting.

use crate::graph_builder::GraphBuilder;
use crate::ir::NodeId;
use crate::profile::Backbone;
use crate::BuildError;

/// Builds the backbone on `x`; returns its last three feature maps (strides 4, 8, 16).
pub fn build(b: &mut GraphBuilder, spec: &Backbone, x: NodeId) -> Result<[NodeId; 3], BuildError> {
    match spec {
        Backbone::Resnet {
            stem_channels,
            units,
            middle_channels,
            expansion,
        } => resnet(b, x, stem_channels, *units, *middle_channels, *expansion),
        Backbone::Vgg { stages } => vgg(b, x, stages),
    }
}

/// conv → BN → ReLU, the unit both backbones are made of.
fn conv_bn_relu(
    b: &mut GraphBuilder,
    prefix: &str,
    i: usize,
    x: NodeId,
    out: usize,
    kernel: usize,
    stride: usize,
) -> Result<NodeId, BuildError> {
    let c = b.conv(
        &format!("{prefix}conv{i}"),
        x,
        out,
        kernel,
        stride,
        kernel / 2,
        false,
    )?;
    let n = b.batch_norm(&format!("{prefix}bn{i}"), c)?;
    b.relu(&format!("{prefix}relu{i}"), n)
}

/// The paper's backbone, named as philip-huang/PIXOR names its modules.
fn resnet(
    b: &mut GraphBuilder,
    x: NodeId,
    stem: &[usize],
    units: [usize; 4],
    middle: [usize; 4],
    expansion: usize,
) -> Result<[NodeId; 3], BuildError> {
    let mut h = x;
    for (i, &c) in stem.iter().enumerate() {
        h = conv_bn_relu(b, "backbone.", i + 1, h, c, 3, 1)?;
    }
    let mut features = Vec::new();
    for (stage, (&n, &mid)) in units.iter().zip(&middle).enumerate() {
        for unit in 0..n {
            let stride = if unit == 0 { 2 } else { 1 };
            h = bottleneck(
                b,
                &format!("backbone.block{}.{unit}.", stage + 2),
                h,
                mid,
                expansion,
                stride,
            )?;
        }
        features.push(h);
    }
    Ok([features[1], features[2], features[3]])
}

/// A bottleneck residual unit (1×1, 3×3 with the stride, 1×1 with expansion); the
/// unit that changes stride or width gets a 1×1 projection shortcut with BN.
fn bottleneck(
    b: &mut GraphBuilder,
    prefix: &str,
    x: NodeId,
    mid: usize,
    expansion: usize,
    stride: usize,
) -> Result<NodeId, BuildError> {
    let out = mid * expansion;
    let h = conv_bn_relu(b, prefix, 1, x, mid, 1, 1)?;
    let h = conv_bn_relu(b, prefix, 2, h, mid, 3, stride)?;
    let h = b.conv(&format!("{prefix}conv3"), h, out, 1, 1, 0, false)?;
    let h = b.batch_norm(&format!("{prefix}bn3"), h)?;
    // Zero-init-residual (Goyal et al. 2017): the branch starts silent, so an untrained
    // network's activations stay bounded instead of doubling at every unit.
    if let Some(gamma) = b.params_mut().get_mut(&format!("{prefix}bn3.weight")) {
        gamma.data.fill(0.0);
    }
    let shortcut = if stride != 1 || b.shape(x)[1] != out {
        let s = b.conv(
            &format!("{prefix}downsample.0"),
            x,
            out,
            1,
            stride,
            0,
            false,
        )?;
        b.batch_norm(&format!("{prefix}downsample.1"), s)?
    } else {
        x
    };
    let sum = b.sum(&format!("{prefix}add"), h, shortcut)?;
    b.relu(&format!("{prefix}relu"), sum)
}

/// VGG-style stages of 3×3 conv → BN → ReLU with a 2×2 max pool before every stage
/// but the first.
fn vgg(b: &mut GraphBuilder, x: NodeId, stages: &[Vec<usize>]) -> Result<[NodeId; 3], BuildError> {
    let mut h = x;
    let mut features = Vec::new();
    for (s, convs) in stages.iter().enumerate() {
        let stage = s + 1;
        if s > 0 {
            h = b.max_pool2(&format!("backbone.pool{s}"), h)?;
        }
        for (i, &c) in convs.iter().enumerate() {
            h = conv_bn_relu(b, &format!("backbone.stage{stage}."), i + 1, h, c, 3, 1)?;
        }
        features.push(h);
    }
    let n = features.len();
    Ok([features[n - 3], features[n - 2], features[n - 1]])
}
