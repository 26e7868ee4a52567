//! Classifying a frame's points in parallel: the kept ones, compacted, and counts of the rest.
//!
//! Each chunk of points writes its kept points, in file order, to the front of its own
//! stretch of the output. On x86-64 with SSE4.1 four points are transposed into one
//! vector per coordinate, so that one subtract, one divide and one floor per axis give
//! four points' indices, with the same IEEE results as the scalar [`Grid::classify`];
//! that path has no branch on whether a point is kept (half a KITTI sweep lies behind
//! the sensor, in no predictable pattern). The scalar classification is the portable
//! path and the definition the SSE path is tested against.

use rayon::prelude::*;

use super::grid::{Grid, PointCode};

/// Points classified per rayon task; below this, splitting costs more than it saves.
pub(super) const CHUNK: usize = 4096;

/// A point that marks a flag plane and counts in its column's mean.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct KeptPoint {
    pub cell: u32,
    pub slot: u32,
    pub reflectance: f32,
}

/// Counts of the points that are not simply kept in a height slice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Tally {
    pub non_finite: usize,
    pub outside_grid: usize,
    pub outside_height: usize,
}

impl Tally {
    fn merge(self, other: Self) -> Self {
        Tally {
            non_finite: self.non_finite + other.non_finite,
            outside_grid: self.outside_grid + other.outside_grid,
            outside_height: self.outside_height + other.outside_height,
        }
    }
}

/// Classifies `points` chunk by chunk of [`CHUNK`]: chunk i's kept points go to the
/// front of `kept[i * CHUNK..]` (as long as `points`), their number to `kept_per_chunk[i]`.
pub(super) fn classify_all(grid: &Grid, points: &[[f32; 4]], kept: &mut [KeptPoint], kept_per_chunk: &mut [usize]) -> Tally {
    kept.par_chunks_mut(CHUNK)
        .zip(points.par_chunks(CHUNK))
        .zip(kept_per_chunk.par_iter_mut())
        .map(|((kept, points), count)| {
            let (tally, n) = classify_chunk(grid, points, kept);
            *count = n;
            tally
        })
        .reduce(Tally::default, Tally::merge)
}

/// The kept points of `points` to the front of `kept` (as long as `points`); their count.
fn classify_chunk(grid: &Grid, points: &[[f32; 4]], kept: &mut [KeptPoint]) -> (Tally, usize) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("sse4.1") {
        // SAFETY: the CPU supports SSE4.1 (checked just above), the callee's only requirement.
        return unsafe { sse41::classify_chunk(grid, points, kept) };
    }
    classify_chunk_portable(grid, points, kept)
}

fn classify_chunk_portable(grid: &Grid, points: &[[f32; 4]], kept: &mut [KeptPoint]) -> (Tally, usize) {
    assert!(kept.len() >= points.len(), "a chunk's output holds one entry per point");
    let mut tally = Tally::default();
    let mut n = 0;
    for point in points {
        match grid.classify(point) {
            PointCode::Kept { cell, slot } => {
                tally.outside_height += usize::from(slot as usize >= grid.slices);
                kept[n] = KeptPoint { cell, slot, reflectance: point[3] };
                n += 1;
            }
            PointCode::NonFinite => tally.non_finite += 1,
            PointCode::OutsideGrid => tally.outside_grid += 1,
            PointCode::DroppedHeight => tally.outside_height += 1,
        }
    }
    (tally, n)
}

#[cfg(target_arch = "x86_64")]
mod sse41 {
    use std::arch::x86_64::*;

    use pixor_config::OutOfRange;

    use super::*;

    /// As [`classify_chunk_portable`], four points at a time (transposed so that each
    /// vector holds one coordinate of four points), without branches; the last
    /// `len % 4` points by the portable path.
    #[target_feature(enable = "sse4.1")]
    pub(super) unsafe fn classify_chunk(grid: &Grid, points: &[[f32; 4]], kept: &mut [KeptPoint]) -> (Tally, usize) {
        assert!(kept.len() >= points.len(), "a chunk's output holds one entry per point");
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
        let mut n = 0;
        let quads = points.chunks_exact(4);
        let rest = quads.remainder();
        for quad in quads {
            // SAFETY: each [f32; 4] is 16 readable bytes; the loads need no alignment.
            let load = |i: usize| unsafe { _mm_loadu_ps(quad[i].as_ptr()) };
            let (mut x, mut y, mut z, mut r) = (load(0), load(1), load(2), load(3));
            _MM_TRANSPOSE4_PS(&mut x, &mut y, &mut z, &mut r);
            // v - v is 0 for a finite v and NaN otherwise; NaN propagates through the sum.
            let nan_if_non_finite = _mm_add_ps(_mm_add_ps(_mm_sub_ps(x, x), _mm_sub_ps(y, y)), _mm_add_ps(_mm_sub_ps(z, z), _mm_sub_ps(r, r)));
            let finite = _mm_movemask_ps(_mm_cmpeq_ps(nan_if_non_finite, zero));
            let tx = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(x, x_min), res_xy));
            let ty = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(y, y_min), res_xy));
            let tz = _mm_floor_ps(_mm_div_ps(_mm_sub_ps(z, z_min), res_z));
            let in_x = _mm_and_ps(_mm_cmpge_ps(tx, zero), _mm_cmplt_ps(tx, columns));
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
                // Written whatever the point; only a kept one moves the front on. In
                // bounds: n never passes the index of the point being classified.
                kept[n] = KeptPoint { cell: cells[lane], slot: slots[lane], reflectance: reflectances[lane] };
                n += ((keep >> lane) & 1) as usize;
            }
        }
        // In bounds: n is at most the number of points classified so far.
        let (rest_tally, rest_kept) = classify_chunk_portable(grid, rest, &mut kept[n..n + rest.len()]);
        (tally.merge(rest_tally), n + rest_kept)
    }
}

