//! The columns the sparse stem reads against the dense tensor of the same frame, and the
//! dense tensor's clearing across columns-only frames (both are crate-internal: the
//! integration tests check the public dense path against numpy and a naive voxelizer).

use std::collections::HashSet;

use pixor_config::{CellAnchor, OutOfRange};

use super::*;

/// A 3.6 m × 2.4 m grid of 0.1 m cells with the given height layout.
fn config(out_of_range: OutOfRange) -> DetectorConfig {
    let mut config = crate::pipeline::decode::tiny_test_config(CellAnchor::Center);
    config.roi.x = [0.0, 3.6];
    config.roi.y = [-1.2, 1.2];
    let layout = pixor_config::ChannelLayout {
        height_slices: 35,
        out_of_range,
    };
    config.channels = layout.names();
    config.input_shape = [1, layout.channel_count(), 24, 36];
    config.validate().unwrap();
    config
}

/// Pseudo-random points over a margin around the grid, a few non-finite, a third piled
/// into the first cells so that columns hold several points.
fn cloud(seed: u64, len: usize) -> Vec<[f32; 4]> {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut unit = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..len)
        .map(|k| {
            let (x, y) = if k % 3 == 0 {
                (0.05 + (k % 4) as f32 * 0.1, -1.15)
            } else {
                (unit() * 4.0 - 0.2, unit() * 3.0 - 1.5)
            };
            let z = if k % 97 == 0 {
                f32::NAN
            } else {
                unit() * 4.5 - 3.0
            };
            [x, y, z, unit()]
        })
        .collect()
}

#[test]
fn columns_hold_the_dense_tensor_and_leave_the_reused_one_to_clear_right() {
    for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
        let config = config(out_of_range);
        let mut voxelizer = Voxelizer::new(&config, Kernels::Auto).unwrap();
        let mut bev = voxelizer.tensor().unwrap();
        // Dense, columns only, columns only, dense, ... over frames of changing sizes.
        for (frame, (len, columns_only)) in [
            (900, false),
            (5000, true),
            (0, true),
            (300, false),
            (9000, true),
            (40, false),
        ]
        .into_iter()
        .enumerate()
        {
            let points = cloud(frame as u64, len);
            let label = format!("{out_of_range:?} frame {frame}");
            let mut fresh = Voxelizer::new(&config, Kernels::Portable).unwrap();
            let mut expected = fresh.tensor().unwrap();
            let expected_stats = fresh.voxelize(&points, &mut expected).unwrap();
            let expected = expected.into_vec();
            if columns_only {
                let before = bev.as_slice().to_vec();
                let stats = voxelizer.voxelize_columns(&points).unwrap();
                assert_eq!(stats, expected_stats, "{label}: stats");
                assert!(bev.as_slice() == before, "{label}: the tensor left alone");
                let columns = voxelizer.columns();
                let cells: HashSet<u32> = columns.iter().map(|c| c.cell()).collect();
                assert_eq!(cells.len(), columns.len(), "{label}: each column once");
                assert_eq!(columns.len(), stats.occupied_columns, "{label}");
                let mut expanded = vec![0.0f32; voxelizer.tensor_len()];
                columns.write_into(&mut expanded).unwrap();
                let same = expanded
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same,
                    "{label}: the columns written out are the dense tensor"
                );
            } else {
                let stats = voxelizer.voxelize(&points, &mut bev).unwrap();
                assert_eq!(stats, expected_stats, "{label}: stats");
                let same = bev
                    .as_slice()
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{label}: the reused tensor holds this frame's");
            }
        }
    }
}
