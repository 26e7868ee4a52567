//! Classifying a frame's points in parallel: the kept ones, compacted, and counts of the rest.
//!
//! Each chunk of points writes its kept points, in file order, to the front of one
//! stretch of the output per band of cells (the band the point's cell lies in), column by
//! column (cells, slots, reflectances), so that a band's points can be read without
//! looking at the others'. The scalar [`Grid::classify`] is the definition the vector
//! path is tested against; the vector path (`vector.rs`, written once over the kernels'
//! `Simd` and run on the detector's kernel path) takes a vector's worth of points at a
//! time, transposed into one vector per coordinate, so that one subtract, one divide and
//! one floor per axis give the lanes' indices with the same IEEE results as the scalar
//! definition. It has no branch on whether a point is kept (kept and dropped points
//! interleave in no pattern a predictor learns), only one on whether a whole vector lies
//! outside the grid's x range: the half of each laser ring behind the sensor comes in
//! long runs of those, which then skip the y and z divisions and the stores.

#[cfg(test)]
mod tests;
mod vector;

use std::collections::TryReserveError;

use rayon::prelude::*;

use super::grid::{Grid, PointCode};
use crate::kernels::simd::dispatch;
use crate::options::Kernels;

/// Points classified per rayon task; below this, splitting costs more than it saves.
pub(super) const CHUNK: usize = 4096;

/// The most bands of cells a frame's kept points are sorted into (one per thread): each
/// band's stretch in each chunk is as long as the chunk.
pub(super) const MAX_BANDS: usize = 8;

/// Points ahead of those being classified whose cache lines the vector paths prefetch. The
/// hardware prefetchers alone leave the loads waiting on memory (a frame's points, 16 bytes
/// each, are mostly out of the caches when it is voxelized); 512 points ahead arrive in
/// time (256 to 1,024 measured alike). Near the end of the points this fetches whatever
/// lies past them, which a prefetch may do: it never faults.
const PREFETCH_AHEAD: usize = 512;

/// Points sampled to place the band bounds: enough for bands within a few percent. They
/// are classified as one chunk.
const BAND_SAMPLE: usize = 512;
const _: () = assert!(BAND_SAMPLE <= CHUNK);

/// A frame's kept points, column by column, sorted by band of cells within each chunk:
/// band b of chunk i holds the first `counts[i * bands + b]` entries of each column's
/// stretch `(i * bands + b) * CHUNK..`, in file order. Band b is the cells
/// `bounds[b]..bounds[b + 1]`. Each kept point marks plane `slot` of BEV cell `cell`
/// (row * W + x index) and counts in that cell's mean.
#[derive(Debug, Default)]
pub(super) struct KeptPoints {
    /// The kernel path of the classification, chosen when the voxelizer was built.
    pub isa: Kernels,
    cells: Vec<u32>,
    slots: Vec<u32>,
    reflectances: Vec<f32>,
    counts: Vec<usize>,
    bounds: Vec<u32>,
    sample: Sample,
}

/// Scratch for [`KeptPoints::place_bounds`]: the sampled points, and their kept cells.
#[derive(Debug, Default)]
struct Sample {
    points: Vec<[f32; 4]>,
    cells: Vec<u32>,
    slots: Vec<u32>,
    reflectances: Vec<f32>,
}

/// One chunk's output: per band a stretch as long as [`CHUNK`] (band b's from
/// `b * CHUNK`), its kept points to the front, their number in `counts[b]`.
pub(super) struct ChunkOut<'a> {
    pub cells: &'a mut [u32],
    pub slots: &'a mut [u32],
    pub reflectances: &'a mut [f32],
    pub counts: &'a mut [usize],
    /// The inner band bounds, `bounds[1..bands]` of [`KeptPoints`].
    pub inner_bounds: &'a [u32],
}

/// The band of `cell`: how many inner bounds it is at or past.
#[inline(always)]
pub(super) fn band_of(cell: u32, inner_bounds: &[u32]) -> usize {
    inner_bounds.iter().map(|&b| usize::from(cell >= b)).sum()
}

