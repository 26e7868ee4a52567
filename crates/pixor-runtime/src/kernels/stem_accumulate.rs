//! The stem's multiply-accumulate: for each (input channel, value), a row of weights into a cell's outputs.
//!
//! This is where the stem spends its time (the second layer reads 32 channels over nine
//! taps at every cell within two of a point, some 20% of a KITTI sweep's grid). The
//! portable loop compiles to the x86-64 baseline's four-lane SSE; on the AVX-512 path
//! a cell's outputs stay in 16-lane registers through a tap's inputs (four sets of sums
//! of up to four vectors each), with fused multiply-adds. The two round differently
//! (fused or not, summed in another order), within the tolerances `pixor verify` checks
//! the stem with.

use crate::graph::sparse_stem::pattern::StemLayer;
use crate::options::Kernels;

/// Which multiply-accumulate a stem runs, chosen once when it is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Path {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Path {
    /// AVX-512 where the kernel path `isa` is AVX-512 and the layers' widths suit it (a
    /// multiple of 16, at most 64).
    pub fn for_layers(layers: &[StemLayer], isa: Kernels) -> Path {
        #[cfg(target_arch = "x86_64")]
        {
            let widths_suit = layers
                .iter()
                .all(|l| l.out_channels % 16 == 0 && (16..=64).contains(&l.out_channels));
            if widths_suit && crate::kernels::direct_conv::runs_on(isa) {
                return Path::Avx512;
            }
        }
        let _ = (layers, isa);
        Path::Portable
    }
}

impl StemLayer {
    /// `Σ_c W[tap][c][..] × input[c]` added to `acc` (`out_channels` long).
    #[inline]
    pub fn accumulate(
        &self,
        path: Path,
        tap: usize,
        input: impl Iterator<Item = (usize, f32)>,
        acc: &mut [f32],
    ) {
        let width = self.in_channels * self.out_channels;
        let block = &self.weights[tap * width..(tap + 1) * width];
        match path {
            Path::Portable => accumulate_portable(block, self.out_channels, input, acc),
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 => {
                // Checked here, not trusted to whoever built the Path (std caches it:
                // one load a call). Widths other than 16, 32, 48 and 64 are refused by
                // the kernel's length assert, not unsafe.
                assert!(
                    std::arch::is_x86_feature_detected!("avx512f"),
                    "the stem's AVX-512 path on a CPU without it"
                );
                // SAFETY: AVX-512F is present (asserted just above).
                unsafe {
                    match self.out_channels {
                        16 => accumulate_avx512::<1>(block, input, acc),
                        32 => accumulate_avx512::<2>(block, input, acc),
                        48 => accumulate_avx512::<3>(block, input, acc),
                        _ => accumulate_avx512::<4>(block, input, acc),
                    }
                }
            }
        }
    }
}

fn accumulate_portable(
    block: &[f32],
    out_channels: usize,
    input: impl Iterator<Item = (usize, f32)>,
    acc: &mut [f32],
) {
    for (c, v) in input {
        let w = &block[c * out_channels..(c + 1) * out_channels];
        for (a, &w) in acc.iter_mut().zip(w) {
            *a += v * w;
        }
    }
}

