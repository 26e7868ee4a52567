//! The stem's multiply-accumulate: for each (input channel, value), a row of weights into a cell's outputs.
//!
//! This is where the stem spends its time (the second layer reads 32 channels over nine
//! taps at every cell within two of a point, some 20% of a KITTI sweep's grid). Written
//! once over [`Simd`]: a cell's outputs stay in registers through a tap's inputs, in up
//! to four sets of sums that take the inputs in turn and are added at the end (one set
//! would chain every multiply-add of a cell on the one before it). Widths that are not a
//! whole number of vectors, or wider than eight, take the scalar definition,
//! [`accumulate_portable`]. The paths round differently (fused or not, summed in
//! another order), within the tolerances `pixor verify` checks the stem with.

use crate::kernels::simd::Simd;

/// The definition: `acc[o] += Σ_c value_c × block[c * out + o]` over the `(c, value)`
/// pairs of `input`, in order, unfused. `block` holds `out = acc.len()` weights per
/// input channel.
#[inline]
pub(crate) fn accumulate_portable(
    block: &[f32],
    input: impl Iterator<Item = (usize, f32)>,
    acc: &mut [f32],
) {
    let out_channels = acc.len();
    for (c, v) in input {
        let w = &block[c * out_channels..(c + 1) * out_channels];
        for (a, &w) in acc.iter_mut().zip(w) {
            *a += v * w;
        }
    }
}

/// As [`accumulate_portable`], on `S`'s vectors where the width suits them.
///
/// # Safety
/// Runs inside [`crate::kernels::simd::dispatch`] for `S`.
#[inline(always)]
pub(crate) unsafe fn accumulate<S: Simd>(
    block: &[f32],
    input: impl Iterator<Item = (usize, f32)>,
    acc: &mut [f32],
) {
    let width = acc.len();
    if !width.is_multiple_of(S::LANES) {
        return accumulate_portable(block, input, acc);
    }
    // Sets of sums × vectors within about half the register file.
    match width / S::LANES {
        1 => sums::<S, 1, 4>(block, input, acc),
        2 => sums::<S, 2, 4>(block, input, acc),
        3 => sums::<S, 3, 2>(block, input, acc),
        4 => sums::<S, 4, 2>(block, input, acc),
        5 => sums::<S, 5, 1>(block, input, acc),
        6 => sums::<S, 6, 1>(block, input, acc),
        7 => sums::<S, 7, 1>(block, input, acc),
        8 => sums::<S, 8, 1>(block, input, acc),
        _ => accumulate_portable(block, input, acc),
    }
}

/// `acc` is `V` vectors of outputs; `block` a row of as many weights per input channel.
/// `SETS` sets of sums take the inputs in turn and are added at the end.
#[inline(always)]
unsafe fn sums<S: Simd, const V: usize, const SETS: usize>(
    block: &[f32],
    mut input: impl Iterator<Item = (usize, f32)>,
    acc: &mut [f32],
) {
    let lanes = S::LANES;
    let width = lanes * V;
    assert_eq!(
        acc.len(),
        width,
        "stem accumulate: {} outputs for {V} vectors",
        acc.len()
    );
    let mut sets = [[S::zero(); V]; SETS];
    for (v, sum) in sets[0].iter_mut().enumerate() {
        // acc holds `width` floats (asserted above).
        *sum = S::load(acc.as_ptr().add(lanes * v));
    }
    // SETS steps a round, one per set; the compiler unrolls the loop over sets, which
    // keeps each set in its registers.
    'inputs: loop {
        for set in &mut sets {
            let Some((c, value)) = input.next() else {
                break 'inputs;
            };
            let row = &block[c * width..(c + 1) * width];
            let broadcast = S::splat(value);
            for (v, sum) in set.iter_mut().enumerate() {
                // `row` is `width` floats (a checked slice).
                *sum = S::mul_add(broadcast, S::load(row.as_ptr().add(lanes * v)), *sum);
            }
        }
    }
    for v in 0..V {
        let mut total = sets[0][v];
        for set in &sets[1..] {
            total = S::add(total, set[v]);
        }
        S::store(acc.as_mut_ptr().add(lanes * v), total);
    }
}

/// How many cells [`accumulate_cells`] takes at once for outputs `width` wide on `S`
/// (cells × vectors within about half the register file); 0 where it takes none.
pub(crate) fn group_cells<S: Simd>(width: usize) -> usize {
    if !width.is_multiple_of(S::LANES) {
        return 0;
    }
    match width / S::LANES {
        1 => 8,
        2 | 3 => 4,
        4 => 2,
        8 => 1,
        _ => 0,
    }
}

