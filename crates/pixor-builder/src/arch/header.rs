//! The detection header: convs shared by, or separate for, the score and geometry heads.

use crate::graph_builder::GraphBuilder;
use crate::ir::{NodeId, Op};
use crate::profile::Header;
use crate::BuildError;

/// Focal-loss prior (Lin et al. 2017, which PIXOR follows): the score head starts at
/// probability 0.01 everywhere, so the untrained net reports almost nothing.
const CLS_PRIOR_PROBABILITY: f32 = 0.01;

/// Returns (cls probabilities, reg) nodes.
pub fn build(
    b: &mut GraphBuilder,
    spec: &Header,
    x: NodeId,
) -> Result<(NodeId, NodeId), BuildError> {
    let (shared, per_head) = spec.variant.conv_counts();
    let mut h = x;
    for i in 1..=shared {
        h = conv_bn(b, "header.", i, h, spec.channels, spec.relu)?;
    }
    let mut branch = |head: &str| -> Result<NodeId, BuildError> {
        let mut t = h;
        for i in shared + 1..=shared + per_head {
            t = conv_bn(
                b,
                &format!("header.{head}."),
                i,
                t,
                spec.branch_channels,
                spec.relu,
            )?;
        }
        Ok(t)
    };
    let (cls_in, reg_in) = (branch("cls")?, branch("reg")?);
    let logits = b.conv("header.clshead", cls_in, 1, 3, 1, 1, true)?;
    let prior_logit = -((1.0 - CLS_PRIOR_PROBABILITY) / CLS_PRIOR_PROBABILITY).ln();
    if let Some(bias) = b.params_mut().get_mut("header.clshead.bias") {
        bias.data.fill(prior_logit);
    }
    let cls = b.add("header.sigmoid", Op::Sigmoid, &[logits])?;
    let reg = b.conv(
        "header.reghead",
        reg_in,
        pixor_config::REG_CHANNELS,
        3,
        1,
        1,
        true,
    )?;
    Ok((cls, reg))
}

/// 3×3 conv (no bias: BN follows) → BN, then ReLU when the profile asks for it.
fn conv_bn(
    b: &mut GraphBuilder,
    prefix: &str,
    i: usize,
    x: NodeId,
    out: usize,
    relu: bool,
) -> Result<NodeId, BuildError> {
    let c = b.conv(&format!("{prefix}conv{i}"), x, out, 3, 1, 1, false)?;
    let n = b.batch_norm(&format!("{prefix}bn{i}"), c)?;
    if relu {
        b.relu(&format!("{prefix}relu{i}"), n)
    } else {
        Ok(n)
    }
}
