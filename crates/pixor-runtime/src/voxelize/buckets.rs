//! A frame's kept points grouped by BEV row and by flag channel (stable counting sorts).
//!
//! Grouping by row lets threads own row ranges of the reflectance plane while each
//! column still sees its points in file order (the f64 mean must be summed in that
//! order to match the reference bit for bit). Grouping by channel lets threads own
//! whole flag planes. The voxelizer keeps the previous frame's buckets to clear
//! exactly the cells that frame wrote.

use std::collections::TryReserveError;
use std::ops::Range;

use super::grid::PointCode;

/// One kept point as the reflectance pass needs it.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RowEntry {
    pub cell: u32,
    pub reflectance: f32,
}

#[derive(Debug, Default)]
pub(super) struct Buckets {
    /// Kept points ordered by row, in file order within a row.
    by_row: Vec<RowEntry>,
    /// `by_row[row_starts[r]..row_starts[r + 1]]` are row r's points.
    row_starts: Vec<usize>,
    /// Cells of kept points, grouped by flag channel (order within a channel is irrelevant).
    by_channel: Vec<u32>,
    channel_starts: Vec<usize>,
    /// Scratch write positions of the counting sorts.
    row_cursor: Vec<usize>,
    channel_cursor: Vec<usize>,
}

impl Buckets {
    /// Empty buckets (as after an empty frame) for `rows` rows and `channels` flag channels.
    pub fn new(rows: usize, channels: usize) -> Result<Self, TryReserveError> {
        let mut buckets = Buckets::default();
        for (starts, len) in [
            (&mut buckets.row_starts, rows + 1),
            (&mut buckets.row_cursor, rows),
            (&mut buckets.channel_starts, channels + 1),
            (&mut buckets.channel_cursor, channels),
        ] {
            starts.try_reserve_exact(len)?;
            starts.resize(len, 0);
        }
        Ok(buckets)
    }

    /// Makes room for a frame of up to `points` kept points, so that [`Self::fill`] does
    /// not allocate.
    pub fn reserve(&mut self, points: usize) -> Result<(), TryReserveError> {
        self.by_row.try_reserve(points.saturating_sub(self.by_row.len()))?;
        self.by_channel.try_reserve(points.saturating_sub(self.by_channel.len()))
    }

    /// Groups the kept points of `codes` (one code per point of `points`).
    pub fn fill(&mut self, codes: &[PointCode], points: &[[f32; 4]]) {
        let Buckets { by_row, row_starts, by_channel, channel_starts, row_cursor, channel_cursor } = self;
        let kept_points = || {
            codes.iter().zip(points).filter_map(|(code, point)| match *code {
                PointCode::Kept { row, cell, slot } => Some((row as usize, cell, slot as usize, point[3])),
                _ => None,
            })
        };
        rayon::join(
            || {
                let entries = kept_points().map(|(row, cell, _, reflectance)| (row, RowEntry { cell, reflectance }));
                counting_sort(entries, row_starts, row_cursor, by_row);
            },
            || {
                let entries = kept_points().map(|(_, cell, slot, _)| (slot, cell));
                counting_sort(entries, channel_starts, channel_cursor, by_channel);
            },
        );
    }

    /// The points of rows `rows`, row by row, each row in file order.
    pub fn rows(&self, rows: Range<usize>) -> &[RowEntry] {
        &self.by_row[self.row_starts[rows.start]..self.row_starts[rows.end]]
    }

    /// The cells flagged in channel `channel`.
    pub fn channel(&self, channel: usize) -> &[u32] {
        &self.by_channel[self.channel_starts[channel]..self.channel_starts[channel + 1]]
    }
}

/// Stable counting sort of (key, value) pairs: afterwards `out[starts[k]..starts[k + 1]]`
/// holds the values of key k in input order. `starts` has one more entry than there are
/// keys, `cursor` one per key; `out` allocates only if it lacks capacity for the values.
fn counting_sort<T: Copy + Default>(
    entries: impl Iterator<Item = (usize, T)> + Clone,
    starts: &mut [usize],
    cursor: &mut [usize],
    out: &mut Vec<T>,
) {
    starts.fill(0);
    for (key, _) in entries.clone() {
        starts[key + 1] += 1;
    }
    for k in 1..starts.len() {
        starts[k] += starts[k - 1];
    }
    cursor.copy_from_slice(&starts[..cursor.len()]);
    out.clear();
    out.resize(starts[starts.len() - 1], T::default());
    for (key, value) in entries {
        out[cursor[key]] = value;
        cursor[key] += 1;
    }
}
