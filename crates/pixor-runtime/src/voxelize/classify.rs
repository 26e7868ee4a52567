//! Classifying a frame's points in parallel: the kept ones, compacted, and counts of the rest.
//!
//! Each chunk of points writes its kept points, in file order, to the front of its own
//! stretch of the output, column by column (cells, slots, reflectances). The scalar
//! [`Grid::classify`] is the portable path and the definition the vector paths are
//! tested against; on x86-64 sixteen points at a time go through AVX-512 where the CPU
//! has it, four through SSE4.1 otherwise. The vector paths transpose the points into one
//! vector per coordinate, so that one subtract, one divide and one floor per axis give
//! the lanes' indices with the same IEEE results as the scalar path, and they have no
//! branch on whether a point is kept (half a KITTI sweep lies behind the sensor, in no
//! predictable pattern).

#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod sse41;
#[cfg(test)]
mod tests;

use std::collections::TryReserveError;

use rayon::prelude::*;

use super::grid::{Grid, PointCode};

/// Points classified per rayon task; below this, splitting costs more than it saves.
pub(super) const CHUNK: usize = 4096;

/// A frame's kept points, column by column: chunk i's are the first `per_chunk[i]`
/// entries of each column's stretch `i * CHUNK..`. Each kept point marks plane `slot`
/// of BEV cell `cell` (row * W + x index) and counts in that cell's mean.
#[derive(Debug, Default)]
pub(super) struct KeptPoints {
    cells: Vec<u32>,
    slots: Vec<u32>,
    reflectances: Vec<f32>,
    per_chunk: Vec<usize>,
}

/// One chunk's output: as long as its points, kept ones to the front.
pub(super) struct Stretch<'a> {
    pub cells: &'a mut [u32],
    pub slots: &'a mut [u32],
    pub reflectances: &'a mut [f32],
}

/// The kept points of one chunk, in file order.
#[derive(Debug, Clone, Copy)]
pub(super) struct ChunkKept<'a> {
    pub cells: &'a [u32],
    pub slots: &'a [u32],
    pub reflectances: &'a [f32],
}

/// Counts of the points that are not simply kept in a height slice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Tally {
    pub non_finite: usize,
    pub outside_grid: usize,
    pub outside_height: usize,
}

impl Tally {
    fn merge(self, other: Self) -> Self {
        Tally {
            non_finite: self.non_finite + other.non_finite,
            outside_grid: self.outside_grid + other.outside_grid,
            outside_height: self.outside_height + other.outside_height,
        }
    }
}

impl KeptPoints {
    /// Room for a frame of `points` points. The columns grow to the largest frame so
    /// far and never shrink: a frame only overwrites.
    pub fn reserve(&mut self, points: usize) -> Result<(), TryReserveError> {
        let chunks = points.div_ceil(CHUNK);
        let more = points.saturating_sub(self.cells.len());
        self.cells.try_reserve(more)?;
        self.slots.try_reserve(more)?;
        self.reflectances.try_reserve(more)?;
        self.per_chunk.try_reserve(chunks.saturating_sub(self.per_chunk.len()))?;
        if self.cells.len() < points {
            self.cells.resize(points, 0);
            self.slots.resize(points, 0);
            self.reflectances.resize(points, 0.0);
        }
        self.per_chunk.resize(chunks, 0);
        Ok(())
    }

    /// Each chunk's kept points, in file order.
    pub fn chunks(&self) -> impl Iterator<Item = ChunkKept<'_>> + Clone {
        self.per_chunk.iter().enumerate().map(|(i, &n)| {
            let range = i * CHUNK..i * CHUNK + n;
            ChunkKept { cells: &self.cells[range.clone()], slots: &self.slots[range.clone()], reflectances: &self.reflectances[range] }
        })
    }

    /// How many points the last frame kept.
    pub fn len(&self) -> usize {
        self.per_chunk.iter().sum()
    }

    /// Classifies `points` chunk by chunk of [`CHUNK`] (after [`Self::reserve`] for them).
        pub fn classify(&mut self, grid: &Grid, points: &[[f32; 4]]) -> Tally {
        let n = points.len();
        assert!(self.cells.len() >= n && self.per_chunk.len() == n.div_ceil(CHUNK), "reserve(points) comes first");
        let KeptPoints { cells, slots, reflectances, per_chunk } = self;
        cells[..n]
            .par_chunks_mut(CHUNK)
            .zip(slots[..n].par_chunks_mut(CHUNK))
            .zip(reflectances[..n].par_chunks_mut(CHUNK))
            .zip(points.par_chunks(CHUNK))
            .zip(per_chunk.par_iter_mut())
            .map(|((((cells, slots), reflectances), points), count)| {
                let (tally, kept) = classify_chunk(grid, points, Stretch { cells, slots, reflectances });
                *count = kept;
                tally
            })
            .reduce(Tally::default, Tally::merge)
    }
}

/// Which implementation classifies a chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Sse41,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The fastest path this CPU has (feature detection is cached by std).
fn best_path() -> Path {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Path::Avx512;
        }
        if std::arch::is_x86_feature_detected!("sse4.1") {
            return Path::Sse41;
        }
    }
    Path::Portable
}

/// The kept points of `points` to the front of `out` (as long as `points`); their count.
fn classify_chunk(grid: &Grid, points: &[[f32; 4]], out: Stretch) -> (Tally, usize) {
    classify_chunk_with(best_path(), grid, points, out)
}

fn classify_chunk_with(path: Path, grid: &Grid, points: &[[f32; 4]], out: Stretch) -> (Tally, usize) {
    assert!(out.cells.len() >= points.len() && out.slots.len() >= points.len() && out.reflectances.len() >= points.len(), "a chunk's output holds one entry per point");
    match path {
        Path::Portable => classify_portable(grid, points, out),
        // SAFETY (both): `best_path` or the caller checked the CPU feature the callee needs.
        #[cfg(target_arch = "x86_64")]
        Path::Sse41 => unsafe { sse41::classify(grid, points, out) },
        #[cfg(target_arch = "x86_64")]
        Path::Avx512 => unsafe { avx512::classify(grid, points, out) },
    }
}

fn classify_portable(grid: &Grid, points: &[[f32; 4]], out: Stretch) -> (Tally, usize) {
    let mut tally = Tally::default();
    let mut n = 0;
    for point in points {
        match grid.classify(point) {
            PointCode::Kept { cell, slot } => {
                tally.outside_height += usize::from(slot as usize >= grid.slices);
                out.cells[n] = cell;
                out.slots[n] = slot;
                out.reflectances[n] = point[3];
                n += 1;
            }
            PointCode::NonFinite => tally.non_finite += 1,
            PointCode::OutsideGrid => tally.outside_grid += 1,
            PointCode::DroppedHeight => tally.outside_height += 1,
        }
    }
    (tally, n)
}

impl Stretch<'_> {
    /// The part from `start` on, for the points a vector path leaves to the portable one.
    fn from(self, start: usize) -> Self {
        Stretch { cells: &mut self.cells[start..], slots: &mut self.slots[start..], reflectances: &mut self.reflectances[start..] }
    }
}
