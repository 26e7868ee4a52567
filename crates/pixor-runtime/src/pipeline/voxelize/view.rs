//! The last frame's occupied columns as the sparse stem reads them: no dense tensor needed.

use super::columns::{set_bits, Column, Frame};
use super::VoxelizeError;

/// The occupied BEV columns of the frame a [`super::Voxelizer`] last voxelized: every
/// cell of its tensor that is not zero, with what the tensor holds there.
#[derive(Debug, Clone, Copy)]
pub struct VoxelColumns<'a> {
    pub(super) frame: &'a Frame,
    pub(super) words: usize,
    /// The flag channels; the mean reflectance is the channel after them.
    pub(super) flag_channels: usize,
    /// Cells of one plane, H * W.
    pub(super) cells: usize,
    /// The voxelizer's tensor shape.
    pub(super) shape: [usize; 4],
}

/// One occupied column: the tensor's values at one BEV cell.
#[derive(Debug, Clone, Copy)]
pub struct OccupiedColumn<'a> {
    column: Column<'a>,
}

impl<'a> VoxelColumns<'a> {
    /// How many cells hold a kept point.
    pub fn len(&self) -> usize {
        self.frame.len()
    }

    /// Whether no cell holds a kept point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The occupied columns, each once, grouped by bands of cells (in no order a caller
    /// should rely on).
    pub fn iter(&self) -> impl Iterator<Item = OccupiedColumn<'a>> + 'a {
        self.frame
            .iter(self.words)
            .map(|column| OccupiedColumn { column })
    }

    /// The channel of the mean reflectance (the last one); channels before it hold flags.
    pub fn reflectance_channel(&self) -> usize {
        self.flag_channels
    }

    /// Writes the columns into `bev`, a zeroed NCHW tensor of the voxelizer's shape:
    /// the dense tensor of the same frame, bit for bit. Another length is refused
    /// ([`VoxelizeError::BufferLength`]) and nothing is written.
    pub fn write_into(&self, bev: &mut [f32]) -> Result<(), VoxelizeError> {
        let expected = (self.flag_channels + 1) * self.cells;
        if bev.len() != expected {
            return Err(VoxelizeError::BufferLength {
                actual: bev.len(),
                expected,
                shape: self.shape,
            });
        }
        for column in self.iter() {
            let cell = column.cell() as usize;
            for channel in column.flag_channels() {
                bev[channel * self.cells + cell] = 1.0;
            }
            bev[self.flag_channels * self.cells + cell] = column.mean_reflectance();
        }
        Ok(())
    }
}

impl<'a> OccupiedColumn<'a> {
    /// The cell, `iy * W + ix`.
    pub fn cell(&self) -> u32 {
        self.column.cell
    }

    /// The flag channels set to 1.0 here, in increasing order.
    pub fn flag_channels(&self) -> impl Iterator<Item = usize> + 'a {
        set_bits(self.column.mask, 0..self.column.mask.len() * 64)
    }

    /// The mean reflectance channel's value: the f64 mean, in file order, as f32.
    pub fn mean_reflectance(&self) -> f32 {
        self.column.mean()
    }
}
