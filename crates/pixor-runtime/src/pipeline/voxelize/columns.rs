//! A frame's occupied BEV columns: gathered in parallel over bands of cells, then written
//! into the dense tensor plane by plane (or read as they are, see [`super::view`]).
//!
//! A column gathers which flag channels its points mark (a bit mask) and the f64 sum of
//! their reflectances, added in file order as the reference does, so that its mean is
//! bit-identical. That order is why the points are split among threads by the cell they
//! fall in and not by their place in the file: a band is a range of cells (`iy*W + ix`),
//! its bounds quantiles of a sample of the frame's points so that bands hold about as
//! many, and classification already sorted each chunk's kept points by band, so one
//! task reads its band's points chunk after chunk, in file order. Each band owns its
//! slice of a per-cell scratch, all zero between frames. Where the flag channels and a
//! point count fit one u64 together (the paper's 37 flags leave 27 bits), that scratch is
//! the running column itself (mask and count in one word, the sum beside it): a point
//! updates it with no branch, and a cell whose word was zero is appended to the band's
//! list without one either (a quarter of a sweep's points start a column, in no pattern a
//! predictor learns). Otherwise a cell-to-column table finds the point's column in a
//! compact list (`bands.rs` holds both ways). Writing the dense tensor runs in parallel
//! over groups of whole planes, each a contiguous slice: a group clears what the frame
//! written before put in its planes and writes this frame's.

use std::collections::TryReserveError;

use rayon::prelude::*;

use super::classify::KeptPoints;

mod bands;

use bands::{accumulate_band, gather_band, split_by};

/// A column as gathered: its cell, point count, reflectance sum and, when the flag
/// channels fit one word, its mask.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Entry {
    pub sum: f64,
    /// The mask when `words == 1`; unused otherwise.
    pub mask: u64,
    pub count: u32,
    pub cell: u32,
}

/// One band's columns in the order their first point came. The vectors are longer than
/// `len` (room for as many columns as the band may have), so that a point starting a new
/// column writes it in place.
#[derive(Debug, Default)]
pub(super) struct ColumnSet {
    pub len: usize,
    pub entries: Vec<Entry>,
    /// `words` u64 per column when `words > 1` (empty otherwise): bit `s % 64` of word
    /// `s / 64` set where slot `s` is marked.
    pub masks: Vec<u64>,
    /// The accumulators' scratch: the cells in the order their first point came.
    pub new_cells: Vec<u32>,
}

/// One occupied column of a frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Column<'a> {
    pub cell: u32,
    pub count: u32,
    pub sum: f64,
    pub mask: &'a [u64],
}

impl Column<'_> {
    /// The mean reflectance channel's value: the f64 mean of the file-order sum, as f32.
    pub fn mean(&self) -> f32 {
        (self.sum / f64::from(self.count)) as f32
    }
}

impl ColumnSet {
    fn iter(&self, words: usize) -> impl Iterator<Item = Column<'_>> + Clone {
        self.entries[..self.len]
            .iter()
            .enumerate()
            .map(move |(i, e)| {
                let mask = if words == 1 {
                    std::slice::from_ref(&e.mask)
                } else {
                    &self.masks[i * words..(i + 1) * words]
                };
                Column {
                    cell: e.cell,
                    count: e.count,
                    sum: e.sum,
                    mask,
                }
            })
    }

    /// Room for `columns` columns of `words` words (and, for the accumulators, one more
    /// cell than that), kept once grown.
    fn reserve(
        &mut self,
        columns: usize,
        words: usize,
        accumulate: bool,
    ) -> Result<(), TryReserveError> {
        if accumulate && self.new_cells.len() < columns + 1 {
            self.new_cells
                .try_reserve_exact(columns + 1 - self.new_cells.len())?;
            self.new_cells.resize(columns + 1, 0);
        }
        if self.entries.len() < columns {
            self.entries
                .try_reserve_exact(columns - self.entries.len())?;
            self.entries.resize(columns, Entry::default());
        }
        let mask_words = if words == 1 { 0 } else { columns * words };
        if self.masks.len() < mask_words {
            self.masks
                .try_reserve_exact(mask_words - self.masks.len())?;
            self.masks.resize(mask_words, 0);
        }
        Ok(())
    }
}

/// A frame's columns, band after band.
#[derive(Debug, Default)]
pub(super) struct Frame {
    pub bands: Vec<ColumnSet>,
}

impl Frame {
    pub fn iter(&self, words: usize) -> impl Iterator<Item = Column<'_>> + Clone {
        self.bands.iter().flat_map(move |b| b.iter(words))
    }

    pub fn len(&self) -> usize {
        self.bands.iter().map(|b| b.len).sum()
    }
}

/// A running column in the per-cell scratch: `mask | count << count_shift`, and the sum.
#[derive(Debug, Clone, Copy, Default)]
struct Accumulator {
    flags_and_count: u64,
    sum: f64,
}

