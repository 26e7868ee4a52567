//! The classification on a vector unit: a vector of points at a time, kept lanes left-packed.

use pixor_config::OutOfRange;

use super::{classify_portable, ChunkOut, Grid, Tally, CHUNK, MAX_BANDS, PREFETCH_AHEAD};
use crate::kernels::simd::{Simd, WithSimd};

/// One chunk's classification, run by `dispatch` on a kernel path.
pub(super) struct Classify<'a> {
    pub grid: &'a Grid,
    pub points: &'a [[f32; 4]],
    pub out: ChunkOut<'a>,
}

impl WithSimd for Classify<'_> {
    type Output = Tally;

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) -> Tally {
        // SAFETY: `dispatch` runs this for `S`; `out` is as `classify_chunk` checks it.
        unsafe { classify::<S>(self.grid, self.points, self.out) }
    }
}

/// As [`classify_portable`], `S::LANES` points at a time, without branches on a point:
/// the points are loaded as one vector per coordinate, and each output column receives a
/// band's kept lanes, left-packed, by one store. A lane's band comes from unsigned
/// compares of its cell with the inner band bounds. A vector with no point in the grid's
/// x range stops after x, and a band the vector keeps no point in is not written (a
/// sweep's consecutive points rarely change band). The last `len % LANES` points go by
/// the portable path.
///
/// # Safety
/// Runs inside `dispatch` for `S`; `out` holds a stretch of [`CHUNK`] per band and
/// `points` at most [`CHUNK`] points.
#[inline(always)]
unsafe fn classify<S: Simd>(grid: &Grid, points: &[[f32; 4]], out: ChunkOut) -> Tally {
    let lanes = S::LANES;
    let all: u32 = if lanes >= 32 {
        u32::MAX
    } else {
        (1 << lanes) - 1
    };
    let [x_min, y_min, z_min] = grid.origin.map(|v| S::splat(v));
    let (res_xy, res_z) = (S::splat(grid.res_xy), S::splat(grid.res_z));
    // Exact: axis sizes are at most 2^16 cells (the config's limit), far below 2^24.
    let (columns, rows, slices) = (
        S::splat(grid.columns as f32),
        S::splat(grid.rows as f32),
        S::splat(grid.slices as f32),
    );
    let width = S::splat_i(grid.columns as i32);
    let (below, above) = (
        S::splat_i(grid.slices as i32),
        S::splat_i(grid.slices as i32 + 1),
    );
    let keep_outside_height = if grid.out_of_range == OutOfRange::Channels {
        all
    } else {
        0
    };
    let zero = S::zero();
    let inner = out.inner_bounds;
    let mut fronts = [0usize; MAX_BANDS];
    let mut tally = Tally::default();
    let blocks = points.chunks_exact(lanes);
    let rest = blocks.remainder();
    for block in blocks {
        let p = block.as_ptr();
        // See PREFETCH_AHEAD; a point is 16 bytes, a line 64.
        for line in 0..lanes.div_ceil(4) {
            S::prefetch(p.wrapping_add(PREFETCH_AHEAD + 4 * line).cast());
        }
        // A block is `lanes` points, `4 lanes` readable floats.
        let [x, y, z, r] = S::load_points(p);
        // v - v is 0 for a finite v and NaN otherwise; NaN propagates through the sum.
        let nan_if_non_finite = S::add(
            S::add(S::sub(x, x), S::sub(y, y)),
            S::add(S::sub(z, z), S::sub(r, r)),
        );
        let finite = S::bits(S::eq(nan_if_non_finite, zero));
        let tx = S::floor(S::div(S::sub(x, x_min), res_xy));
        let in_x = S::bits(S::and(S::ge(tx, zero), S::lt(tx, columns)));
        if finite & in_x == 0 {
            // No lane within the grid's x range, so none kept: about half the blocks of a
            // sweep, whose points behind the sensor come in long runs.
            tally.non_finite += (!finite & all).count_ones() as usize;
            tally.outside_grid += finite.count_ones() as usize;
            continue;
        }
        let ty = S::floor(S::div(S::sub(y, y_min), res_xy));
        let tz = S::floor(S::div(S::sub(z, z_min), res_z));
        let in_y = S::bits(S::and(S::ge(ty, zero), S::lt(ty, rows)));
        let in_grid = in_x & in_y;
        let z_low = S::lt(tz, zero);
        let z_high = S::ge(tz, slices);
        let in_height = !S::bits(S::or(z_low, z_high)) & all;
        // Indices of lanes known to be in range; garbage (but never stored) otherwise.
        let cell = S::mul_add_i(S::to_i(ty), width, S::to_i(tx));
        let slot = S::select_i(z_low, S::to_i(tz), below);
        let slot = S::select_i(z_high, slot, above);
        let keep = finite & in_grid & (in_height | keep_outside_height);
        tally.non_finite += (!finite & all).count_ones() as usize;
        tally.outside_grid += (finite & !in_grid & all).count_ones() as usize;
        tally.outside_height += (finite & in_grid & !in_height).count_ones() as usize;
        // Per band, its kept lanes packed to the front and stored whole: the lanes past
        // them are overwritten by the next block or left unread.
        let mut unassigned = keep;
        for (band, front) in fronts.iter_mut().enumerate().take(inner.len() + 1) {
            if unassigned == 0 {
                break;
            }
            let lanes_here = match inner.get(band) {
                Some(&bound) => {
                    let past = S::ge_u32(cell, bound);
                    let here = unassigned & !past;
                    unassigned &= past;
                    here
                }
                None => unassigned,
            };
            if lanes_here == 0 {
                continue;
            }
            let at = band * CHUNK + *front;
            // `lanes` entries from `at` are within the band's stretch of CHUNK, as its
            // front is at most the number of points before this block, and the block's
            // are within the chunk's at most CHUNK points.
            S::compress_store_i(out.cells.as_mut_ptr().add(at), lanes_here, cell);
            S::compress_store_i(out.slots.as_mut_ptr().add(at), lanes_here, slot);
            S::compress_store_f(out.reflectances.as_mut_ptr().add(at), lanes_here, r);
            *front += lanes_here.count_ones() as usize;
        }
    }
    out.counts.copy_from_slice(&fronts[..out.counts.len()]);
    tally.merge(classify_portable(grid, rest, out))
}
