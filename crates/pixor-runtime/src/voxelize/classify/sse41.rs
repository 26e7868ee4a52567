//! The SSE4.1 classification: four points a vector.

use std::arch::x86_64::*;

use pixor_config::OutOfRange;

use super::{band_of, classify_portable, ChunkOut, Grid, Tally, CHUNK, PREFETCH_AHEAD};

/// As [`classify_portable`], four points at a time (transposed so that each vector
/// holds one coordinate of four points), without branches on a point (a quad with no
/// point in the grid's x range stops after x); the last `len % 4` points by the
/// portable path. `out` is as [`super::classify_chunk_with`] checks it.
#[target_feature(enable = "sse4.1")]
pub(super) unsafe fn classify(grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let [x_min, y_min, z_min] = grid.origin;
    let (x_min, y_min, z_min) = (_mm_set1_ps(x_min), _mm_set1_ps(y_min), _mm_set1_ps(z_min));
    let (res_xy, res_z) = (_mm_set1_ps(grid.res_xy), _mm_set1_ps(grid.res_z));
    // Exact: axis sizes are at most 2^16 cells (the config's limit), far below 2^24.
    let (columns, rows, slices) = (_mm_set1_ps(grid.columns as f32), _mm_set1_ps(grid.rows as f32), _mm_set1_ps(grid.slices as f32));
    let width = _mm_set1_epi32(grid.columns as i32);
    let (below, above) = (_mm_set1_epi32(grid.slices as i32), _mm_set1_epi32(grid.slices as i32 + 1));
    let keep_outside_height = if grid.out_of_range == OutOfRange::Channels { 0b1111 } else { 0 };
    let zero = _mm_setzero_ps();
    let mut tally = Tally::default();
    let quads = points.chunks_exact(4);
    let rest = quads.remainder();
    for quad in quads {
        // See PREFETCH_AHEAD; a quad is one cache line of points (or two halves).
        _mm_prefetch::<_MM_HINT_T0>(quad.as_ptr().wrapping_add(PREFETCH_AHEAD).cast());
        // SAFETY: each [f32; 4] is 16 readable bytes; the loads need no alignment.
        let load = |i: usize| unsafe { _mm_loadu_ps(quad[i].as_ptr()) };
        let (mut x, mut y, mut z, mut r) = (load(0), load(1), load(2), load(3));
        _MM_TRANSPOSE4_PS(&mut x, &mut y, &mut z, &mut r);
        // v - v is 0 for a finite v and NaN otherwise; NaN propagates through the sum.
        let nan_if_non_finite = _mm_add_ps(_mm_add_ps(_mm_sub_ps(x, x), _mm_sub_ps(y, y)), _mm_add_ps(_mm_sub_ps(z, z), _mm_sub_ps(r, r)));
        let finite = _mm_movemask_ps(_mm_cmpeq_ps(nan_if_non_finite, zero));
        let tx = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(x, x_min), res_xy));
        let in_x = _mm_and_ps(_mm_cmpge_ps(tx, zero), _mm_cmplt_ps(tx, columns));
        if finite & _mm_movemask_ps(in_x) == 0 {
            // As in the AVX-512 path: no lane within the grid's x range, none kept.
            tally.non_finite += (!finite & 0b1111).count_ones() as usize;
            tally.outside_grid += finite.count_ones() as usize;
            continue;
        }
        let ty = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(y, y_min), res_xy));
        let tz = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(z, z_min), res_z));
        let in_y = _mm_and_ps(_mm_cmpge_ps(ty, zero), _mm_cmplt_ps(ty, rows));
        let in_grid = _mm_movemask_ps(_mm_and_ps(in_x, in_y));
        let z_low = _mm_cmplt_ps(tz, zero);
        let z_high = _mm_cmpge_ps(tz, slices);
        let in_height = !_mm_movemask_ps(_mm_or_ps(z_low, z_high)) & 0b1111;
        // Indices of lanes known to be in range; garbage (but harmless) otherwise.
        let cell = _mm_add_epi32(_mm_mullo_epi32(_mm_cvttps_epi32(ty), width), _mm_cvttps_epi32(tx));
        let slot = _mm_blendv_epi8(_mm_cvttps_epi32(tz), below, _mm_castps_si128(z_low));
        let slot = _mm_blendv_epi8(slot, above, _mm_castps_si128(z_high));
        let keep = finite & in_grid & (in_height | keep_outside_height);
        tally.non_finite += (!finite & 0b1111).count_ones() as usize;
        tally.outside_grid += (finite & !in_grid & 0b1111).count_ones() as usize;
        tally.outside_height += (finite & in_grid & !in_height).count_ones() as usize;
        let (mut cells, mut slots, mut reflectances) = ([0u32; 4], [0u32; 4], [0f32; 4]);
        // SAFETY: each array is 16 writable bytes; the stores need no alignment.
        unsafe {
            _mm_storeu_si128(cells.as_mut_ptr().cast(), cell);
            _mm_storeu_si128(slots.as_mut_ptr().cast(), slot);
            _mm_storeu_ps(reflectances.as_mut_ptr(), r);
        }
        for lane in 0..4 {
            // Written whatever the point; only a kept one moves its band's front on. In
            // bounds: a band's count never passes the index of the point being classified.
            let band = band_of(cells[lane], out.inner_bounds);
            let at = band * CHUNK + out.counts[band];
            out.cells[at] = cells[lane];
            out.slots[at] = slots[lane];
            out.reflectances[at] = reflectances[lane];
            out.counts[band] += ((keep >> lane) & 1) as usize;
        }
    }
    tally.merge(classify_portable(grid, rest, out))
}
