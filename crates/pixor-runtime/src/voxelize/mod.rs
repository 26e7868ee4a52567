//! BEV voxelization: a LiDAR sweep to the network's `(1, C, H, W)` float32 input.
//!
//! The contract, shared bit for bit with `tools/voxelize_reference.py`:
//!
//! * Points are `[x, y, z, reflectance]` in the LiDAR frame, in file order. A point with
//!   any non-finite value, reflectance included, is dropped and counted
//!   ([`VoxelStats::non_finite`]): a NaN reflectance would otherwise poison its column's mean.
//! * Per axis the cell index is `floor((v - min) / res)` in f32, subtract then divide
//!   ([`pixor_config::cell_index`]). A point is in the x-y grid iff `0 <= ix < W` and
//!   `0 <= iy < H`, with `W`, `H` from [`pixor_config::axis_cells`]. Its height slice
//!   `iz` is computed the same way, and the point is *below* if `iz < 0` and *above* if
//!   `iz >= nz`: by index, not by comparing z with the ROI's z max, so a z a hair under
//!   z max whose quotient rounds up to `nz` is above.
//! * Element `(c, iy, ix)` is at `c * H * W + iy * W + ix`; row 0 is
//!   `y ∈ [ymin, ymin + res)`, column 0 is `x ∈ [xmin, xmin + res)`.
//! * Channel `k < nz` is 1.0 where a point of the column lies in slice k. With
//!   [`OutOfRange::Channels`] (the paper, 38 channels) channel `nz` is 1.0 where one lies
//!   below, `nz + 1` where one lies above, and every in-grid point counts in the mean;
//!   with [`OutOfRange::Drop`] (philip-huang, 36 channels) points below or above are
//!   dropped. The last channel is the mean reflectance of the column's kept points,
//!   summed in f64 in file order, divided in f64 by their count, stored as f32.
//!
//! [`Voxelizer`] is the fast path: classification in parallel, a stable counting sort
//! by row so that threads own row ranges of the reflectance plane (keeping each
//! column's sum in file order), and one thread per flag plane. It keeps the previous
//! frame's points to clear only the cells it wrote, so a reused tensor is never zeroed
//! as a whole. [`voxelize_naive`] is a straightforward per-point second implementation.
//!
//! [`OutOfRange::Channels`]: pixor_config::OutOfRange::Channels
//! [`OutOfRange::Drop`]: pixor_config::OutOfRange::Drop

mod buckets;
mod classify;
mod grid;
mod naive;

use std::collections::TryReserveError;

use pixor_config::{ConfigError, DetectorConfig};
use rayon::prelude::*;

use buckets::Buckets;
use grid::{Grid, PointCode};

pub use naive::voxelize_naive;

/// Rows of the reflectance plane per rayon task.
const ROWS_PER_TASK: usize = 8;

#[derive(Debug, thiserror::Error)]
pub enum VoxelizeError {
    #[error("voxelizer: invalid detector config: {0}")]
    Config(ConfigError),
    #[error("voxelizer: a {channels}x{rows}x{columns} BEV grid is too large (cell indices are 32-bit)")]
    GridTooLarge { channels: usize, rows: usize, columns: usize },
    #[error("voxelizer: the BEV buffer holds {actual} floats but the tensor {shape:?} needs {expected}")]
    BufferLength { actual: usize, expected: usize, shape: [usize; 4] },
    #[error("voxelizer: a cloud of {points} points is more than the {} a frame may hold", u32::MAX)]
    TooManyPoints { points: usize },
    #[error("voxelizer: cannot allocate scratch for {len} {what}: {source}")]
    Allocation { what: &'static str, len: usize, source: TryReserveError },
}

/// What became of a frame's points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VoxelStats {
    /// Points given.
    pub points: usize,
    /// Dropped: a NaN or infinite x, y, z or reflectance.
    pub non_finite: usize,
    /// Dropped: finite, but outside the x-y grid.
    pub outside_grid: usize,
    /// In the x-y grid but below or above the height slices: flagged in the below/above
    /// channels under [`OutOfRange::Channels`], dropped under [`OutOfRange::Drop`].
    ///
    /// [`OutOfRange::Channels`]: pixor_config::OutOfRange::Channels
    /// [`OutOfRange::Drop`]: pixor_config::OutOfRange::Drop
    pub outside_height: usize,
    /// BEV cells (x-y columns) holding at least one kept point.
    pub occupied_columns: usize,
}

/// A voxelizer for one configuration, reused across frames: once its scratch has grown
/// to the largest cloud seen, a frame allocates nothing.
#[derive(Debug)]
pub struct Voxelizer {
    grid: Grid,
    /// Per point of the current frame, where it goes.
    codes: Vec<PointCode>,
    current: Buckets,
    /// What the last call wrote, cleared by the next.
    previous: Buckets,
    /// Per BEV cell, the running f64 reflectance sum and count; all zero between frames.
    sums: Vec<f64>,
    counts: Vec<u32>,
}

fn allocation(what: &'static str, len: usize) -> impl FnOnce(TryReserveError) -> VoxelizeError {
    move |source| VoxelizeError::Allocation { what, len, source }
}

fn zeroed<T: Clone + Default>(len: usize, what: &'static str) -> Result<Vec<T>, VoxelizeError> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(allocation(what, len))?;
    v.resize(len, T::default());
    Ok(v)
}