/// The kept points of one chunk and band, in file order.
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
    /// Splits the grid's `cells` into `bands` bands holding about as many of `points`
    /// each, from the cells of a sample of them (one band if the sample keeps none).
    pub fn place_bounds(&mut self, grid: &Grid, points: &[[f32; 4]], bands: usize) {
        self.bounds.clear();
        self.bounds.push(0);
        if bands > 1 && !points.is_empty() {
            let step = points.len().div_ceil(BAND_SAMPLE);
            // Copied out first: a loop of plain loads overlaps the sample's cache misses
            // (one each), and the copies are classified as a chunk, without branches.
            let sample = &mut self.sample;
            sample.points.clear();
            sample.points.extend(points.iter().step_by(step));
            if sample.cells.len() < CHUNK {
                sample.cells.resize(CHUNK, 0);
                sample.slots.resize(CHUNK, 0);
                sample.reflectances.resize(CHUNK, 0.0);
            }
            let mut kept = [0];
            let out = ChunkOut {
                cells: &mut sample.cells,
                slots: &mut sample.slots,
                reflectances: &mut sample.reflectances,
                counts: &mut kept,
                inner_bounds: &[],
            };
            classify_chunk(self.isa, grid, &sample.points, out);
            let cells = &mut sample.cells[..kept[0]];
            cells.sort_unstable();
            let n = cells.len();
            if n > 0 {
                self.bounds.extend((1..bands).map(|b| cells[b * n / bands]));
            }
        }
        self.bounds.push(grid.cells() as u32);
    }

    /// The band bounds: band b is the cells `bounds[b]..bounds[b + 1]`.
    pub fn bounds(&self) -> &[u32] {
        &self.bounds
    }

    fn bands(&self) -> usize {
        self.bounds.len() - 1
    }

    /// Room for a frame of `points` points in the bands placed. The columns grow to the
    /// largest frame so far and never shrink: a frame only overwrites.
    pub fn reserve(&mut self, points: usize) -> Result<(), TryReserveError> {
        let stretches = points.div_ceil(CHUNK) * self.bands();
        let len = stretches * CHUNK;
        if self.cells.len() < len {
            let more = len - self.cells.len();
            self.cells.try_reserve_exact(more)?;
            self.slots.try_reserve_exact(more)?;
            self.reflectances.try_reserve_exact(more)?;
            self.cells.resize(len, 0);
            self.slots.resize(len, 0);
            self.reflectances.resize(len, 0.0);
        }
        self.counts
            .try_reserve(stretches.saturating_sub(self.counts.len()))?;
        self.counts.resize(stretches, 0);
        Ok(())
    }

    /// Band `band`'s kept points, chunk after chunk, in file order.
    pub fn band(&self, band: usize) -> impl Iterator<Item = ChunkKept<'_>> + Clone {
        let bands = self.bands();
        self.counts
            .iter()
            .enumerate()
            .skip(band)
            .step_by(bands)
            .map(|(stretch, &n)| {
                let range = stretch * CHUNK..stretch * CHUNK + n;
                ChunkKept {
                    cells: &self.cells[range.clone()],
                    slots: &self.slots[range.clone()],
                    reflectances: &self.reflectances[range],
                }
            })
    }

    /// How many points the last frame kept.
    pub fn len(&self) -> usize {
        self.counts.iter().sum()
    }

    /// Classifies `points` chunk by chunk of [`CHUNK`], after [`Self::place_bounds`] and
    /// [`Self::reserve`] for them.
    pub fn classify(&mut self, grid: &Grid, points: &[[f32; 4]]) -> Tally {
        let bands = self.bands();
        let stretches = points.len().div_ceil(CHUNK) * bands;
        assert!(
            self.cells.len() >= stretches * CHUNK && self.counts.len() == stretches,
            "reserve(points) comes first"
        );
        let isa = self.isa;
        let KeptPoints {
            cells,
            slots,
            reflectances,
            counts,
            bounds,
            ..
        } = self;
        let inner_bounds = &bounds[1..bands];
        let span = bands * CHUNK;
        cells[..stretches * CHUNK]
            .par_chunks_mut(span)
            .zip(slots[..stretches * CHUNK].par_chunks_mut(span))
            .zip(reflectances[..stretches * CHUNK].par_chunks_mut(span))
            .zip(points.par_chunks(CHUNK))
            .zip(counts.par_chunks_mut(bands))
            .map(|((((cells, slots), reflectances), points), counts)| {
                counts.fill(0);
                classify_chunk(
                    isa,
                    grid,
                    points,
                    ChunkOut {
                        cells,
                        slots,
                        reflectances,
                        counts,
                        inner_bounds,
                    },
                )
            })
            .reduce(Tally::default, Tally::merge)
    }
}

/// The kept points of `points` (at most [`CHUNK`]) to the front of their band's stretch
/// of `out`, whose counts start at zero; the tally of the others. On the kernel path
/// `isa` (resolved).
fn classify_chunk(isa: Kernels, grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let bands = out.inner_bounds.len() + 1;
    assert!(
        points.len() <= CHUNK && out.counts.len() == bands,
        "a chunk's output has a count per band"
    );
    assert!(
        [out.cells.len(), out.slots.len(), out.reflectances.len()]
            .iter()
            .all(|&l| l >= bands * CHUNK),
        "a stretch per band"
    );
    dispatch(isa, vector::Classify { grid, points, out })
}

/// As [`classify_chunk`], point by point, from the counts `out` holds.
pub(super) fn classify_portable(grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let mut tally = Tally::default();
    for point in points {
        match grid.classify(point) {
            PointCode::Kept { cell, slot } => {
                tally.outside_height += usize::from(slot as usize >= grid.slices);
                let band = band_of(cell, out.inner_bounds);
                let at = band * CHUNK + out.counts[band];
                out.cells[at] = cell;
                out.slots[at] = slot;
                out.reflectances[at] = point[3];
                out.counts[band] += 1;
            }
            PointCode::NonFinite => tally.non_finite += 1,
            PointCode::OutsideGrid => tally.outside_grid += 1,
            PointCode::DroppedHeight => tally.outside_height += 1,
        }
    }
    tally
}
