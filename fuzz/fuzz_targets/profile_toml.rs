//! Architecture profiles (`models/*.toml`): `Profile::parse`, then for a profile of
//! bounded size what `pixor export` does before writing: build the graph (shape
//! inference and seeded weights), fold BatchNorms, serialize to ONNX and summarize. The
//! ONNX bytes must read back (what `pixor inspect` does) to the same layer shapes.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_builder::profile::Backbone;
use pixor_builder::{onnx_read, Network, Profile};
use pixor_fuzz::{assert_names, trace};

/// Parameter values a profile may ask for before this target skips building it. The builder
/// itself refuses networks past 2^28 values or 2^16 nodes (`graph_builder.rs`); building
/// one that large takes seconds, so the target stays well under it to keep its speed.
const MAX_PARAMETER_VALUES: u128 = 1 << 24;
/// Convolutions, likewise.
const MAX_CONVS: u128 = 2_000;

/// An upper bound on (convolutions, parameter values): every conv counted at the
/// widest width in the profile with a 3x3 kernel.
fn size_bound(profile: &Profile) -> (u128, u128) {
    let input_channels = profile.detector_config().input_shape[1];
    let mut widths = vec![
        input_channels,
        pixor_config::REG_CHANNELS,
        profile.header.channels,
        profile.header.branch_channels,
    ];
    widths.extend(profile.top_down.lateral_channels);
    let backbone_convs: u128 = match &profile.backbone {
        Backbone::Resnet {
            stem_channels,
            units,
            middle_channels,
            expansion,
        } => {
            widths.extend(stem_channels);
            widths.extend(
                middle_channels
                    .iter()
                    .map(|&m| m.saturating_mul(*expansion)),
            );
            stem_channels.len() as u128 + 4 * units.iter().map(|&u| u as u128).sum::<u128>()
        }
        Backbone::Vgg { stages } => {
            widths.extend(stages.iter().flatten());
            stages.iter().map(|s| s.len() as u128).sum()
        }
    };
    // Top-down path (3 laterals, 2 deconvs) and the largest header (8 convs, 2 heads).
    let convs = backbone_convs + 15;
    let widest = widths.into_iter().max().unwrap_or(0) as u128;
    (
        convs,
        convs
            .saturating_mul(widest.saturating_mul(widest))
            .saturating_mul(9),
    )
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/profile.toml");
    let result = Profile::parse(text, path);
    trace(
        "Profile::parse",
        &result.as_ref().map(|p| &p.detector.profile),
    );
    let profile = match result {
        Ok(profile) => profile,
        // Not one line when serde quotes a string value with a newline in it (README.md, findings).
        Err(e) => return assert_names(&e.to_string(), path),
    };
    profile
        .detector_config()
        .validate()
        .expect("a parsed profile's config is valid");
    let (convs, values) = size_bound(&profile);
    trace("size bound (convs, parameter values)", &(convs, values));
    if convs > MAX_CONVS || values > MAX_PARAMETER_VALUES {
        return;
    }
    // Shape errors are the architecture not fitting the grid: refused, not a bug.
    let built = Network::from_profile(&profile, 0);
    trace(
        "Network::from_profile",
        &built.as_ref().map(|n| n.graph.nodes.len()),
    );
    let Ok(mut network) = built else { return };
    let _ = network.summary().to_text(true);
    network.fold_batch_norms().expect("a built network folds");
    let bytes = network.onnx_bytes();
    let model = onnx_read::decode(&bytes, path).expect("exported bytes decode");
    let (graph, config) =
        onnx_read::from_model_proto(&model, path).expect("an exported model reads back");
    assert_eq!(config, network.config);
    let shapes = |g: &pixor_builder::Graph| g.nodes.iter().map(|n| n.shape).collect::<Vec<_>>();
    assert_eq!(shapes(&graph), shapes(&network.graph));
});