impl Voxelizer {
    /// A voxelizer for `config`'s grid and channel layout ([`DetectorConfig::layout`]).
    pub fn new(config: &DetectorConfig) -> Result<Self, VoxelizeError> {
        let grid = Grid::from_config(config)?;
        let tables = grid.rows + grid.flag_channels();
        let buckets =
            || Buckets::new(grid.rows, grid.flag_channels()).map_err(allocation("row and channel offsets", tables));
        Ok(Voxelizer {
            grid,
            codes: Vec::new(),
            current: buckets()?,
            previous: buckets()?,
            sums: zeroed(grid.cells(), "per-cell reflectance sums")?,
            counts: zeroed(grid.cells(), "per-cell point counts")?,
        })
    }

    /// Elements of the tensor, `C * H * W`.
    pub fn tensor_len(&self) -> usize {
        self.grid.tensor_len()
    }

    /// The tensor's shape, `[1, C, H, W]`.
    pub fn shape(&self) -> [usize; 4] {
        [1, self.grid.channels(), self.grid.rows, self.grid.columns]
    }

    /// Writes the BEV of `points` into `bev` (NCHW, [`Self::tensor_len`] floats).
    ///
    /// `bev` must be all zeros or the buffer this voxelizer last wrote: only the cells
    /// written by the previous call are cleared (clearing them in a fresh zeroed buffer is
    /// harmless, so a new buffer needs no new voxelizer). A wrong-length buffer is an
    /// error and leaves the voxelizer's state untouched.
    pub fn voxelize(&mut self, points: &[[f32; 4]], bev: &mut [f32]) -> Result<VoxelStats, VoxelizeError> {
        if bev.len() != self.tensor_len() {
            return Err(VoxelizeError::BufferLength {
                actual: bev.len(),
                expected: self.tensor_len(),
                shape: self.shape(),
            });
        }
        let n = points.len();
        // Per-cell point counts are u32.
        if u32::try_from(n).is_err() {
            return Err(VoxelizeError::TooManyPoints { points: n });
        }
        self.codes.try_reserve(n.saturating_sub(self.codes.len())).map_err(allocation("point codes", n))?;
        self.current.reserve(n).map_err(allocation("bucketed points", n))?;

        let grid = self.grid;
        self.codes.clear();
        self.codes.resize(n, PointCode::NonFinite);
        let tally = classify::classify_all(&grid, &mut self.codes, points);
        self.current.fill(&self.codes, points);
        let occupied_columns = self.write(bev);
        std::mem::swap(&mut self.current, &mut self.previous);

        Ok(VoxelStats {
            points: n,
            non_finite: tally.non_finite,
            outside_grid: tally.outside_grid,
            outside_height: tally.outside_height,
            occupied_columns,
        })
    }

    /// The BEV cells (`iy * W + ix`) the last call wrote a point into, row by row, a
    /// cell once per point: every cell of the tensor that can be non-zero is among them.
    pub fn last_point_cells(&self) -> impl Iterator<Item = u32> + '_ {
        self.previous.rows(0..self.grid.rows).iter().map(|entry| entry.cell)
    }

    /// Clears `previous`'s cells and writes `current`'s; returns the occupied column count.
    fn write(&mut self, bev: &mut [f32]) -> usize {
        let Voxelizer { grid, current, previous, sums, counts, .. } = self;
        let (cells, width) = (grid.cells(), grid.columns);
        let (flag_planes, reflectance_plane) = bev.split_at_mut(grid.flag_channels() * cells);
        let (current, previous) = (&*current, &*previous);
        let write_flags = || {
            flag_planes.par_chunks_mut(cells).enumerate().for_each(|(channel, plane)| {
                for &cell in previous.channel(channel) {
                    plane[cell as usize] = 0.0;
                }
                for &cell in current.channel(channel) {
                    plane[cell as usize] = 1.0;
                }
            })
        };
        let block = ROWS_PER_TASK * width;
        let write_means = || {
            reflectance_plane
                .par_chunks_mut(block)
                .zip(sums.par_chunks_mut(block))
                .zip(counts.par_chunks_mut(block))
                .enumerate()
                .map(|(task, ((plane, sums), counts))| {
                    let first_row = task * ROWS_PER_TASK;
                    let rows = first_row..first_row + plane.len() / width;
                    let offset = first_row * width;
                    for entry in previous.rows(rows.clone()) {
                        plane[entry.cell as usize - offset] = 0.0;
                    }
                    let entries = current.rows(rows);
                    for entry in entries {
                        let local = entry.cell as usize - offset;
                        sums[local] += f64::from(entry.reflectance);
                        counts[local] += 1;
                    }
                    // Each cell's first entry writes its mean and resets the scratch for
                    // the next frame; later entries of the cell then see a zero count.
                    let mut occupied = 0;
                    for entry in entries {
                        let local = entry.cell as usize - offset;
                        if counts[local] != 0 {
                            plane[local] = (sums[local] / f64::from(counts[local])) as f32;
                            sums[local] = 0.0;
                            counts[local] = 0;
                            occupied += 1;
                        }
                    }
                    occupied
                })
                .sum::<usize>()
        };
        rayon::join(write_flags, write_means).1
    }
}
