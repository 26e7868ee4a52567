//! One input row's even pixels copied out, channel by channel: the input of a stride-2 1×1.

use super::{lanes_within, Grids, LANES};

/// For each input channel `c`, `out[c * stretch + j] = x[c][row][first + 2 j]` for
/// `j < count`, the pixels of `row` at and after column `first` one in two. The columns
/// read lie in the row: `first + 2 (count - 1) < grids.in_columns`.
///
/// # Safety
/// The CPU has AVX-512F, `x` holds `in_channels` planes of `grids`' input, `row` is one
/// of its rows, and `out` holds `in_channels` stretches of `stretch >= count` floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn even_pixels(
    x: &[f32],
    grids: Grids,
    row: usize,
    first: usize,
    count: usize,
    out: &mut [f32],
    stretch: usize,
) {
    use std::arch::x86_64::*;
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
    let evens = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let lanes = |n: isize| lanes_within(0, n);
    let row_end = grids.in_columns as isize;
    for c in 0..channels {
        let src = x.as_ptr().add(c * in_plane + row * grids.in_columns);
        let dst = out.as_mut_ptr().add(c * stretch);
        for j in (0..count).step_by(LANES) {
            let at = (first + 2 * j) as isize;
            // Masked-off lanes are never read: the addresses past the row's end are not touched.
            let lo = _mm512_maskz_loadu_ps(lanes(row_end - at), src.wrapping_offset(at));
            let hi = _mm512_maskz_loadu_ps(
                lanes(row_end - at - LANES as isize),
                src.wrapping_offset(at + LANES as isize),
            );
            let picked = _mm512_permutex2var_ps(lo, evens, hi);
            _mm512_mask_storeu_ps(dst.add(j), lanes((count - j) as isize), picked);
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub(super) unsafe fn even_pixels(
    _: &[f32],
    _: Grids,
    _: usize,
    _: usize,
    _: usize,
    _: &mut [f32],
    _: usize,
) {
    unreachable!("cpu_has_avx512() is false off x86_64")
}
