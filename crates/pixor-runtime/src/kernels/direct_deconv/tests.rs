//! The transposed convolution, on every kernel path this host runs, against a scatter
//! loop over ONNX's definition.

use super::*;
use crate::kernels::direct_conv::tests::pseudo_random;

/// Summation order differs from the loop's: the error bound is relative to the sum of
/// the absolute terms.
const RELATIVE_TOLERANCE: f32 = 1e-5;

/// Floats past the output that the kernel must not write: more than a tile's reach.
const GUARD: usize = 256;

/// ConvTranspose, kernel 3, stride 2, pads 1, as ONNX defines it: every input pixel
/// `(iy, ix)` adds `W[i][o][ky][kx] x` to output `(2 iy - 1 + ky, 2 ix - 1 + kx)` where
/// that lies in the output of `(2 H - 1 + pad_rows, 2 W - 1 + pad_columns)`.
/// Returns `(value, sum of |terms|)` per output element.
fn reference(
    in_channels: usize,
    out_channels: usize,
    (rows, columns): (usize, usize),
    padding: [usize; 2],
    x: &[f32],
    w: &[f32],
    b: &[f32],
) -> (Vec<(f32, f32)>, (usize, usize)) {
    let (out_rows, out_columns) = (2 * rows - 1 + padding[0], 2 * columns - 1 + padding[1]);
    let mut out: Vec<(f64, f64)> = (0..out_channels * out_rows * out_columns)
        .map(|k| {
            (
                b[k / (out_rows * out_columns)] as f64,
                b[k / (out_rows * out_columns)].abs() as f64,
            )
        })
        .collect();
    for i in 0..in_channels {
        for iy in 0..rows {
            for ix in 0..columns {
                let v = x[(i * rows + iy) * columns + ix] as f64;
                for o in 0..out_channels {
                    for ky in 0..3 {
                        for kx in 0..3 {
                            let (oy, ox) = ((2 * iy + ky) as isize - 1, (2 * ix + kx) as isize - 1);
                            if oy < 0
                                || ox < 0
                                || oy as usize >= out_rows
                                || ox as usize >= out_columns
                            {
                                continue;
                            }
                            let term = w[((i * out_channels + o) * 3 + ky) * 3 + kx] as f64 * v;
                            let at = (o * out_rows + oy as usize) * out_columns + ox as usize;
                            out[at].0 += term;
                            out[at].1 += term.abs();
                        }
                    }
                }
            }
        }
    }
    (
        out.into_iter().map(|(v, s)| (v as f32, s as f32)).collect(),
        (out_rows, out_columns),
    )
}

fn check(
    in_channels: usize,
    out_channels: usize,
    input: (usize, usize),
    padding: [usize; 2],
    threads: usize,
) {
    for isa in crate::kernels::paths_under_test("transposed convolution") {
        check_on(isa, in_channels, out_channels, input, padding, threads);
    }
}

fn check_on(
    isa: Kernels,
    in_channels: usize,
    out_channels: usize,
    input: (usize, usize),
    padding: [usize; 2],
    threads: usize,
) {
    let x = pseudo_random(in_channels * input.0 * input.1, 1);
    let w = pseudo_random(in_channels * out_channels * 9, 2);
    let b = pseudo_random(out_channels, 3);
    let deconv = DirectDeconv::new(in_channels, out_channels, &w, &b, padding, isa)
        .expect("a 3×3 stride-2 deconvolution");
    let (expected, grid) = reference(in_channels, out_channels, input, padding, &x, &w, &b);
    assert_eq!(
        deconv.output_grid(input),
        grid,
        "output grid of {input:?} with padding {padding:?}"
    );
    // NaN where nothing was written: a missed element fails the comparison; the guard
    // past the output must stay untouched.
    let mut buffer = vec![f32::NAN; expected.len() + GUARD];
    let (out, guard) = buffer.split_at_mut(expected.len());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| deconv.run(input, &x, out, threads));
    assert!(
        guard.iter().all(|g| g.is_nan()),
        "{isa}: {in_channels}→{out_channels} over {input:?}: wrote past the output"
    );
    for (k, (&got, &(want, scale))) in out.iter().zip(&expected).enumerate() {
        let plane = grid.0 * grid.1;
        let (o, oy, ox) = (k / plane, k % plane / grid.1, k % grid.1);
        assert!(
            (got - want).abs() <= RELATIVE_TOLERANCE * scale.max(1e-6),
            "{isa}: {in_channels}→{out_channels} over {input:?}, padding {padding:?}, {threads} threads: channel {o} ({oy}, {ox}) is {got}, expected {want}"
        );
    }
}

#[test]
fn matches_the_definition_for_every_output_padding_and_odd_sizes() {
    for input in [(1, 1), (2, 3), (5, 16), (4, 17), (3, 48), (6, 49), (7, 97)] {
        for padding in [[0, 0], [1, 0], [0, 1], [1, 1]] {
            check(3, 5, input, padding, 2);
        }
    }
}

#[test]
fn output_channels_off_the_block_and_many_input_channels() {
    for out_channels in [1, 4, 7, 9] {
        check(37, out_channels, (5, 21), [1, 0], 3);
    }
    check(64, 8, (9, 50), [1, 1], 1);
}

#[test]
fn shapes_it_does_not_take_are_refused() {
    assert!(
        DirectDeconv::new(
            2,
            3,
            &[0.0; 2 * 3 * 9 - 1],
            &[0.0; 3],
            [0, 0],
            Kernels::Portable
        )
        .is_none(),
        "weights one short"
    );
    assert!(
        DirectDeconv::new(
            2,
            3,
            &[0.0; 2 * 3 * 9],
            &[0.0; 2],
            [0, 0],
            Kernels::Portable
        )
        .is_none(),
        "bias one short"
    );
    assert!(
        DirectDeconv::new(
            2,
            3,
            &[0.0; 2 * 3 * 9],
            &[0.0; 3],
            [2, 0],
            Kernels::Portable
        )
        .is_none(),
        "output padding 2"
    );
}
