//! A straightforward per-point voxelizer: the fast path's second implementation for tests.
//!
//! Written from the contract in `pixor_runtime`'s voxelizer docs with `pixor_config`'s
//! arithmetic only, none of the runtime's code: no compaction, no column gathering, no
//! incremental clearing.

use pixor_config::{cell_index, ConfigError, DetectorConfig, OutOfRange};

/// The BEV tensor of `points` under `config`, one point at a time into a zeroed buffer;
/// an invalid `config` is refused as the voxelizer refuses it.
pub fn voxelize_naive(
    config: &DetectorConfig,
    points: &[[f32; 4]],
) -> Result<Vec<f32>, ConfigError> {
    config.validate()?;
    let layout = config.layout()?;
    let (nx, ny) = config.grid_xy();
    let (width, height, slices) = (nx as i64, ny as i64, layout.height_slices as i64);
    let cells = nx * ny;
    let channels = layout.channel_count();
    let mut bev = vec![0.0f32; channels * cells];
    let mut sums = vec![0.0f64; cells];
    let mut counts = vec![0u64; cells];
    let (res_xy, res_z) = (config.resolution.xy, config.resolution.z);
    for &[x, y, z, reflectance] in points {
        if !(x.is_finite() && y.is_finite() && z.is_finite() && reflectance.is_finite()) {
            continue;
        }
        let (Some(ix), Some(iy), Some(iz)) = (
            cell_index(x, config.roi.x[0], res_xy),
            cell_index(y, config.roi.y[0], res_xy),
            cell_index(z, config.roi.z[0], res_z),
        ) else {
            continue;
        };
        if ix < 0 || ix >= width || iy < 0 || iy >= height {
            continue;
        }
        let channel = match (iz, layout.out_of_range) {
            (iz, _) if (0..slices).contains(&iz) => iz,
            (_, OutOfRange::Drop) => continue,
            (iz, OutOfRange::Channels) if iz < 0 => slices,
            (_, OutOfRange::Channels) => slices + 1,
        };
        let cell = (iy * width + ix) as usize;
        bev[channel as usize * cells + cell] = 1.0;
        sums[cell] += f64::from(reflectance);
        counts[cell] += 1;
    }
    let means = &mut bev[(channels - 1) * cells..];
    for ((mean, sum), count) in means.iter_mut().zip(&sums).zip(&counts) {
        if *count > 0 {
            *mean = (sum / *count as f64) as f32;
        }
    }
    Ok(bev)
}