/// `acc` is `16 * VECTORS` outputs; `block` a row of as many weights per input channel.
/// Four sets of sums, taking the inputs in turn, summed at the end: one set would chain
/// every multiply-add of a cell on the one before it (four cycles each; the second
/// layer's 288 a cell took 1,150 cycles that way).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn accumulate_avx512<const VECTORS: usize>(
    block: &[f32],
    input: impl Iterator<Item = (usize, f32)>,
    acc: &mut [f32],
) {
    use std::arch::x86_64::*;
    let width = 16 * VECTORS;
    assert_eq!(
        acc.len(),
        width,
        "stem accumulate: {} outputs for {VECTORS} vectors",
        acc.len()
    );
    let mut sums = [[_mm512_setzero_ps(); VECTORS]; 4];
    for (v, sum) in sums[0].iter_mut().enumerate() {
        // SAFETY: acc holds 16 * VECTORS floats (asserted above).
        *sum = unsafe { _mm512_loadu_ps(acc.as_ptr().add(16 * v)) };
    }
    let add = |sums: &mut [__m512; VECTORS], (c, value): (usize, f32)| {
        let row = &block[c * width..(c + 1) * width];
        let broadcast = _mm512_set1_ps(value);
        for (v, sum) in sums.iter_mut().enumerate() {
            // SAFETY: row is 16 * VECTORS floats (a checked slice); AVX-512F is enabled
            // for this function.
            *sum = unsafe {
                _mm512_fmadd_ps(broadcast, _mm512_loadu_ps(row.as_ptr().add(16 * v)), *sum)
            };
        }
    };
    let mut input = input;
    // Four steps a round, one per set; the compiler unrolls the inner loop, which keeps
    // each set in its registers.
    'inputs: loop {
        for set in &mut sums {
            let Some(item) = input.next() else {
                break 'inputs;
            };
            add(set, item);
        }
    }
    let [a, b, c, d] = &sums;
    for (v, (((&a, &b), &c), &d)) in a.iter().zip(b).zip(c).zip(d).enumerate() {
        let total = _mm512_add_ps(_mm512_add_ps(a, b), _mm512_add_ps(c, d));
        // SAFETY: as the loads above.
        unsafe { _mm512_storeu_ps(acc.as_mut_ptr().add(16 * v), total) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer(in_channels: usize, out_channels: usize) -> StemLayer {
        let weights = (0..9 * in_channels * out_channels)
            .map(|i| ((i * 7919 % 1013) as f32 / 1013.0) - 0.5)
            .collect();
        StemLayer {
            in_channels,
            out_channels,
            weights,
            bias: vec![0.0; out_channels],
            output: String::new(),
        }
    }

    /// Both paths against the sum in f64: they differ from it only by rounding (fused
    /// or not, in another order), bounded by the number and sizes of the terms.
    #[test]
    fn every_width_the_vector_path_takes_agrees_with_the_portable_loop() {
        let runs = crate::kernels::cpu::has_avx512();
        if !pixor_testkit::isa_runs_or_skip("stem multiply-accumulate (AVX-512)", "avx512", runs) {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        {
            for out in [16, 32, 48, 64] {
                let l = layer(38, out);
                // Lengths that leave each of the four sets of sums last, and none.
                let inputs: Vec<Vec<(usize, f32)>> = [0usize, 1, 4, 11, 38]
                    .iter()
                    .map(|&n| {
                        (0..n)
                            .map(|i| ((i * 5) % 38, ((i * 37 % 19) as f32 - 9.0) / 7.0))
                            .collect()
                    })
                    .collect();
                for (tap, input) in [0, 4, 8]
                    .into_iter()
                    .flat_map(|tap| inputs.iter().map(move |input| (tap, input)))
                {
                    let start: Vec<f32> = (0..out).map(|o| o as f32 * 0.01).collect();
                    let (mut portable, mut vector) = (start.clone(), start.clone());
                    l.accumulate(Path::Portable, tap, input.iter().copied(), &mut portable);
                    l.accumulate(Path::Avx512, tap, input.iter().copied(), &mut vector);
                    for o in 0..out {
                        let exact: f64 = start[o] as f64
                            + input
                                .iter()
                                .map(|&(c, v)| {
                                    v as f64 * l.weights[tap * 38 * out + c * out + o] as f64
                                })
                                .sum::<f64>();
                        let bound = (input.len() as f64 + 2.0)
                            * f32::EPSILON as f64
                            * (start[o].abs() as f64
                                + input
                                    .iter()
                                    .map(|&(c, v)| {
                                        (v as f64 * l.weights[tap * 38 * out + c * out + o] as f64)
                                            .abs()
                                    })
                                    .sum::<f64>());
                        let n = input.len();
                        assert!((vector[o] as f64 - exact).abs() <= bound, "width {out}, tap {tap}, {n} inputs, output {o}: vector {} exact {exact}", vector[o]);
                        assert!((portable[o] as f64 - exact).abs() <= bound, "width {out}, tap {tap}, {n} inputs, output {o}: portable {} exact {exact}", portable[o]);
                    }
                }
            }
        }
    }

    #[test]
    fn the_vector_path_is_chosen_where_it_runs_and_the_widths_suit_it() {
        for isa in Kernels::available() {
            assert_eq!(Path::for_layers(&[layer(38, 24)], isa), Path::Portable);
            let wide = [layer(38, 32), layer(32, 80)];
            assert_eq!(Path::for_layers(&wide, isa), Path::Portable);
            let suits = [layer(38, 32), layer(32, 32)];
            #[cfg(target_arch = "x86_64")]
            if isa == Kernels::Avx512 {
                assert_eq!(Path::for_layers(&suits, isa), Path::Avx512);
                continue;
            }
            assert_eq!(Path::for_layers(&suits, isa), Path::Portable, "{isa}");
        }
    }
}
