//! A frame's occupied BEV columns: found in file order, then written plane by plane.
//!
//! A column gathers which flag channels its points mark (a bit mask) and the f64 sum of
//! their reflectances, added in file order as the reference does, so that its mean is
//! bit-identical. A cell-to-column table (4 B a cell, all zero between frames) finds a
//! point's column. Writing then runs in parallel over groups of whole planes, each a
//! contiguous slice of the tensor: the group clears what the previous frame's columns
//! wrote in its planes and writes this frame's. A frame has far fewer columns than
//! points (about 14 thousand against 63 thousand kept points on a KITTI sweep), so each
//! group reading all the masks is cheap.

use std::collections::TryReserveError;

use rayon::prelude::*;

use super::classify::{KeptPoint, CHUNK};

#[derive(Debug, Clone, Copy, Default)]
struct Column {
    cell: u32,
    count: u32,
    sum: f64,
}

/// Occupied columns in the order their first point came, and their channel masks.
#[derive(Debug, Default)]
struct ColumnSet {
    columns: Vec<Column>,
    /// `words` u64 per column: bit `s % 64` of word `s / 64` set where slot `s` is marked.
    masks: Vec<u64>,
}

impl ColumnSet {
    fn iter(&self, words: usize) -> impl Iterator<Item = (&Column, &[u64])> {
        self.columns.iter().zip(self.masks.chunks_exact(words))
    }
}

#[derive(Debug)]
pub(super) struct Columns {
    /// Per cell, 1 + its column's index this frame, or 0.
    column_of_cell: Vec<u32>,
    /// u64 words of one column's mask: the flag channels over 64, rounded up.
    words: usize,
    current: ColumnSet,
    previous: ColumnSet,
}

impl Columns {
    pub fn new(cells: usize, flag_channels: usize) -> Result<Self, TryReserveError> {
        let mut column_of_cell = Vec::new();
        column_of_cell.try_reserve_exact(cells)?;
        column_of_cell.resize(cells, 0);
        let (current, previous) = (ColumnSet::default(), ColumnSet::default());
        Ok(Columns { column_of_cell, words: flag_channels.div_ceil(64), current, previous })
    }

    /// Room for a frame of `points` points (it has no more columns than that).
    pub fn reserve(&mut self, points: usize) -> Result<(), TryReserveError> {
        let most = points.min(self.column_of_cell.len());
        let ColumnSet { columns, masks } = &mut self.current;
        // What the set holds is two frames old (sets swap each frame) and not needed.
        columns.clear();
        masks.clear();
        columns.try_reserve(most)?;
        masks.try_reserve(most * self.words)
    }

    /// The occupied columns of the last frame written.
    pub fn last_cells(&self) -> impl Iterator<Item = u32> + '_ {
        self.previous.columns.iter().map(|c| c.cell)
    }

    /// Finds this frame's columns from the kept points (chunk i's are the first
    /// `kept_per_chunk[i]` of `kept[i * CHUNK..]`), clears the previous frame's cells in
    /// `bev` and writes this frame's; returns the number of occupied columns.
    pub fn write_frame(&mut self, kept: &[KeptPoint], kept_per_chunk: &[usize], bev: &mut [f32], cells: usize) -> usize {
        self.gather(kept, kept_per_chunk);
        let words = self.words;
        let reflectance_plane = bev.len() / cells - 1;
        let planes_per_task = (reflectance_plane + 1).div_ceil(rayon::current_num_threads().max(1));
        let (current, previous) = (&self.current, &self.previous);
        bev.par_chunks_mut(planes_per_task * cells).enumerate().for_each(|(task, group)| {
            let first = task * planes_per_task;
            let planes = first..first + group.len() / cells;
            for (set, flag) in [(previous, 0.0), (current, 1.0)] {
                for (column, mask) in set.iter(words) {
                    for plane in set_bits(mask, planes.clone()) {
                        group[(plane - first) * cells + column.cell as usize] = flag;
                    }
                    if planes.contains(&reflectance_plane) {
                        let mean = if flag == 0.0 { 0.0 } else { (column.sum / f64::from(column.count)) as f32 };
                        group[(reflectance_plane - first) * cells + column.cell as usize] = mean;
                    }
                }
            }
        });
        for column in &self.current.columns {
            self.column_of_cell[column.cell as usize] = 0;
        }
        std::mem::swap(&mut self.current, &mut self.previous);
        self.previous.columns.len()
    }

    fn gather(&mut self, kept: &[KeptPoint], kept_per_chunk: &[usize]) {
        let Columns { column_of_cell, words, current: ColumnSet { columns, masks }, .. } = self;
        let words = *words;
        columns.clear();
        masks.clear();
        for (chunk, &n) in kept.chunks(CHUNK).zip(kept_per_chunk) {
            for point in &chunk[..n] {
                let entry = &mut column_of_cell[point.cell as usize];
                if *entry == 0 {
                    // Within the capacity `reserve` made: no allocation here.
                    columns.push(Column { cell: point.cell, count: 0, sum: 0.0 });
                    masks.extend(std::iter::repeat_n(0, words));
                    *entry = columns.len() as u32;
                }
                let index = *entry as usize - 1;
                let column = &mut columns[index];
                column.sum += f64::from(point.reflectance);
                column.count += 1;
                masks[index * words + point.slot as usize / 64] |= 1 << (point.slot % 64);
            }
        }
    }
}

/// The set bits of `mask` that lie in `range`, in increasing order.
#[inline(always)]
fn set_bits(mask: &[u64], range: std::ops::Range<usize>) -> impl Iterator<Item = usize> + '_ {
    let words = range.start / 64..range.end.div_ceil(64).min(mask.len());
    words.flat_map(move |w| {
        let mut bits = mask[w] & word_range_mask(w, &range);
        std::iter::from_fn(move || {
            (bits != 0).then(|| {
                let bit = w * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                bit
            })
        })
    })
}

/// The bits of word `w` (bits `64 w .. 64 w + 64`) that lie in `range`.
#[inline(always)]
fn word_range_mask(w: usize, range: &std::ops::Range<usize>) -> u64 {
    let (lo, hi) = (range.start.saturating_sub(w * 64).min(64), range.end.saturating_sub(w * 64).min(64));
    let below = |n: usize| if n >= 64 { u64::MAX } else { (1u64 << n) - 1 };
    below(hi) & !below(lo)
}
