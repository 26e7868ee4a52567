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
//! [`Voxelizer`] is the fast path: points classified in parallel chunks (on the kernel
//! path chosen, [`Kernels`]) into a compact list of kept points; their columns gathered
//! in parallel over bands of cells, each band reading the list in file order (so each
//! column's sum keeps that order). [`Voxelizer::voxelize_columns`] stops there: the sparse
//! stem reads the columns ([`VoxelColumns`]) and no dense tensor is written.
//! [`Voxelizer::voxelize`] also writes the dense tensor, in parallel over groups of
//! planes, clearing only the cells it wrote the time before, so a reused tensor is never
//! zeroed as a whole; nothing is sorted but a few hundred sampled cells. The tests hold a
//! straightforward per-point second implementation.
//!
//! [`OutOfRange::Channels`]: pixor_config::OutOfRange::Channels
//! [`OutOfRange::Drop`]: pixor_config::OutOfRange::Drop

mod classify;
mod columns;
mod grid;
#[cfg(test)]
mod tests;
mod view;

use std::collections::TryReserveError;
use std::sync::atomic::{AtomicU64, Ordering};

use pixor_config::{ConfigError, DetectorConfig};

use crate::error::OptionsError;
use crate::options::Kernels;
use classify::KeptPoints;
use columns::Columns;
use grid::Grid;

pub use view::{OccupiedColumn, VoxelColumns};

