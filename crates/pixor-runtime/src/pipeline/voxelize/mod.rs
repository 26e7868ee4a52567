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
//! [`Voxelizer`] is the fast path: points classified in parallel chunks (AVX-512 or
//! SSE4.1 where the CPU has them) into a compact list of kept points; their columns
//! gathered in parallel over bands of cells, each band reading the list in file order
//! (so each column's sum keeps that order). [`Voxelizer::voxelize_columns`] stops there:
//! the sparse stem reads the columns ([`VoxelColumns`]) and no dense tensor is written.
//! [`Voxelizer::voxelize`] also writes the dense tensor, in parallel over groups of
//! planes, clearing only the cells it wrote the time before, so a reused tensor is never
//! zeroed as a whole; nothing is sorted but a few hundred sampled cells. [`voxelize_naive`]
//! is a straightforward per-point second implementation.
//!
//! [`OutOfRange::Channels`]: pixor_config::OutOfRange::Channels
//! [`OutOfRange::Drop`]: pixor_config::OutOfRange::Drop

mod classify;
mod columns;
mod grid;
mod naive;
mod view;

use std::collections::TryReserveError;

use pixor_config::{ConfigError, DetectorConfig};

use classify::KeptPoints;
use columns::Columns;
use grid::Grid;

pub use classify::classification_path;
pub use naive::voxelize_naive;
pub use view::{OccupiedColumn, VoxelColumns};

#[derive(Debug, thiserror::Error)]
pub enum VoxelizeError {
    #[error("voxelizer: invalid detector config: {0}")]
    Config(ConfigError),
    #[error(
        "voxelizer: a {channels}x{rows}x{columns} BEV grid is too large (cell indices are 32-bit)"
    )]
    GridTooLarge {
        channels: usize,
        rows: usize,
        columns: usize,
    },
    #[error(
        "voxelizer: the BEV buffer holds {actual} floats but the tensor {shape:?} needs {expected}"
    )]
    BufferLength {
        actual: usize,
        expected: usize,
        shape: [usize; 4],
    },
    #[error(
        "voxelizer: a cloud of {points} points is more than the {} a frame may hold",
        u32::MAX
    )]
    TooManyPoints { points: usize },
    #[error("voxelizer: {0}")]
    Environment(crate::environment::EnvironmentError),
    #[error("voxelizer: cannot allocate scratch for {len} {what}: {source}")]
    Allocation {
        what: &'static str,
        len: usize,
        source: TryReserveError,
    },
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

/// A voxelizer for one configuration, reused across frames. Its scratch grows to the
/// largest frame seen and is kept, so that frames of a steady size allocate only a few
/// bytes for their tasks; a frame may still grow it (a larger cloud, band bounds that
/// give one band more cells, in dense mode the other of the two frames it alternates
/// between, or the first frame too large for the per-cell accumulators, which allocates
/// the cell-to-column table).
#[derive(Debug)]
pub struct Voxelizer {
    grid: Grid,
    kept: KeptPoints,
    columns: Columns,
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
        crate::environment::voxelize_simd_cap().map_err(VoxelizeError::Environment)?;
        let grid = Grid::from_config(config)?;
        let columns = Columns::new(grid.cells(), grid.flag_channels())
            .map_err(allocation("per-cell column scratch", grid.cells()))?;
        Ok(Voxelizer {
            grid,
            kept: KeptPoints::default(),
            columns,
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
    pub fn voxelize(
        &mut self,
        points: &[[f32; 4]],
        bev: &mut [f32],
    ) -> Result<VoxelStats, VoxelizeError> {
        if bev.len() != self.tensor_len() {
            return Err(VoxelizeError::BufferLength {
                actual: bev.len(),
                expected: self.tensor_len(),
                shape: self.shape(),
            });
        }
        let stats = self.voxelize_columns(points)?;
        self.columns.write_dense(bev, self.grid.cells());
        Ok(stats)
    }

    /// Voxelizes `points` into occupied columns only ([`Self::columns`]), writing no
    /// tensor: what the sparse stem reads. A buffer [`Self::voxelize`] wrote before
    /// stays as it was and is still cleared right by the next [`Self::voxelize`].
    pub fn voxelize_columns(&mut self, points: &[[f32; 4]]) -> Result<VoxelStats, VoxelizeError> {
        let n = points.len();
        // Per-column point counts are u32.
        if u32::try_from(n).is_err() {
            return Err(VoxelizeError::TooManyPoints { points: n });
        }
        self.kept.place_bounds(
            &self.grid,
            points,
            rayon::current_num_threads().clamp(1, classify::MAX_BANDS),
        );
        self.kept.reserve(n).map_err(allocation("kept points", n))?;
        let tally = self.kept.classify(&self.grid, points);
        let occupied_columns = self
            .columns
            .gather(&self.kept)
            .map_err(allocation("occupied columns", n))?;
        Ok(VoxelStats {
            points: n,
            non_finite: tally.non_finite,
            outside_grid: tally.outside_grid,
            outside_height: tally.outside_height,
            occupied_columns,
        })
    }

    /// The occupied columns of the last call: every cell of its tensor that can be
    /// non-zero, and the values there. After a call that failed to allocate they are
    /// those of the frame before it, or none.
    pub fn columns(&self) -> VoxelColumns<'_> {
        VoxelColumns {
            frame: self.columns.latest(),
            words: self.columns.words,
            flag_channels: self.grid.flag_channels(),
            cells: self.grid.cells(),
        }
    }
}
