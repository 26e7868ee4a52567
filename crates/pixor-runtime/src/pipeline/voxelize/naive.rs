//! A straightforward per-point voxelizer: the fast path's second implementation for tests.

use pixor_config::{cell_index, DetectorConfig, OutOfRange};

use super::grid::Grid;
use super::{zeroed, VoxelizeError};

/// The BEV tensor of `points` under `config`, computed one point at a time into a fresh
/// zeroed buffer, with the contract of the [module](super) and none of [`super::Voxelizer`]'s
/// compaction, column gathering or incremental clearing.
pub fn voxelize_naive(
    config: &DetectorConfig,
    points: &[[f32; 4]],
) -> Result<Vec<f32>, VoxelizeError> {
    let grid = Grid::from_config(config)?;
    let (width, height, slices) = (grid.columns as i64, grid.rows as i64, grid.slices as i64);
    let cells = grid.cells();
    let mut bev: Vec<f32> = zeroed(grid.tensor_len(), "BEV tensor floats")?;
    let mut sums: Vec<f64> = zeroed(cells, "per-cell reflectance sums")?;
    let mut counts: Vec<u64> = zeroed(cells, "per-cell point counts")?;
    let [x_min, y_min, z_min] = grid.origin;
    for &[x, y, z, reflectance] in points {
        if !(x.is_finite() && y.is_finite() && z.is_finite() && reflectance.is_finite()) {
            continue;
        }
        let (Some(ix), Some(iy), Some(iz)) = (
            cell_index(x, x_min, grid.res_xy),
            cell_index(y, y_min, grid.res_xy),
            cell_index(z, z_min, grid.res_z),
        ) else {
            continue;
        };
        if ix < 0 || ix >= width || iy < 0 || iy >= height {
            continue;
        }
        let channel = match (iz, grid.out_of_range) {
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
    let means = &mut bev[(grid.channels() - 1) * cells..];
    for ((mean, sum), count) in means.iter_mut().zip(&sums).zip(&counts) {
        if *count > 0 {
            *mean = (sum / *count as f64) as f32;
        }
    }
    Ok(bev)
}