/// For each of the cells, as many as [`group_cells`] says, `acc[i][o] += Σ_c inputs[i][c] ×
/// block[c * out + o]` over every input channel, unfused in the portable definition:
/// dense inputs (the stem's hidden layer), so the cells share each weight row's loads.
/// `acc` holds the cells' outputs one after the other, `out` each; each of `inputs`
/// points at `in_channels` floats. Returns false (and does nothing) where the width
/// does not suit `S`'s vectors: the caller takes [`accumulate`] cell by cell then.
///
/// # Safety
/// Runs inside [`crate::kernels::simd::dispatch`] for `S`; every pointer in `inputs`
/// has `in_channels` readable floats.
#[inline(always)]
pub(crate) unsafe fn accumulate_cells<S: Simd>(
    block: &[f32],
    inputs: &[*const f32],
    in_channels: usize,
    acc: &mut [f32],
) -> bool {
    let cells = inputs.len();
    let width = acc.len() / cells.max(1);
    let takes = cells > 0 && cells == group_cells::<S>(width) && width * cells == acc.len();
    if !takes || block.len() < in_channels * width {
        return false;
    }
    match (width / S::LANES, cells) {
        (1, 8) => cells_sums::<S, 1, 8>(block, inputs, in_channels, acc),
        (2, 4) => cells_sums::<S, 2, 4>(block, inputs, in_channels, acc),
        (3, 4) => cells_sums::<S, 3, 4>(block, inputs, in_channels, acc),
        (4, 2) => cells_sums::<S, 4, 2>(block, inputs, in_channels, acc),
        (8, 1) => cells_sums::<S, 8, 1>(block, inputs, in_channels, acc),
        _ => return false,
    }
    true
}

