//! One input row's even pixels copied out, channel by channel: the input of a stride-2 1×1.

use super::Grids;
use crate::kernels::simd::{Lanes, Simd};

/// For each input channel `c`, `out[c * stretch + j] = x[c][row][first + 2 j]` for
/// `j < count`, the pixels of `row` at and after column `first` one in two. The columns
/// read lie in the row: `first + 2 (count - 1) < grids.in_columns`.
///
/// # Safety
/// Runs inside [`crate::kernels::simd::dispatch`] for `S`; `x` holds `in_channels`
/// planes of `grids`' input and `out` `in_channels` stretches of `stretch >= count` floats.
#[inline(always)]
pub(super) unsafe fn even_pixels<S: Simd>(
    x: &[f32],
    grids: Grids,
    row: usize,
    first: usize,
    count: usize,
    out: &mut [f32],
    stretch: usize,
) {
    let in_plane = grids.in_rows * grids.in_columns;
    let channels = x.len() / in_plane;
    assert!(
        row < grids.in_rows && count <= stretch && out.len() >= channels * stretch,
        "subsample: row {row} of {grids:?}, {count} pixels into stretches of {stretch}"
    );
    assert!(
        count == 0 || first + 2 * (count - 1) < grids.in_columns,
        "subsample: pixels {first}.. two apart past a row of {}",
        grids.in_columns
    );
    let lanes = S::LANES;
    let row_end = grids.in_columns as isize;
    for c in 0..channels {
        let src = x.as_ptr().add(c * in_plane + row * grids.in_columns);
        let dst = out.as_mut_ptr().add(c * stretch);
        for j in (0..count).step_by(lanes) {
            let at = (first + 2 * j) as isize;
            // Lanes outside a part are never read: the addresses past the row's end are
            // not touched.
            let lo = S::part(Lanes::within(at, row_end, lanes));
            let lo = S::load_part(src.wrapping_offset(at), lo);
            let hi = S::part(Lanes::within(at + lanes as isize, row_end, lanes));
            let hi = S::load_part(src.wrapping_offset(at + lanes as isize), hi);
            let part = S::part(Lanes::within(0, (count - j) as isize, lanes));
            S::store_part(dst.add(j), part, S::even(lo, hi));
        }
    }
}
