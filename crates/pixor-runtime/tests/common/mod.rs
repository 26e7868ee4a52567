//! Detector configs for the runtime's integration tests: one builder, so that every test
//! derives the input shape and channel names from its grid the same way.

use pixor_config::{
    axis_cells, CellAnchor, ChannelLayout, DetectorConfig, OutOfRange, Resolution, Roi,
    YawConvention, FORMAT_VERSION,
};

/// A valid config over `roi` at `resolution` with `slices` height slices: identity target
/// normalization and the paper's decoding settings, which a test overrides with struct
/// update syntax where it needs others.
pub fn test_config(
    roi: Roi,
    resolution: Resolution,
    slices: usize,
    out_of_range: OutOfRange,
    anchor: CellAnchor,
) -> DetectorConfig {
    let layout = ChannelLayout {
        height_slices: slices,
        out_of_range,
    };
    let (nx, ny) = (
        axis_cells(roi.x, resolution.xy),
        axis_cells(roi.y, resolution.xy),
    );
    let config = DetectorConfig {
        format_version: FORMAT_VERSION,
        profile: "runtime-test".into(),
        roi,
        resolution,
        channels: layout.names(),
        input_shape: [1, layout.channel_count(), ny, nx],
        output_stride: 4,
        target_mean: [0.0; 6],
        target_std: [1.0; 6],
        cell_anchor: anchor,
        yaw_convention: YawConvention::LidarCcwFromX,
        score_threshold: 0.5,
        nms_iou: 0.1,
        pre_nms_top_k: 1000,
    };
    config.validate().expect("the test config is valid");
    config
}