/// `N` cells of `V` vectors of outputs each; `block` a row of `V` vectors of weights per
/// input channel, loaded once for all the cells.
#[inline(always)]
unsafe fn cells_sums<S: Simd, const V: usize, const N: usize>(
    block: &[f32],
    inputs: &[*const f32],
    in_channels: usize,
    acc: &mut [f32],
) {
    let lanes = S::LANES;
    let width = lanes * V;
    let mut sums = [[S::zero(); V]; N];
    let mut rows = [std::ptr::null(); N];
    for (i, (sum, row)) in sums.iter_mut().zip(&mut rows).enumerate() {
        *row = inputs[i];
        for (v, s) in sum.iter_mut().enumerate() {
            // `acc` holds N rows of `width` floats (checked by the caller).
            *s = S::load(acc.as_ptr().add(i * width + lanes * v));
        }
    }
    let w = block.as_ptr();
    for c in 0..in_channels {
        let mut weights = [S::zero(); V];
        for (v, wv) in weights.iter_mut().enumerate() {
            // `block` holds `in_channels` rows of `width` floats (checked by the caller).
            *wv = S::load(w.add(c * width + lanes * v));
        }
        for (sum, row) in sums.iter_mut().zip(&rows) {
            let value = S::splat(*row.add(c));
            for v in 0..V {
                sum[v] = S::mul_add(value, weights[v], sum[v]);
            }
        }
    }
    for (i, sum) in sums.iter().enumerate() {
        for (v, s) in sum.iter().enumerate() {
            S::store(acc.as_mut_ptr().add(i * width + lanes * v), *s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::simd::{dispatch, WithSimd};

    fn weights(in_channels: usize, out_channels: usize) -> Vec<f32> {
        (0..in_channels * out_channels)
            .map(|i| ((i * 7919 % 1013) as f32 / 1013.0) - 0.5)
            .collect()
    }

    struct Accumulate<'a> {
        block: &'a [f32],
        input: &'a [(usize, f32)],
        acc: Vec<f32>,
    }

    impl WithSimd for Accumulate<'_> {
        type Output = Vec<f32>;
        #[inline(always)]
        unsafe fn with_simd<S: Simd>(mut self) -> Vec<f32> {
            // SAFETY: run by `dispatch` for `S`.
            unsafe { accumulate::<S>(self.block, self.input.iter().copied(), &mut self.acc) };
            self.acc
        }
    }

    /// The cells at once, as many as the path takes for `out` outputs, on fixed inputs;
    /// `None` where it takes none.
    struct Cells<'a> {
        block: &'a [f32],
        inputs: &'a [Vec<f32>],
        in_channels: usize,
        start: &'a [f32],
        out: usize,
    }

    impl WithSimd for Cells<'_> {
        type Output = Option<(usize, Vec<f32>)>;
        #[inline(always)]
        unsafe fn with_simd<S: Simd>(self) -> Self::Output {
            let cells = group_cells::<S>(self.out);
            if cells == 0 {
                return None;
            }
            let rows: Vec<*const f32> = self.inputs[..cells].iter().map(|r| r.as_ptr()).collect();
            let mut acc = self.start[..cells * self.out].to_vec();
            // SAFETY: run by `dispatch` for `S`; each input has `in_channels` floats.
            let done =
                unsafe { accumulate_cells::<S>(self.block, &rows, self.in_channels, &mut acc) };
            assert!(done, "{cells} cells of {} outputs were refused", self.out);
            Some((cells, acc))
        }
    }

    /// The cells at once against the definition cell by cell, within the same bound.
    #[test]
    fn cells_at_once_agree_with_the_definition_cell_by_cell() {
        for isa in crate::kernels::paths_under_test("stem multiply-accumulate, cells at once") {
            let mut taken = 0;
            for out in [4, 8, 12, 16, 24, 32, 48, 64, 128] {
                let in_channels = 37;
                let block = weights(in_channels, out);
                let inputs: Vec<Vec<f32>> = (0..8)
                    .map(|i| {
                        let value = |c: usize| ((c * 7 + i * 3) % 11) as f32 / 5.0 - 1.0;
                        (0..in_channels).map(value).collect()
                    })
                    .collect();
                let start: Vec<f32> = (0..8 * out).map(|o| o as f32 * 0.001).collect();
                let job = Cells {
                    block: &block,
                    inputs: &inputs,
                    in_channels,
                    start: &start,
                    out,
                };
                let Some((cells, ours)) = dispatch(isa, job) else {
                    continue;
                };
                taken += 1;
                for i in 0..cells {
                    for o in 0..out {
                        let term = |c: usize| inputs[i][c] as f64 * block[c * out + o] as f64;
                        let exact =
                            start[i * out + o] as f64 + (0..in_channels).map(term).sum::<f64>();
                        let magnitude = start[i * out + o].abs() as f64
                            + (0..in_channels).map(|c| term(c).abs()).sum::<f64>();
                        let bound = (in_channels as f64 + 2.0) * f32::EPSILON as f64 * magnitude;
                        let got = ours[i * out + o] as f64;
                        assert!(
                            (got - exact).abs() <= bound,
                            "{isa}: {out} wide, cell {i}, output {o}: {got} against {exact}"
                        );
                    }
                }
            }
            assert!(
                taken >= 3,
                "{isa}: the kernel took only {taken} of the widths"
            );
        }
    }

    /// Every path against the sum in f64: they differ from it only by rounding (fused
    /// or not, in another order), bounded by the number and sizes of the terms.
    #[test]
    fn every_path_and_width_agrees_with_the_sum() {
        for isa in crate::kernels::paths_under_test("stem multiply-accumulate") {
            // One to eight whole vectors on every path (4 to 32 floats on NEON, 8 to 64
            // on AVX2 and the portable path, 16 to 128 on AVX-512), widths that are no
            // multiple of the vector (scalar there) and one too wide for vectors (136).
            let widths = [
                4, 8, 12, 16, 20, 24, 28, 32, 40, 48, 56, 64, 80, 96, 112, 128, 136,
            ];
            for out in widths {
                let block = weights(38, out);
                // Lengths that leave each of the four sets of sums last, and none.
                for n in [0usize, 1, 4, 11, 38] {
                    let input: Vec<(usize, f32)> = (0..n)
                        .map(|i| ((i * 5) % 38, ((i * 37 % 19) as f32 - 9.0) / 7.0))
                        .collect();
                    let start: Vec<f32> = (0..out).map(|o| o as f32 * 0.01).collect();
                    let job = Accumulate {
                        block: &block,
                        input: &input,
                        acc: start.clone(),
                    };
                    let ours = dispatch(isa, job);
                    for o in 0..out {
                        let terms = input
                            .iter()
                            .map(|&(c, v)| v as f64 * block[c * out + o] as f64);
                        let exact: f64 = start[o] as f64 + terms.clone().sum::<f64>();
                        let magnitude = start[o].abs() as f64 + terms.map(f64::abs).sum::<f64>();
                        let bound = (n as f64 + 2.0) * f32::EPSILON as f64 * magnitude;
                        assert!(
                            (ours[o] as f64 - exact).abs() <= bound,
                            "{isa}: width {out}, {n} inputs, output {o}: {} against {exact}",
                            ours[o]
                        );
                    }
                }
            }
        }
    }
}
