//! Gathering one band's columns: through per-cell accumulators, or a cell-to-column table.

use super::super::classify::ChunkKept;
use super::{Accumulator, ColumnSet, Entry};

/// Per band: its index, its first cell, its slice of the per-cell `scratch`, its set.
pub(super) fn split_by<'a, T>(
    scratch: &'a mut [T],
    bounds: &[u32],
    sets: &'a mut [ColumnSet],
) -> Vec<(usize, u32, &'a mut [T], &'a mut ColumnSet)> {
    let mut rest = &mut scratch[..bounds[bounds.len() - 1] as usize];
    let mut jobs = Vec::with_capacity(sets.len());
    for (band, (bound, set)) in bounds.windows(2).zip(sets).enumerate() {
        let (mine, tail) = std::mem::take(&mut rest).split_at_mut((bound[1] - bound[0]) as usize);
        rest = tail;
        jobs.push((band, bound[0], mine, set));
    }
    jobs
}

/// One band's columns through the per-cell accumulators: its kept points (cells in
/// `first..first + scratch.len()`), chunk after chunk in file order. `scratch` is zero on
/// entry and on return; `set` has room for a column per kept point, `new_cells` one more.
pub(super) fn accumulate_band<'a>(
    band: impl Iterator<Item = ChunkKept<'a>>,
    first: u32,
    scratch: &mut [Accumulator],
    set: &mut ColumnSet,
    count_shift: u32,
) {
    let one = 1u64 << count_shift;
    let new_cells = &mut set.new_cells;
    let mut next = 0usize;
    for chunk in band {
        for ((&cell, &slot), &reflectance) in
            chunk.cells.iter().zip(chunk.slots).zip(chunk.reflectances)
        {
            let column = &mut scratch[(cell - first) as usize];
            let word = column.flags_and_count;
            // Written whatever the cell; only a cell seen for the first time moves on.
            new_cells[next] = cell;
            next += usize::from(word == 0);
            column.flags_and_count = (word | 1 << slot) + one;
            column.sum += f64::from(reflectance);
        }
    }
    for (entry, &cell) in set.entries.iter_mut().zip(&new_cells[..next]) {
        let column = std::mem::take(&mut scratch[(cell - first) as usize]);
        *entry = Entry {
            sum: column.sum,
            mask: column.flags_and_count & (one - 1),
            count: (column.flags_and_count >> count_shift) as u32,
            cell,
        };
    }
    set.len = next;
}

/// One band's columns through the cell-to-column table: its kept points (cells in
/// `first..first + table.len()`), chunk after chunk in file order. `table` is the band's
/// slice of the table, zero on entry and on return; `set` has room for a column per
/// kept point.
pub(super) fn gather_band<'a>(
    band: impl Iterator<Item = ChunkKept<'a>>,
    first: u32,
    table: &mut [u32],
    set: &mut ColumnSet,
    words: usize,
) {
    let mut next = 0usize;
    let entries = &mut set.entries;
    for chunk in band {
        for ((&cell, &slot), &reflectance) in
            chunk.cells.iter().zip(chunk.slots).zip(chunk.reflectances)
        {
            let entry = &mut table[(cell - first) as usize];
            if *entry == 0 {
                entries[next] = Entry {
                    sum: 0.0,
                    mask: 0,
                    count: 0,
                    cell,
                };
                if words > 1 {
                    set.masks[next * words..(next + 1) * words].fill(0);
                }
                next += 1;
                *entry = next as u32;
            }
            let index = *entry as usize - 1;
            let column = &mut entries[index];
            column.sum += f64::from(reflectance);
            column.count += 1;
            if words == 1 {
                column.mask |= 1 << slot;
            } else {
                set.masks[index * words + slot as usize / 64] |= 1 << (slot % 64);
            }
        }
    }
    set.len = next;
    for column in &set.entries[..next] {
        table[(column.cell - first) as usize] = 0;
    }
}