#[derive(Debug)]
pub(super) struct Columns {
    cells: usize,
    flag_channels: usize,
    /// Per cell, its running column this frame (zero where none): when the flags and a
    /// count fit one word. Empty when the flags alone need more than 63 bits.
    accumulators: Vec<Accumulator>,
    /// Per cell, 1 + its column's index in its band's set this frame, or 0: for frames
    /// the accumulators cannot take. Allocated on the first such frame.
    column_of_cell: Vec<u32>,
    /// u64 words of one column's mask: the flag channels over 64, rounded up.
    pub words: usize,
    frames: [Frame; 2],
    /// `frames[latest]` is the last frame gathered.
    latest: usize,
    /// `frames[in_dense]` is the frame the last dense write left in its buffer, which the
    /// next dense write clears; gathering never writes into it.
    in_dense: usize,
}

impl Columns {
    pub fn new(cells: usize, flag_channels: usize) -> Result<Self, TryReserveError> {
        let mut accumulators = Vec::new();
        if flag_channels < 64 {
            accumulators.try_reserve_exact(cells)?;
            accumulators.resize(cells, Accumulator::default());
        }
        let frames = [Frame::default(), Frame::default()];
        Ok(Columns {
            cells,
            flag_channels,
            accumulators,
            column_of_cell: Vec::new(),
            words: flag_channels.div_ceil(64),
            frames,
            latest: 0,
            in_dense: 1,
        })
    }

    /// The last frame gathered.
    pub fn latest(&self) -> &Frame {
        &self.frames[self.latest]
    }

    /// Finds the columns of the kept points (see [`KeptPoints::band`]); returns their
    /// number. On an allocation failure the frame is left empty.
    pub fn gather(&mut self, kept: &KeptPoints) -> Result<usize, TryReserveError> {
        let target = 1 - self.in_dense;
        self.latest = target;
        self.frames[target]
            .bands
            .iter_mut()
            .for_each(|set| set.len = 0);
        let points = kept.len();
        // A column's count is at most the frame's kept points.
        let count_bits = usize::BITS - points.leading_zeros();
        let accumulate =
            !self.accumulators.is_empty() && self.flag_channels + count_bits as usize <= 64;
        if !accumulate && self.column_of_cell.is_empty() {
            self.column_of_cell.try_reserve_exact(self.cells)?;
            self.column_of_cell.resize(self.cells, 0);
        }
        let Columns {
            accumulators,
            column_of_cell,
            words,
            frames,
            flag_channels,
            ..
        } = self;
        let (words, count_shift) = (*words, *flag_channels as u32);
        let bounds = kept.bounds();
        let frame = &mut frames[target];
        frame
            .bands
            .resize_with(bounds.len() - 1, ColumnSet::default);
        // A band has no more columns than its kept points, nor than its cells.
        for (band, (set, bound)) in frame.bands.iter_mut().zip(bounds.windows(2)).enumerate() {
            let band_points: usize = kept.band(band).map(|chunk| chunk.cells.len()).sum();
            set.reserve(
                band_points.min((bound[1] - bound[0]) as usize),
                words,
                accumulate,
            )?;
        }
        if accumulate {
            let jobs = split_by(accumulators, bounds, &mut frame.bands);
            jobs.into_par_iter()
                .for_each(|(band, first, scratch, set)| {
                    accumulate_band(kept.band(band), first, scratch, set, count_shift)
                });
        } else {
            let jobs = split_by(column_of_cell, bounds, &mut frame.bands);
            jobs.into_par_iter().for_each(|(band, first, table, set)| {
                gather_band(kept.band(band), first, table, set, words)
            });
        }
        Ok(frame.len())
    }

    /// Clears the cells of the frame last written into `bev` and writes the latest frame's.
    pub fn write_dense(&mut self, bev: &mut [f32], cells: usize) {
        let words = self.words;
        let reflectance_plane = bev.len() / cells - 1;
        let planes_per_task = (reflectance_plane + 1).div_ceil(rayon::current_num_threads().max(1));
        let (old, new) = (&self.frames[self.in_dense], &self.frames[self.latest]);
        bev.par_chunks_mut(planes_per_task * cells)
            .enumerate()
            .for_each(|(task, group)| {
                let first = task * planes_per_task;
                let planes = first..first + group.len() / cells;
                for (frame, flag) in [(old, 0.0), (new, 1.0)] {
                    for column in frame.iter(words) {
                        for plane in set_bits(column.mask, planes.clone()) {
                            group[(plane - first) * cells + column.cell as usize] = flag;
                        }
                        if planes.contains(&reflectance_plane) {
                            let mean = if flag == 0.0 { 0.0 } else { column.mean() };
                            group[(reflectance_plane - first) * cells + column.cell as usize] =
                                mean;
                        }
                    }
                }
            });
        self.in_dense = self.latest;
    }
}

/// The set bits of `mask` that lie in `range`, in increasing order.
#[inline(always)]
pub(super) fn set_bits(
    mask: &[u64],
    range: std::ops::Range<usize>,
) -> impl Iterator<Item = usize> + '_ {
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
    let (lo, hi) = (
        range.start.saturating_sub(w * 64).min(64),
        range.end.saturating_sub(w * 64).min(64),
    );
    let below = |n: usize| if n >= 64 { u64::MAX } else { (1u64 << n) - 1 };
    below(hi) & !below(lo)
}
