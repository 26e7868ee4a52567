//! Classifying a frame's points in parallel, and counting what became of them.
//!
//! `f32::floor` (inside [`pixor_config::cell_index`]) compiles to a software routine on
//! baseline x86-64, which made it half the classification time on a KITTI sweep; on a
//! CPU with SSE4.1 the same code is run compiled for SSE4.1, where floor is one
//! `roundss` instruction with the same IEEE result.

use rayon::prelude::*;

use super::grid::{Grid, PointCode};

/// Points classified per rayon task; below this, splitting costs more than it saves.
const CHUNK: usize = 4096;

/// Counts of the points that are not simply kept in a height slice.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Tally {
    pub non_finite: usize,
    pub outside_grid: usize,
    pub outside_height: usize,
}

impl Tally {
    #[inline(always)]
    fn count(mut self, code: PointCode, slices: usize) -> Self {
        match code {
            PointCode::Kept { slot, .. } => self.outside_height += usize::from(slot as usize >= slices),
            PointCode::NonFinite => self.non_finite += 1,
            PointCode::OutsideGrid => self.outside_grid += 1,
            PointCode::DroppedHeight => self.outside_height += 1,
        }
        self
    }

    fn merge(self, other: Self) -> Self {
        Tally {
            non_finite: self.non_finite + other.non_finite,
            outside_grid: self.outside_grid + other.outside_grid,
            outside_height: self.outside_height + other.outside_height,
        }
    }
}

/// Writes `grid`'s code of each point into `codes` (as long as `points`).
pub(super) fn classify_all(grid: &Grid, codes: &mut [PointCode], points: &[[f32; 4]]) -> Tally {
    codes
        .par_chunks_mut(CHUNK)
        .zip(points.par_chunks(CHUNK))
        .map(|(codes, points)| classify_chunk(grid, codes, points))
        .reduce(Tally::default, Tally::merge)
}

fn classify_chunk(grid: &Grid, codes: &mut [PointCode], points: &[[f32; 4]]) -> Tally {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("sse4.1") {
        // SAFETY: the CPU supports SSE4.1 (checked just above), the callee's only requirement.
        return unsafe { classify_chunk_sse41(grid, codes, points) };
    }
    classify_chunk_portable(grid, codes, points)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.1")]
unsafe fn classify_chunk_sse41(grid: &Grid, codes: &mut [PointCode], points: &[[f32; 4]]) -> Tally {
    classify_chunk_portable(grid, codes, points)
}

#[inline(always)]
fn classify_chunk_portable(grid: &Grid, codes: &mut [PointCode], points: &[[f32; 4]]) -> Tally {
    // A plain loop: iterator adapters' fold may stay out of line, compiled without SSE4.1.
    let mut tally = Tally::default();
    for (code, point) in codes.iter_mut().zip(points) {
        *code = grid.classify(point);
        tally = tally.count(*code, grid.slices);
    }
    tally
}
