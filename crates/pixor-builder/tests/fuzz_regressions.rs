//! Inputs that crashed the builder under the fuzz targets (`fuzz/`: `profile_toml`,
//! `onnx_model`), minimized and inlined, each kept as the error it must now be.

use std::path::Path;

use pixor_builder::{onnx_read, Profile};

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

/// An ONNX model (valid `pixor.config`, no weights) whose Concat reads the input
/// `x` [1, 2^63 - 1, 1, 1] three times: adding the channels overflowed in `infer_shape`.
const CONCAT_CHANNELS_OVERFLOW: &[u8] =
    b"\x08\x08:[\x0a&\x0a\x01x\x0a\x01x\x0a\x01x\x12\x01y\x1a\x03cat\"\x06Concat*\x0b\x0a\x04axis\x18\
    \x01\xa0\x01\x02\x12\x01gZ#\x0a\x01x\x12\x1e\x0a\x1c\x08\x01\x12\x18\x0a\x02\x08\x01\x0a\x0a\x08\
    \xff\xff\xff\xff\xff\xff\xff\xff\x7f\x0a\x02\x08\x01\x0a\x02\x08\x01b\x09\x0a\x01y\x12\x04\x0a\
    \x02\x08\x01B\x04\x0a\x00\x10\x11r\x87\x03\x0a\x0cpixor.config\x12\xf6\x02{\"format_version\":1,\
    \"profile\":\"p\",\"roi\":{\"x\":[0.0,0.4],\"y\":[0.0,0.4],\"z\":[0.0,0.1]},\"resolution\":{\"xy\
    \":0.1,\"z\":0.1},\"channels\":[\"occupancy_z00\",\"reflectance_mean\"],\"input_shape\":[1,2,4,4\
    ],\"output_stride\":4,\"target_mean\":[0,0,0,0,0,0],\"target_std\":[1,1,1,1,1,1],\"cell_anchor\"\
    :\"center\",\"yaw_convention\":\"lidar_ccw_from_x\",\"score_threshold\":0.5,\"nms_iou\":0.1,\"pr\
    e_nms_top_k\":1}";

/// An ONNX model whose MaxPool has no kernel_shape (kernel 0) and pads [2^63 - 1, 0, 1, 0]
/// over the input `x` [1, 1, 2^63 - 1, 1]: usize::MAX padded rows, and the output size's
/// `+ 1` overflowed in `infer_shape`. Since then a MaxPool without kernel_shape (which ONNX
/// requires) is refused first; the same bytes with `kernel_shape = [0, 0]` still reach the
/// overflow check.
const MAX_POOL_OUTPUT_OVERFLOW: &[u8] =
    b"\x08\x08:e\x0a0\x0a\x01x\x12\x01y\x1a\x04pool\"\x07MaxPool*\x19\x0a\x04pads@\xff\xff\xff\xff\xff\
    \xff\xff\xff\x7f@\x00@\x01@\x00\xa0\x01\x07\x12\x01gZ#\x0a\x01x\x12\x1e\x0a\x1c\x08\x01\x12\x18\
    \x0a\x02\x08\x01\x0a\x02\x08\x01\x0a\x0a\x08\xff\xff\xff\xff\xff\xff\xff\xff\x7f\x0a\x02\x08\x01\
    b\x09\x0a\x01y\x12\x04\x0a\x02\x08\x01B\x04\x0a\x00\x10\x11r\x87\x03\x0a\x0cpixor.config\x12\xf6\
    \x02{\"format_version\":1,\"profile\":\"p\",\"roi\":{\"x\":[0.0,0.4],\"y\":[0.0,0.4],\"z\":[0.0,\
    0.1]},\"resolution\":{\"xy\":0.1,\"z\":0.1},\"channels\":[\"occupancy_z00\",\"reflectance_mean\"\
    ],\"input_shape\":[1,2,4,4],\"output_stride\":4,\"target_mean\":[0,0,0,0,0,0],\"target_std\":[1,\
    1,1,1,1,1],\"cell_anchor\":\"center\",\"yaw_convention\":\"lidar_ccw_from_x\",\"score_threshold\
    \":0.5,\"nms_iou\":0.1,\"pre_nms_top_k\":1}";

fn onnx_error(bytes: &[u8]) -> String {
    let path = Path::new("fuzz/model.onnx");
    let model = onnx_read::decode(bytes, path).expect("the inlined bytes are an ONNX model");
    onnx_read::from_model_proto(&model, path)
        .unwrap_err()
        .to_string()
}

#[test]
fn an_onnx_concat_whose_channels_overflow_is_an_error() {
    let err = onnx_error(CONCAT_CHANNELS_OVERFLOW);
    // Shape errors of a read model name the file too (they did not at first).
    assert!(
        err.starts_with("fuzz/model.onnx: node cat (Concat)") && err.contains("overflow"),
        "{err}"
    );
}

#[test]
fn an_onnx_max_pool_over_usize_max_padded_rows_is_an_error() {
    let err = onnx_error(MAX_POOL_OUTPUT_OVERFLOW);
    assert_eq!(
        err,
        "fuzz/model.onnx: node pool: attribute kernel_shape is required"
    );
    let path = Path::new("fuzz/model.onnx");
    let mut model = onnx_read::decode(MAX_POOL_OUTPUT_OVERFLOW, path).unwrap();
    let pool = &mut model.graph.as_mut().unwrap().node[0];
    let mut kernel = pool.attribute[0].clone();
    (kernel.name, kernel.ints) = ("kernel_shape".into(), vec![0, 0]);
    pool.attribute.push(kernel);
    let err = onnx_read::from_model_proto(&model, path)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("node pool (MaxPool)") && err.contains("does not fit"),
        "{err}"
    );
}

/// `fuzz/regressions/profile_toml/<name>`: a profile the fuzz target skipped building.
fn build_error(name: &str) -> String {
    let path = pixor_testkit::workspace_root()
        .join("fuzz/regressions/profile_toml")
        .join(name);
    let profile = Profile::load(&path).expect("the profile itself is valid");
    let started = std::time::Instant::now();
    let err = pixor_builder::Network::from_profile(&profile, 0)
        .expect_err("the build is refused")
        .to_string();
    // Informational: both inputs were refused in well under a second once capped.
    println!("{name}: refused in {:?}", started.elapsed());
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

/// Stem [100000, 100000]: `kaiming_normal` asked for 360 GB and aborted.
#[test]
fn a_profile_whose_stem_needs_360_gb_of_weights_is_refused() {
    let err = build_error("oom_stem_100000_channels.toml");
    assert!(
        err.contains("backbone.conv2") && err.contains("parameter values"),
        "{err}"
    );
}

/// Units [100000, 2, 2, 1]: a million nodes, each added after a linear name lookup.
#[test]
fn a_profile_with_100000_units_is_refused() {
    let err = build_error("timeout_100000_units.toml");
    assert!(err.contains("nodes"), "{err}");
}