#[cfg(test)]
mod tests {
    use pixor_config::OutOfRange;

    use super::*;

    /// 32 × 32 cells of 0.1 m with KITTI's 35 height slices.
    fn grid(out_of_range: OutOfRange) -> Grid {
        Grid { columns: 32, rows: 32, slices: 35, origin: [0.0, -1.6, -2.5], res_xy: 0.1, res_z: 0.1, out_of_range }
    }

    /// The next float up (`f32::next_up` is stable only from Rust 1.86).
    fn next_up(v: f32) -> f32 {
        match v {
            _ if v.is_nan() || v == f32::INFINITY => v,
            _ if v == 0.0 => f32::from_bits(1),
            _ if v > 0.0 => f32::from_bits(v.to_bits() + 1),
            _ => f32::from_bits(v.to_bits() - 1),
        }
    }

    /// Values on and next to every cell border of an axis, and the special floats.
    fn axis_values(lo: f32, res: f32, cells: usize) -> Vec<f32> {
        let mut v = vec![0.0, -0.0, f32::MIN_POSITIVE, 1e-45, -1e-45, f32::MAX, f32::MIN, 3e38, -3e38, f32::INFINITY, f32::NEG_INFINITY, f32::NAN];
        for k in -2..=cells as i32 + 2 {
            let border = lo + k as f32 * res;
            v.extend([border, next_up(border), -next_up(-border)]);
        }
        v
    }

    /// A cloud crossing every border, with every kind of special value in every coordinate.
    fn hard_cloud(grid: &Grid) -> Vec<[f32; 4]> {
        let xs = axis_values(grid.origin[0], grid.res_xy, grid.columns);
        let ys = axis_values(grid.origin[1], grid.res_xy, grid.rows);
        let zs = axis_values(grid.origin[2], grid.res_z, grid.slices);
        let reflectances = [0.5, 0.0, -0.0, 1e-45, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3e38];
        let mut points = Vec::new();
        for (i, &x) in xs.iter().enumerate() {
            for (j, &y) in ys.iter().enumerate() {
                points.push([x, y, zs[(i * 7 + j * 3) % zs.len()], reflectances[(i + 3 * j) % reflectances.len()]]);
            }
        }
        points.extend(zs.iter().map(|&z| [1.05, 0.05, z, 0.5]));
        // Finite values whose quotients pass 2^31, where a float-to-int conversion saturates.
        for big in [1e9f32, -1e9, 1e10, -1e10, 2.2e9, 3e38] {
            points.extend([[big, 0.05, 0.0, 0.5], [1.05, big, 0.0, 0.5], [1.05, 0.05, big, 0.5]]);
        }
        points
    }

    #[test]
    fn the_sse_path_keeps_what_the_scalar_definition_keeps() {
        #[cfg(target_arch = "x86_64")]
        assert!(std::arch::is_x86_feature_detected!("sse4.1"), "this test is meant to run where the SSE4.1 path exists");
        for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
            let grid = grid(out_of_range);
            let points = hard_cloud(&grid);
            let mut expected = vec![KeptPoint::default(); points.len()];
            let (expected_tally, expected_kept) = classify_chunk_portable(&grid, &points, &mut expected);
            #[cfg(target_arch = "x86_64")]
            {
                let mut kept = vec![KeptPoint::default(); points.len()];
                // SAFETY: SSE4.1 is present (asserted above).
                let (tally, n) = unsafe { sse41::classify_chunk(&grid, &points, &mut kept) };
                assert_eq!(tally, expected_tally, "{out_of_range:?}");
                assert_eq!(kept[..n], expected[..expected_kept], "{out_of_range:?}");
            }
            assert!(expected_kept > 1000 && expected_tally.outside_grid > 1000 && expected_tally.non_finite > 1000 && expected_tally.outside_height > 10, "{expected_tally:?}");
        }
    }

    #[test]
    fn chunks_keep_their_points_at_the_front_of_their_stretch() {
        let grid = grid(OutOfRange::Channels);
        let points = hard_cloud(&grid);
        let mut kept = vec![KeptPoint::default(); points.len()];
        let mut counts = vec![0; points.len().div_ceil(CHUNK)];
        let tally = classify_all(&grid, &points, &mut kept, &mut counts);
        let mut expected_tally = Tally::default();
        for (c, (chunk, &count)) in points.chunks(CHUNK).zip(&counts).enumerate() {
            let mut reference = vec![KeptPoint::default(); chunk.len()];
            let (t, n) = classify_chunk_portable(&grid, chunk, &mut reference);
            assert_eq!(count, n, "chunk {c}");
            assert_eq!(kept[c * CHUNK..c * CHUNK + n], reference[..n], "chunk {c}");
            expected_tally = expected_tally.merge(t);
        }
        assert!(counts.len() > 2, "the cloud spans several chunks");
        assert_eq!(tally, expected_tally);
    }
}
