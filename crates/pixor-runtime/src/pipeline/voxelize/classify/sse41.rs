//! The SSE4.1 classification: four points a vector.

use std::arch::x86_64::*;

use pixor_config::OutOfRange;

use super::{classify_portable, ChunkOut, Grid, Tally, CHUNK, MAX_BANDS, PREFETCH_AHEAD};

/// Per mask of four lanes, the byte shuffle that packs those lanes' 32-bit values to the
/// front, in order.
const PACK: [[u8; 16]; 16] = {
    let mut table = [[0x80u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut to, mut lane) = (0, 0);
        while lane < 4 {
            if mask >> lane & 1 == 1 {
                let mut byte = 0;
                while byte < 4 {
                    table[mask][4 * to + byte] = (4 * lane + byte) as u8;
                    byte += 1;
                }
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// As [`classify_portable`], four points at a time (transposed so that each vector
/// holds one coordinate of four points), without branches on a point (a quad with no
/// point in the grid's x range stops after x, one with none kept after the tallies).
/// The lanes' bands come from compares of their cells with the inner band bounds (as
/// unsigned numbers: the sign bit flipped); a quad whose kept points share a band (all
/// but a few in a sweep) packs them to the front with one byte shuffle per column and
/// stores them whole, the others go lane by lane. The last `len % 4` points go by the
/// portable path. `out` is as [`super::classify_chunk`] checks it.
#[target_feature(enable = "sse4.1")]
pub(super) unsafe fn classify(grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let [x_min, y_min, z_min] = grid.origin;
    let (x_min, y_min, z_min) = (_mm_set1_ps(x_min), _mm_set1_ps(y_min), _mm_set1_ps(z_min));
    let (res_xy, res_z) = (_mm_set1_ps(grid.res_xy), _mm_set1_ps(grid.res_z));
    // Exact: axis sizes are at most 2^16 cells (the config's limit), far below 2^24.
    let (columns, rows, slices) = (
        _mm_set1_ps(grid.columns as f32),
        _mm_set1_ps(grid.rows as f32),
        _mm_set1_ps(grid.slices as f32),
    );
    let width = _mm_set1_epi32(grid.columns as i32);
    let (below, above) = (
        _mm_set1_epi32(grid.slices as i32),
        _mm_set1_epi32(grid.slices as i32 + 1),
    );
    let keep_outside_height = if grid.out_of_range == OutOfRange::Channels {
        0b1111
    } else {
        0
    };
    let zero = _mm_setzero_ps();
    let sign = _mm_set1_epi32(i32::MIN);
    let mut bounds = [_mm_setzero_si128(); MAX_BANDS];
    for (vector, &bound) in bounds.iter_mut().zip(out.inner_bounds) {
        *vector = _mm_xor_si128(_mm_set1_epi32(bound as i32), sign);
    }
    let inner = &bounds[..out.inner_bounds.len()];
    let mut fronts = [0usize; MAX_BANDS];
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
        let nan_if_non_finite = _mm_add_ps(
            _mm_add_ps(_mm_sub_ps(x, x), _mm_sub_ps(y, y)),
            _mm_add_ps(_mm_sub_ps(z, z), _mm_sub_ps(r, r)),
        );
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
        let cell = _mm_add_epi32(
            _mm_mullo_epi32(_mm_cvttps_epi32(ty), width),
            _mm_cvttps_epi32(tx),
        );
        let slot = _mm_blendv_epi8(_mm_cvttps_epi32(tz), below, _mm_castps_si128(z_low));
        let slot = _mm_blendv_epi8(slot, above, _mm_castps_si128(z_high));
        let keep = finite & in_grid & (in_height | keep_outside_height);
        tally.non_finite += (!finite & 0b1111).count_ones() as usize;
        tally.outside_grid += (finite & !in_grid & 0b1111).count_ones() as usize;
        tally.outside_height += (finite & in_grid & !in_height).count_ones() as usize;
        if keep == 0 {
            continue;
        }
        // Per lane, how many inner bounds its cell is at or past.
        let biased = _mm_xor_si128(cell, sign);
        let band = inner.iter().fold(_mm_setzero_si128(), |band, &bound| {
            _mm_add_epi32(
                band,
                _mm_add_epi32(_mm_cmpgt_epi32(bound, biased), _mm_set1_epi32(1)),
            )
        });
        let mut bands = [0u32; 4];
        // SAFETY: 16 writable bytes; the store needs no alignment.
        unsafe { _mm_storeu_si128(bands.as_mut_ptr().cast(), band) };
        let first_band = bands[keep.trailing_zeros() as usize];
        let same_band = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(
            band,
            _mm_set1_epi32(first_band as i32),
        )));
        if same_band & keep == keep {
            let at = first_band as usize * CHUNK + fronts[first_band as usize];
            // SAFETY: 16 bytes of the table; 4 entries from `at` are within the band's
            // stretch, as its front is at most the number of points before this quad.
            unsafe {
                let pack = _mm_loadu_si128(PACK[keep as usize].as_ptr().cast());
                _mm_storeu_si128(
                    out.cells.as_mut_ptr().add(at).cast(),
                    _mm_shuffle_epi8(cell, pack),
                );
                _mm_storeu_si128(
                    out.slots.as_mut_ptr().add(at).cast(),
                    _mm_shuffle_epi8(slot, pack),
                );
                _mm_storeu_si128(
                    out.reflectances.as_mut_ptr().add(at).cast(),
                    _mm_shuffle_epi8(_mm_castps_si128(r), pack),
                );
            }
            fronts[first_band as usize] += keep.count_ones() as usize;
        } else {
            let (mut cells, mut slots, mut reflectances) = ([0u32; 4], [0u32; 4], [0f32; 4]);
            // SAFETY: each array is 16 writable bytes; the stores need no alignment.
            unsafe {
                _mm_storeu_si128(cells.as_mut_ptr().cast(), cell);
                _mm_storeu_si128(slots.as_mut_ptr().cast(), slot);
                _mm_storeu_ps(reflectances.as_mut_ptr(), r);
            }
            for lane in (0..4).filter(|lane| keep >> lane & 1 == 1) {
                let band = bands[lane] as usize;
                let at = band * CHUNK + fronts[band];
                out.cells[at] = cells[lane];
                out.slots[at] = slots[lane];
                out.reflectances[at] = reflectances[lane];
                fronts[band] += 1;
            }
        }
    }
    out.counts.copy_from_slice(&fronts[..out.counts.len()]);
    tally.merge(classify_portable(grid, rest, out))
}
