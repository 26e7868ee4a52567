//! The AVX-512 classification: sixteen points a vector, kept lanes compressed to the front.

use std::arch::x86_64::*;

use pixor_config::OutOfRange;

use super::{classify_portable, ChunkOut, Grid, Tally, CHUNK, MAX_BANDS, PREFETCH_AHEAD};

/// As [`classify_portable`], sixteen points at a time, without branches on a point: four
/// loads of four points are transposed into x, y, z and reflectance vectors by two rounds
/// of permutes, and each output column receives the kept lanes, compressed, by one store.
/// A lane's band comes from unsigned compares of its cell with the inner band bounds. A
/// block with no point in the grid's x range stops after x, and a band the block keeps
/// no point in is not written (a sweep's consecutive points rarely change band). The
/// last `len % 16` points go by the portable path. `out` is as
/// [`super::classify_chunk`] checks it.
#[target_feature(enable = "avx512f,popcnt")]
pub(super) unsafe fn classify(grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let [x_min, y_min, z_min] = grid.origin;
    let (x_min, y_min, z_min) = (
        _mm512_set1_ps(x_min),
        _mm512_set1_ps(y_min),
        _mm512_set1_ps(z_min),
    );
    let (res_xy, res_z) = (_mm512_set1_ps(grid.res_xy), _mm512_set1_ps(grid.res_z));
    // Exact: axis sizes are at most 2^16 cells (the config's limit), far below 2^24.
    let (columns, rows, slices) = (
        _mm512_set1_ps(grid.columns as f32),
        _mm512_set1_ps(grid.rows as f32),
        _mm512_set1_ps(grid.slices as f32),
    );
    let width = _mm512_set1_epi32(grid.columns as i32);
    let (below, above) = (
        _mm512_set1_epi32(grid.slices as i32),
        _mm512_set1_epi32(grid.slices as i32 + 1),
    );
    let keep_outside_height: u16 = if grid.out_of_range == OutOfRange::Channels {
        u16::MAX
    } else {
        0
    };
    let zero = _mm512_setzero_ps();
    // Of two registers holding points 0-3 and 4-7: lanes 0-7 get their x (y), 8-15 their y (r).
    let pick_xy = _mm512_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28, 1, 5, 9, 13, 17, 21, 25, 29);
    let pick_zr = _mm512_setr_epi32(2, 6, 10, 14, 18, 22, 26, 30, 3, 7, 11, 15, 19, 23, 27, 31);
    const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
    let mut bounds = [_mm512_setzero_si512(); MAX_BANDS];
    for (vector, &bound) in bounds.iter_mut().zip(out.inner_bounds) {
        *vector = _mm512_set1_epi32(bound as i32);
    }
    let inner = &bounds[..out.inner_bounds.len()];
    let mut fronts = [0usize; MAX_BANDS];
    let mut tally = Tally::default();
    let blocks = points.chunks_exact(16);
    let rest = blocks.remainder();
    for block in blocks {
        let p = block.as_ptr().cast::<f32>();
        // See PREFETCH_AHEAD; a block is four cache lines of points.
        for line in 0..4 {
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(4 * PREFETCH_AHEAD + 16 * line).cast());
        }
        // SAFETY: a block is 16 points, 64 readable floats; the loads need no alignment.
        let (v0, v1, v2, v3) = unsafe {
            (
                _mm512_loadu_ps(p),
                _mm512_loadu_ps(p.add(16)),
                _mm512_loadu_ps(p.add(32)),
                _mm512_loadu_ps(p.add(48)),
            )
        };
        let (xy_lo, zr_lo) = (
            _mm512_permutex2var_ps(v0, pick_xy, v1),
            _mm512_permutex2var_ps(v0, pick_zr, v1),
        );
        let (xy_hi, zr_hi) = (
            _mm512_permutex2var_ps(v2, pick_xy, v3),
            _mm512_permutex2var_ps(v2, pick_zr, v3),
        );
        // The first two 128-bit lanes of each, then the last two.
        let x = _mm512_shuffle_f32x4::<0b01_00_01_00>(xy_lo, xy_hi);
        let y = _mm512_shuffle_f32x4::<0b11_10_11_10>(xy_lo, xy_hi);
        let z = _mm512_shuffle_f32x4::<0b01_00_01_00>(zr_lo, zr_hi);
        let r = _mm512_shuffle_f32x4::<0b11_10_11_10>(zr_lo, zr_hi);
        // v - v is 0 for a finite v and NaN otherwise; NaN propagates through the sum.
        let nan_if_non_finite = _mm512_add_ps(
            _mm512_add_ps(_mm512_sub_ps(x, x), _mm512_sub_ps(y, y)),
            _mm512_add_ps(_mm512_sub_ps(z, z), _mm512_sub_ps(r, r)),
        );
        let finite = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(nan_if_non_finite, zero);
        let tx = _mm512_roundscale_ps::<FLOOR>(_mm512_div_ps(_mm512_sub_ps(x, x_min), res_xy));
        let in_x = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(tx, zero)
            & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(tx, columns);
        if finite & in_x == 0 {
            // No lane within the grid's x range, so none kept: about half the blocks of a
            // sweep, whose points behind the sensor come in long runs.
            tally.non_finite += (!finite).count_ones() as usize;
            tally.outside_grid += finite.count_ones() as usize;
            continue;
        }
        let ty = _mm512_roundscale_ps::<FLOOR>(_mm512_div_ps(_mm512_sub_ps(y, y_min), res_xy));
        let tz = _mm512_roundscale_ps::<FLOOR>(_mm512_div_ps(_mm512_sub_ps(z, z_min), res_z));
        let in_y =
            _mm512_cmp_ps_mask::<_CMP_GE_OQ>(ty, zero) & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(ty, rows);
        let in_grid = in_x & in_y;
        let z_low = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(tz, zero);
        let z_high = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(tz, slices);
        let in_height = !(z_low | z_high);
        // Indices of lanes known to be in range; garbage (but never stored) otherwise.
        let cell = _mm512_add_epi32(
            _mm512_mullo_epi32(_mm512_cvttps_epi32(ty), width),
            _mm512_cvttps_epi32(tx),
        );
        let slot = _mm512_mask_blend_epi32(z_low, _mm512_cvttps_epi32(tz), below);
        let slot = _mm512_mask_blend_epi32(z_high, slot, above);
        let keep = finite & in_grid & (in_height | keep_outside_height);
        tally.non_finite += (!finite).count_ones() as usize;
        tally.outside_grid += (finite & !in_grid).count_ones() as usize;
        tally.outside_height += (finite & in_grid & !in_height).count_ones() as usize;
        // Per band, its kept lanes packed to the front and stored whole (compressing to
        // memory is far slower): the lanes past them are overwritten by the next block
        // or left unread.
        let mut unassigned = keep;
        for (band, front) in fronts.iter_mut().enumerate().take(inner.len() + 1) {
            let lanes = match inner.get(band) {
                Some(&bound) => {
                    let past = _mm512_cmpge_epu32_mask(cell, bound);
                    let lanes = unassigned & !past;
                    unassigned &= past;
                    lanes
                }
                None => unassigned,
            };
            if lanes == 0 {
                continue;
            }
            let at = band * CHUNK + *front;
            // SAFETY: 16 entries from `at` are within the band's stretch of CHUNK, as its
            // front is at most the number of points before this block, and the block's
            // 16 are within the chunk's at most CHUNK points.
            unsafe {
                _mm512_storeu_si512(
                    out.cells.as_mut_ptr().add(at).cast(),
                    _mm512_maskz_compress_epi32(lanes, cell),
                );
                _mm512_storeu_si512(
                    out.slots.as_mut_ptr().add(at).cast(),
                    _mm512_maskz_compress_epi32(lanes, slot),
                );
                _mm512_storeu_ps(
                    out.reflectances.as_mut_ptr().add(at),
                    _mm512_maskz_compress_ps(lanes, r),
                );
            }
            *front += lanes.count_ones() as usize;
        }
    }
    out.counts.copy_from_slice(&fronts[..out.counts.len()]);
    tally.merge(classify_portable(grid, rest, out))
}
