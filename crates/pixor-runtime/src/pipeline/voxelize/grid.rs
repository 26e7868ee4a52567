//! The voxelizer's view of a detector configuration: grid sizes, and where one point goes.

use pixor_config::{cell_index, DetectorConfig, OutOfRange};

use super::VoxelizeError;

/// Grid extents and the per-point cell arithmetic, copied out of a validated config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Grid {
    /// Cells along x (the tensor's width W).
    pub columns: usize,
    /// Cells along y (the tensor's height H).
    pub rows: usize,
    /// Height slices, the occupancy channels proper.
    pub slices: usize,
    /// ROI minimum along x, y and z.
    pub origin: [f32; 3],
    pub res_xy: f32,
    pub res_z: f32,
    pub out_of_range: OutOfRange,
}

/// What one point contributes to the tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PointCode {
    /// The point marks `slot`'s plane and counts in the mean of `cell` (= row * W + x index).
    /// Slots `0..slices` are height slices; `slices` and `slices + 1` are the below and
    /// above channels of [`OutOfRange::Channels`].
    Kept { cell: u32, slot: u32 },
    /// Some value of the point, reflectance included, is NaN or infinite.
    NonFinite,
    /// Finite, but its x or y index is outside the grid.
    OutsideGrid,
    /// In the grid but outside the height slices, under [`OutOfRange::Drop`].
    DroppedHeight,
}

impl Grid {
    pub fn from_config(config: &DetectorConfig) -> Result<Self, VoxelizeError> {
        config.validate().map_err(VoxelizeError::Config)?;
        let layout = config.layout().map_err(VoxelizeError::Config)?;
        let (columns, rows) = config.grid_xy();
        let grid = Grid {
            columns,
            rows,
            slices: layout.height_slices,
            origin: [config.roi.x[0], config.roi.y[0], config.roi.z[0]],
            res_xy: config.resolution.xy,
            res_z: config.resolution.z,
            out_of_range: layout.out_of_range,
        };
        // Cell indices are stored as u32; the tensor length must fit a usize.
        let too_large = || VoxelizeError::GridTooLarge {
            channels: grid.channels(),
            rows,
            columns,
        };
        let cells = rows
            .checked_mul(columns)
            .filter(|&c| c <= u32::MAX as usize)
            .ok_or_else(too_large)?;
        cells.checked_mul(grid.channels()).ok_or_else(too_large)?;
        Ok(grid)
    }

    /// Cells of one channel plane, H * W.
    pub fn cells(&self) -> usize {
        self.rows * self.columns
    }

    /// Channels holding 0/1 flags: the slices, plus below and above if the layout has them.
    pub fn flag_channels(&self) -> usize {
        match self.out_of_range {
            OutOfRange::Channels => self.slices + 2,
            OutOfRange::Drop => self.slices,
        }
    }

    /// All channels: the flag channels, then the mean reflectance.
    pub fn channels(&self) -> usize {
        self.flag_channels() + 1
    }

    pub fn tensor_len(&self) -> usize {
        self.channels() * self.cells()
    }

    #[inline(always)]
    pub fn classify(&self, &[x, y, z, reflectance]: &[f32; 4]) -> PointCode {
        if !(x.is_finite() && y.is_finite() && z.is_finite() && reflectance.is_finite()) {
            return PointCode::NonFinite;
        }
        let [x_min, y_min, z_min] = self.origin;
        // x, then y, then z: a point off the grid in x (half a KITTI sweep lies behind the
        // sensor) costs one index, not three. A NaN index, unreachable here, counts as off.
        let in_axis =
            |index: Option<i64>, cells: usize| index.filter(|i| (0..cells as i64).contains(i));
        let Some(ix) = in_axis(cell_index(x, x_min, self.res_xy), self.columns) else {
            return PointCode::OutsideGrid;
        };
        let Some(iy) = in_axis(cell_index(y, y_min, self.res_xy), self.rows) else {
            return PointCode::OutsideGrid;
        };
        let Some(iz) = cell_index(z, z_min, self.res_z) else {
            return PointCode::NonFinite;
        };
        let slot = if (0..self.slices as i64).contains(&iz) {
            iz as usize
        } else if self.out_of_range == OutOfRange::Drop {
            return PointCode::DroppedHeight;
        } else if iz < 0 {
            self.slices
        } else {
            self.slices + 1
        };
        // In range of u32: from_config bounds rows * columns, and slices by the config's limit.
        PointCode::Kept {
            cell: (iy as usize * self.columns + ix as usize) as u32,
            slot: slot as u32,
        }
    }
}
