//! The direct convolution, on every kernel path this host runs, against a plain loop
//! over the definition.

use super::*;

/// Summation order differs from the loop's: the error bound is relative to the sum of
/// the absolute terms.
const RELATIVE_TOLERANCE: f32 = 1e-5;

/// `n` floats in −0.5..0.5 from a fixed generator (no dependency needed).
pub(crate) fn pseudo_random(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect()
}

#[derive(Debug, Clone, Copy)]
struct Case {
    in_channels: usize,
    out_channels: usize,
    kernel: usize,
    stride: usize,
    /// The input's.
    rows: usize,
    columns: usize,
}

impl Case {
    fn geometry(self) -> ConvGeometry {
        ConvGeometry {
            in_channels: self.in_channels,
            out_channels: self.out_channels,
            kernel: self.kernel,
            stride: self.stride,
        }
    }
}

/// `(value, sum of |terms|)` per output element.
fn reference(
    g: Case,
    x: &[f32],
    w: &[f32],
    b: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
) -> Vec<(f32, f32)> {
    let (k, pad, s) = (
        g.kernel as isize,
        (g.kernel / 2) as isize,
        g.stride as isize,
    );
    let plane = g.rows * g.columns;
    // ONNX's output size, written out independently of the kernel's helper.
    let out_rows = (g.rows + 2 * pad as usize - g.kernel) / g.stride + 1;
    let out_columns = (g.columns + 2 * pad as usize - g.kernel) / g.stride + 1;
    let mut out = Vec::with_capacity(g.out_channels * out_rows * out_columns);
    for o in 0..g.out_channels {
        for y in 0..out_rows as isize {
            for xo in 0..out_columns as isize {
                let (mut sum, mut magnitude) = (b[o] as f64, b[o].abs() as f64);
                for c in 0..g.in_channels {
                    for ky in 0..k {
                        for kx in 0..k {
                            let (yi, xi) = (s * y + ky - pad, s * xo + kx - pad);
                            if yi < 0 || xi < 0 || yi >= g.rows as isize || xi >= g.columns as isize
                            {
                                continue;
                            }
                            let term = w[((o * g.in_channels + c) * g.kernel + ky as usize)
                                * g.kernel
                                + kx as usize] as f64
                                * x[c * plane + yi as usize * g.columns + xi as usize] as f64;
                            sum += term;
                            magnitude += term.abs();
                        }
                    }
                }
                let at = out.len();
                if let Some(r) = residual {
                    sum += r[at] as f64;
                    magnitude += r[at].abs() as f64;
                }
                let value = if relu { sum.max(0.0) } else { sum };
                out.push((value as f32, magnitude as f32));
            }
        }
    }
    out
}

fn check(g: Case, residual: bool, relu: bool, threads: usize) {
    for isa in crate::kernels::paths_under_test("direct convolution") {
        check_on(isa, g, residual, relu, threads, false);
        if residual {
            check_on(isa, g, residual, relu, threads, true);
        }
    }
}

/// `in_place`: the residual given in the output buffer, summed into it.
fn check_on(isa: Kernels, g: Case, residual: bool, relu: bool, threads: usize, in_place: bool) {
    let (out_rows, out_columns) = g.geometry().output_grid((g.rows, g.columns));
    let plane = out_rows * out_columns;
    let x = pseudo_random(g.in_channels * g.rows * g.columns, 1);
    let w = pseudo_random(g.out_channels * g.in_channels * g.kernel * g.kernel, 2);
    let b = pseudo_random(g.out_channels, 3);
    let r = residual.then(|| pseudo_random(g.out_channels * plane, 4));
    let conv = DirectConv::new(g.geometry(), &w, &b, relu, isa).expect("a shape the kernel takes");
    // A guard past the output: a tile that stored a padding channel or pixel would
    // overwrite it.
    const GUARD: usize = 4096;
    let mut buffer = vec![f32::NAN; g.out_channels * plane + GUARD];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let (out, guard) = buffer.split_at_mut(g.out_channels * plane);
    let given = match (&r, in_place) {
        (Some(r), true) => {
            out.copy_from_slice(r);
            Residual::InOutput
        }
        (Some(r), false) => Residual::Separate(r),
        (None, _) => Residual::None,
    };
    pool.install(|| conv.run((g.rows, g.columns), &x, given, out, threads));
    assert!(
        guard.iter().all(|v| v.is_nan()),
        "{isa}: {g:?}: wrote past the output"
    );
    let out = &buffer[..g.out_channels * plane];
    let expected = reference(g, &x, &w, &b, r.as_deref(), relu);
    assert_eq!(out.len(), expected.len(), "{g:?}: output grid");
    for (i, (&got, &(want, magnitude))) in out.iter().zip(&expected).enumerate() {
        assert!(
            (got - want).abs() <= RELATIVE_TOLERANCE * magnitude.max(1e-6),
            "{isa}: {g:?} residual {residual} (in place {in_place}) relu {relu}: element {i} (channel {}, pixel {}) is {got}, expected {want}",
            i / plane,
            i % plane
        );
    }
}