/// Why a sweep cannot be voxelized, or a voxelizer built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VoxelizeError {
    /// The configuration is invalid.
    #[error("voxelizer: invalid detector config: {0}")]
    Config(ConfigError),
    /// The grid's cells cannot be indexed in 32 bits.
    #[error(
        "voxelizer: a {channels}x{rows}x{columns} BEV grid is too large (cell indices are 32-bit)"
    )]
    GridTooLarge {
        /// Channels of the tensor.
        channels: usize,
        /// Rows (cells along y).
        rows: usize,
        /// Columns (cells along x).
        columns: usize,
    },
    /// A tensor of another shape than this voxelizer's.
    #[error(
        "voxelizer: the BEV buffer holds {actual} floats but the tensor {shape:?} needs {expected}"
    )]
    BufferLength {
        /// Floats the tensor holds.
        actual: usize,
        /// Floats this voxelizer's shape needs.
        expected: usize,
        /// This voxelizer's shape.
        shape: [usize; 4],
    },
    /// A cloud with more points than a frame may hold.
    #[error(
        "voxelizer: a cloud of {points} points is more than the {} a frame may hold",
        u32::MAX
    )]
    TooManyPoints {
        /// Points given.
        points: usize,
    },
    /// A kernel path this CPU does not run.
    #[error("voxelizer: {0}")]
    Kernels(OptionsError),
    /// Scratch memory cannot be allocated.
    #[error("voxelizer: cannot allocate scratch for {len} {what}: {source}")]
    Allocation {
        /// What the scratch is for.
        what: &'static str,
        /// Its length, in elements.
        len: usize,
        /// The allocator's refusal.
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

/// Identifies voxelizers and tensors, so that a tensor knows who wrote it last.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

fn next_id() -> u64 {
    NEXT_ID.fetch_add(1, Ordering::Relaxed)
}

/// A network input tensor, `(1, C, H, W)` float32, that [`Voxelizer::voxelize`] writes.
///
/// It remembers which voxelizer wrote it last, so that the next frame clears only the
/// cells that frame set where it can, and the whole tensor where it cannot (a tensor
/// another voxelizer wrote, or one this voxelizer wrote before another): whatever
/// tensor is passed, the result is the frame's tensor. It is read-only outside the
/// voxelizer, which is what makes that bookkeeping sound.
#[derive(Debug)]
pub struct BevTensor {
    data: Vec<f32>,
    shape: [usize; 4],
    id: u64,
    /// The voxelizer that wrote it last, if any (`None`: all zeros).
    writer: Option<u64>,
}

impl BevTensor {
    /// The values, NCHW: element `(c, iy, ix)` at `c * H * W + iy * W + ix`.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// `[1, C, H, W]`.
    pub fn shape(&self) -> [usize; 4] {
        self.shape
    }

    /// The values, given up by the tensor.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}

/// A voxelizer for one configuration, reused across frames. Its scratch grows to the
/// largest frame seen and is kept, so that frames of a steady size allocate only a few
/// bytes for their tasks; a frame may still grow it (a larger cloud, band bounds that
/// give one band more cells, in dense mode the other of the two frames it alternates
/// between, or the first frame too large for the per-cell accumulators, which allocates
/// the cell-to-column table).
///
/// Its parallel work runs on the current rayon pool (a [`crate::Detector`] installs its
/// own); the result does not depend on the number of threads.
#[derive(Debug)]
pub struct Voxelizer {
    grid: Grid,
    kept: KeptPoints,
    columns: Columns,
    kernels: Kernels,
    id: u64,
    /// The tensor the last dense write went to, which then holds the columns
    /// [`Columns`] will clear next.
    last_tensor: Option<u64>,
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
    /// A voxelizer for `config`'s grid and channel layout ([`DetectorConfig::layout`]),
    /// classifying points on the kernel path `kernels` (refused if this CPU lacks it).
    /// Allocates a per-cell scratch of 16 bytes a cell (8 MB for the paper's grid).
    pub fn new(config: &DetectorConfig, kernels: Kernels) -> Result<Self, VoxelizeError> {
        let kernels = kernels.resolve().map_err(VoxelizeError::Kernels)?;
        let grid = Grid::from_config(config)?;
        let columns = Columns::new(grid.cells(), grid.flag_channels())
            .map_err(allocation("per-cell column scratch", grid.cells()))?;
        let mut kept = KeptPoints::default();
        kept.isa = kernels;
        Ok(Voxelizer {
            grid,
            kept,
            columns,
            kernels,
            id: next_id(),
            last_tensor: None,
        })
    }

    /// The kernel path it classifies with (never [`Kernels::Auto`]).
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// Elements of the tensor, `C * H * W`.
    pub fn tensor_len(&self) -> usize {
        self.grid.tensor_len()
    }

    /// The tensor's shape, `[1, C, H, W]`.
    pub fn shape(&self) -> [usize; 4] {
        [1, self.grid.channels(), self.grid.rows, self.grid.columns]
    }

    /// A zeroed tensor of this voxelizer's shape, for [`Self::voxelize`] to write frame
    /// after frame.
    pub fn tensor(&self) -> Result<BevTensor, VoxelizeError> {
        Ok(BevTensor {
            data: zeroed(self.tensor_len(), "BEV tensor floats")?,
            shape: self.shape(),
            id: next_id(),
            writer: None,
        })
    }

    /// Writes the BEV of `points` into `bev`, which afterwards holds exactly the frame's
    /// tensor (module docs: the contract).
    ///
    /// Costs the frame's points and columns where `bev` is the tensor this voxelizer last
    /// wrote or a fresh one; a tensor written by another voxelizer, or before another,
    /// is first cleared whole. A tensor of another shape is refused
    /// ([`VoxelizeError::BufferLength`]) and leaves the voxelizer as it was.
    pub fn voxelize(
        &mut self,
        points: &[[f32; 4]],
        bev: &mut BevTensor,
    ) -> Result<VoxelStats, VoxelizeError> {
        self.check_length(bev.data.len())?;
        let stats = self.voxelize_columns(points)?;
        let ours = bev.writer == Some(self.id) && self.last_tensor == Some(bev.id);
        if bev.writer.is_some() && !ours {
            bev.data.fill(0.0);
        }
        self.columns.write_dense(&mut bev.data, self.grid.cells());
        bev.writer = Some(self.id);
        self.last_tensor = Some(bev.id);
        Ok(stats)
    }

    /// As [`Self::voxelize`], into a buffer the caller keeps: `bev` must be all zeros or
    /// the buffer this voxelizer last wrote (through this method), for only the cells
    /// written by the previous call are cleared. The [`crate::Detector`] keeps its own.
    pub(crate) fn voxelize_into(
        &mut self,
        points: &[[f32; 4]],
        bev: &mut [f32],
    ) -> Result<VoxelStats, VoxelizeError> {
        self.check_length(bev.len())?;
        let stats = self.voxelize_columns(points)?;
        self.columns.write_dense(bev, self.grid.cells());
        self.last_tensor = None;
        Ok(stats)
    }

    fn check_length(&self, actual: usize) -> Result<(), VoxelizeError> {
        if actual == self.tensor_len() {
            return Ok(());
        }
        Err(VoxelizeError::BufferLength {
            actual,
            expected: self.tensor_len(),
            shape: self.shape(),
        })
    }

    /// Voxelizes `points` into their occupied columns only ([`Self::columns`]), writing
    /// no tensor: what the sparse stem reads, about 2% of a KITTI sweep's cells, for a
    /// fraction of the dense write's cost. A tensor a dense call wrote stays as it was
    /// and is still cleared right by the next dense call.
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

    /// The occupied columns of the last call (dense or not): every cell of its tensor
    /// that can be non-zero, and the values there. After a call that failed to allocate
    /// they are those of the frame before it, or none.
    pub fn columns(&self) -> VoxelColumns<'_> {
        VoxelColumns {
            frame: self.columns.latest(),
            words: self.columns.words,
            flag_channels: self.grid.flag_channels(),
            cells: self.grid.cells(),
            shape: self.shape(),
        }
    }
}
