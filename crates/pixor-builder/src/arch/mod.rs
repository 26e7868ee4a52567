//! The PIXOR network, assembled from a [`Profile`]: backbone, top-down path, header.

mod backbone;
mod header;

use crate::graph_builder::GraphBuilder;
use crate::ir::Graph;
use crate::profile::{Profile, OUTPUT_STRIDE};
use crate::BuildError;

/// Name of the network input.
pub const INPUT: &str = "bev";
/// Name of the score output: one channel of probabilities per output cell.
pub const OUTPUT_CLS: &str = "cls";
/// Name of the geometry output: the [`pixor_config::REG_CHANNELS`] regression targets,
/// normalized by the configuration's target statistics.
pub const OUTPUT_REG: &str = "reg";

/// Builds the network of `profile` with weights initialized from `seed`.
///
/// Refuses ([`BuildError::Shape`]) layers that do not fit together, a network past the
/// builder's caps, and a score output that is not the input at [`OUTPUT_STRIDE`].
/// Allocates and initializes every parameter.
pub fn build(profile: &Profile, seed: u64) -> Result<Graph, BuildError> {
    let config = profile.detector_config();
    let mut b = GraphBuilder::new(seed);
    let x = b.input(INPUT, config.input_shape);
    let [c3, c4, c5] = backbone::build(&mut b, &profile.backbone, x)?;
    let features = top_down(&mut b, profile.top_down.lateral_channels, [c3, c4, c5])?;
    let (cls, reg) = header::build(&mut b, &profile.header, features)?;
    b.output(OUTPUT_CLS, cls);
    b.output(OUTPUT_REG, reg);

    let got = b.shape(cls);
    let expected = [
        config.input_shape[2] / OUTPUT_STRIDE,
        config.input_shape[3] / OUTPUT_STRIDE,
    ];
    if [got[2], got[3]] != expected {
        return Err(BuildError::Shape {
            node: OUTPUT_CLS.into(),
            op: "Sigmoid",
            detail: format!(
                "output {got:?} is not the input {:?} at stride {OUTPUT_STRIDE}",
                config.input_shape
            ),
        });
    }
    Ok(b.finish())
}

/// The FPN-like path of the paper: lateral 1×1 convs, transposed-conv upsampling and
/// additions, from the deepest feature map down to the stride-4 one.
fn top_down(
    b: &mut GraphBuilder,
    lateral: [usize; 3],
    [c3, c4, c5]: [usize; 3],
) -> Result<usize, BuildError> {
    let l5 = b.conv("backbone.latlayer1", c5, lateral[0], 1, 1, 0, true)?;
    let l4 = b.conv("backbone.latlayer2", c4, lateral[1], 1, 1, 0, true)?;
    let s4 = b.shape(c4);
    let d5 = b.conv_transpose_to("backbone.deconv1", l5, lateral[1], 3, 2, [s4[2], s4[3]])?;
    let p5 = b.sum("backbone.p5", l4, d5)?;
    let l3 = b.conv("backbone.latlayer3", c3, lateral[2], 1, 1, 0, true)?;
    let s3 = b.shape(c3);
    let d4 = b.conv_transpose_to("backbone.deconv2", p5, lateral[2], 3, 2, [s3[2], s3[3]])?;
    b.sum("backbone.p4", l3, d4)
}
