//! Inputs the fuzz targets (`fuzz/`, target `profile_toml`) found to crash the builder,
//! minimized and inlined, each kept as the error it must now be.

use std::path::Path;

use pixor_builder::Profile;

/// The golden tiny profile with `resolution.z = 0.0`: roi.z / 0 is infinite, so the profile
/// asked for usize::MAX height-slice channel names and `Profile::parse` panicked with
/// "capacity overflow" in `ChannelLayout::names`.
const ZERO_Z_RESOLUTION: &[u8] = b"[detector]
profile = \"pixor-tiny\"
roi = { x = [0.0, 12.8], y = [-6.4, 6.4], z = [-2.5, 150] }
resolution = { xy = 0.1, z = 0.0 }
out_of_range = \"channels\"
cell_anchor = \"center\"
target_mean = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
target_std = [1.0, 1.5, 1.0, 1.0, 1.0, 1.0]
score_threshold = 0.5
nms_iou = 0.1
pre_nms_top_k = 100

[backbone]
kind = \"resnet-bottleneck\"
stem_channels = [7, 7]
units = [1, 2, 2, 1]
middle_channels = [4, 8, 8, 12]
expansion = 4

[top_down]
lateral_channels = [24, 16, 12]

[header]
variant = \"fully-shared\"
channels = 12
relu = true
";

fn parse_error(bytes: &[u8]) -> String {
    let text = std::str::from_utf8(bytes).unwrap();
    Profile::parse(text, Path::new("fuzz/profile.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn a_profile_with_zero_z_resolution_is_an_error() {
    let err = parse_error(ZERO_Z_RESOLUTION);
    assert!(
        err.contains("fuzz/profile.toml") && err.contains("height slices"),
        "{err}"
    );
}

#[test]
fn a_profile_with_a_nanometre_z_resolution_is_an_error() {
    // 152.5 m of roi.z at 1 nm: 1.5e11 channel names (terabytes) before the fix.
    let text = std::str::from_utf8(ZERO_Z_RESOLUTION)
        .unwrap()
        .replace("z = 0.0 }", "z = 1e-9 }");
    let err = parse_error(text.as_bytes());
    assert!(
        err.contains("fuzz/profile.toml") && err.contains("height slices"),
        "{err}"
    );
}