#[test]
fn three_by_three_matches_the_definition_at_borders_and_odd_widths() {
    for (rows, columns) in [
        (1, 1),
        (2, 17),
        (5, 47),
        (4, 48),
        (3, 49),
        (7, 175),
        (2, 97),
    ] {
        check(
            Case {
                in_channels: 3,
                out_channels: 16,
                kernel: 3,
                stride: 1,
                rows,
                columns,
            },
            false,
            true,
            1,
        );
    }
}

#[test]
fn one_by_one_matches_the_definition_with_residual_and_threads() {
    for (rows, columns) in [(1, 5), (9, 13), (20, 35)] {
        for threads in [1, 2, 3] {
            check(
                Case {
                    in_channels: 24,
                    out_channels: 24,
                    kernel: 1,
                    stride: 1,
                    rows,
                    columns,
                },
                true,
                true,
                threads,
            );
        }
    }
}

#[test]
fn one_by_one_sums_every_input_channel_whatever_their_count() {
    for in_channels in [1, 3, 7, 9, 13] {
        check(
            Case {
                in_channels,
                out_channels: 8,
                kernel: 1,
                stride: 1,
                rows: 3,
                columns: 50,
            },
            true,
            true,
            2,
        );
    }
}

#[test]
fn stride_two_over_several_chunks() {
    // 400 channels make a chunk the least the kernel takes (192 pixels): 402 output
    // columns are three chunks, the last of 18, and 384 exactly two. A 1×1 reads the
    // even pixels of each chunk out once; a 3×3 reads its input in place, the padding
    // column left of the first chunk.
    for kernel in [1, 3] {
        check(
            Case {
                in_channels: 400,
                out_channels: 9,
                kernel,
                stride: 2,
                rows: 5,
                columns: 803,
            },
            true,
            false,
            2,
        );
        check(
            Case {
                in_channels: 400,
                out_channels: 8,
                kernel,
                stride: 2,
                rows: 4,
                columns: 768,
            },
            false,
            true,
            1,
        );
    }
}

#[test]
fn three_by_three_with_residual_without_relu_on_several_threads() {
    check(
        Case {
            in_channels: 10,
            out_channels: 8,
            kernel: 3,
            stride: 1,
            rows: 11,
            columns: 60,
        },
        true,
        false,
        2,
    );
    check(
        Case {
            in_channels: 1,
            out_channels: 32,
            kernel: 3,
            stride: 1,
            rows: 9,
            columns: 33,
        },
        false,
        false,
        3,
    );
}

#[test]
fn stride_two_matches_the_definition_for_both_kernels_and_odd_sizes() {
    for (rows, columns) in [(1, 1), (2, 2), (5, 33), (4, 96), (7, 97), (3, 175)] {
        for kernel in [1, 3] {
            for in_channels in [1, 5] {
                check(
                    Case {
                        in_channels,
                        out_channels: 8,
                        kernel,
                        stride: 2,
                        rows,
                        columns,
                    },
                    false,
                    true,
                    2,
                );
            }
        }
    }
    check(
        Case {
            in_channels: 4,
            out_channels: 16,
            kernel: 3,
            stride: 2,
            rows: 9,
            columns: 70,
        },
        true,
        false,
        1,
    );
}

#[test]
fn output_channels_not_a_multiple_of_the_tile_are_computed_and_nothing_else_is_written() {
    for (kernel, stride) in [(3, 1), (3, 2), (1, 1), (1, 2)] {
        for out_channels in [1, 6, 7, 9, 13] {
            check(
                Case {
                    in_channels: 6,
                    out_channels,
                    kernel,
                    stride,
                    rows: 6,
                    columns: 50,
                },
                false,
                false,
                2,
            );
        }
    }
}

#[test]
fn shapes_the_kernel_does_not_take_are_refused() {
    let g = ConvGeometry {
        in_channels: 4,
        out_channels: 8,
        kernel: 5,
        stride: 1,
    };
    assert!(
        DirectConv::new(
            g,
            &vec![0.0; 8 * 4 * 25],
            &[0.0; 8],
            false,
            Kernels::Portable
        )
        .is_none(),
        "5×5"
    );
    let g = ConvGeometry {
        kernel: 3,
        stride: 3,
        ..g
    };
    assert!(
        DirectConv::new(
            g,
            &vec![0.0; 8 * 4 * 9],
            &[0.0; 8],
            false,
            Kernels::Portable
        )
        .is_none(),
        "stride 3"
    );
    let g = ConvGeometry { stride: 1, ..g };
    assert!(
        DirectConv::new(
            g,
            &vec![0.0; 8 * 4 * 9 - 1],
            &[0.0; 8],
            false,
            Kernels::Portable
        )
        .is_none(),
        "weights one short"
    );
    assert!(
        DirectConv::new(
            g,
            &vec![0.0; 8 * 4 * 9],
            &[0.0; 7],
            false,
            Kernels::Portable
        )
        .is_none(),
        "bias one short"
    );
}
