//! Direct 3×3 transposed convolutions at stride 2 (the FPN's upsampling) on NCHW data with AVX-512.
//!
//! Why: tract lowers a `ConvTranspose` to a matrix product into a column buffer of
//! `out × 9` rows per input pixel (30 MB for PIXOR's second one) and a single-threaded
//! `DeconvSum` scattering it into the output: 26 and 10 ms a frame for the two at 2
//! threads here, onnxruntime 17 and 6.5. At stride 2 with padding 1 an output pixel
//! takes one, two or four of the nine taps, by the parity of its row and column: an
//! even row (column) takes tap row (column) 1 of the input row (column) half its index,
//! an odd one taps 0 and 2 of the next and of the same. So this kernel keeps, for 4
//! output channels and one output row, the even and the odd output columns of 48 input
//! columns in 24 accumulators: each step (an input channel and tap row) is six vector
//! loads (each of the three vectors at columns `j` and `j + 1`, masked at the border),
//! 12 broadcasts and 36 fused multiply-adds, and the even and odd halves are
//! interleaved when stored.
//!
//! [`DirectDeconv::new`] packs the weights once; [`DirectDeconv::run`] splits output rows
//! among the caller's threads. Only on CPUs where [`crate::kernels::direct_conv`] runs.

use std::ops::Range;

use crate::kernels::direct_conv::{for_each_piece, lanes_within, row_pieces, same_bits, Grids};

/// Output channels per tile.
const CHANNELS: usize = 4;
/// 16-float vectors of input columns per tile; each gives 32 output columns.
const VECTORS: usize = 3;
const LANES: usize = 16;
const TILE_INPUT: usize = VECTORS * LANES;

#[derive(Debug, Clone)]
pub(crate) struct DirectDeconv {
    in_channels: usize,
    out_channels: usize,
    /// Rows and columns of output past `2 n - 1` (ONNX `output_padding`), 0 or 1 each.
    output_padding: [usize; 2],
    /// `[blocks][in][ky][kx][CHANNELS]`; channels past `out_channels` are zero.
    packed: Vec<f32>,
    bias: Vec<f32>,
}

/// Bit for bit, so that NaN weights compare equal to themselves (tract compares ops).
impl PartialEq for DirectDeconv {
    fn eq(&self, other: &Self) -> bool {
        (self.in_channels, self.out_channels, self.output_padding)
            == (other.in_channels, other.out_channels, other.output_padding)
            && same_bits(&self.packed, &other.packed)
            && same_bits(&self.bias, &other.bias)
    }
}

impl Eq for DirectDeconv {}

impl DirectDeconv {
    /// `weights` is ONNX's `[in][out][3][3]`. `None` when the lengths disagree or an
    /// output padding is not 0 or 1.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        weights: &[f32],
        bias: &[f32],
        output_padding: [usize; 2],
    ) -> Option<DirectDeconv> {
        let fits = in_channels > 0
            && out_channels > 0
            && weights.len() == in_channels * out_channels * 9
            && bias.len() == out_channels
            && output_padding.iter().all(|&p| p <= 1);
        if !fits {
            return None;
        }
        let blocks = out_channels.div_ceil(CHANNELS);
        let mut packed = vec![0.0; blocks * in_channels * 9 * CHANNELS];
        for i in 0..in_channels {
            for o in 0..out_channels {
                for tap in 0..9 {
                    let (block, lane) = (o / CHANNELS, o % CHANNELS);
                    packed[((block * in_channels + i) * 9 + tap) * CHANNELS + lane] =
                        weights[(i * out_channels + o) * 9 + tap];
                }
            }
        }
        let mut padded_bias = bias.to_vec();
        padded_bias.resize(blocks * CHANNELS, 0.0);
        Some(DirectDeconv {
            in_channels,
            out_channels,
            output_padding,
            packed,
            bias: padded_bias,
        })
    }

    /// ONNX's output size for an input of `(rows, columns)`: `2 n - 1 + output_padding`.
    pub fn output_grid(&self, (rows, columns): (usize, usize)) -> (usize, usize) {
        let along = |n: usize, pad: usize| (2 * n).saturating_sub(1) + pad;
        (
            along(rows, self.output_padding[0]),
            along(columns, self.output_padding[1]),
        )
    }

    pub fn in_channels(&self) -> usize {
        self.in_channels
    }

    pub fn out_channels(&self) -> usize {
        self.out_channels
    }

    /// Computes the whole output of an input of `in_channels × rows × columns` on
    /// `threads` threads of the current rayon pool. Panics if a slice's length disagrees,
    /// the input is empty, or the CPU lacks AVX-512 (callers check
    /// [`crate::kernels::direct_conv::available`]).
    pub fn run(&self, input: (usize, usize), x: &[f32], out: &mut [f32], threads: usize) {
        let (out_rows, out_columns) = self.output_grid(input);
        assert!(
            x.len() == self.in_channels * input.0 * input.1,
            "direct deconv: input of {} floats for {} channels over {input:?}",
            x.len(),
            self.in_channels
        );
        assert!(
            out.len() == self.out_channels * out_rows * out_columns,
            "direct deconv: output of {} floats for {} channels over {:?}",
            out.len(),
            self.out_channels,
            (out_rows, out_columns)
        );
        assert!(
            input.0 > 0 && input.1 > 0,
            "direct deconv: an empty input {input:?}"
        );
        assert!(
            crate::kernels::direct_conv::cpu_has_avx512(),
            "direct deconv needs AVX-512"
        );
        let pieces = row_pieces(out_rows, threads);
        let out_ptr = SharedOut(out.as_mut_ptr());
        let grids = Grids {
            in_rows: input.0,
            in_columns: input.1,
            out_rows,
            out_columns,
        };
        let work = |rows: Range<usize>| {
            let out_ptr = &out_ptr;
            for y in rows {
                for block in 0..self.out_channels.div_ceil(CHANNELS) {
                    for j0 in (0..grids.in_columns).step_by(TILE_INPUT) {
                        // SAFETY: AVX-512 checked above; the tile's loads are masked to the
                        // input row, and it writes output row `y`'s columns `2 j0..` (masked
                        // to the row) of the block's channels below `out_channels`, which
                        // no other piece writes (pieces partition output rows).
                        unsafe { self.tile(x, out_ptr.0, grids, block, y, j0) };
                    }
                }
            }
        };
        for_each_piece(pieces, threads, work);
    }

    /// Output row `y`, channels `block * CHANNELS..`, output columns `2 j0..2 j0 + 2 TILE_INPUT`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn tile(
        &self,
        x: &[f32],
        out: *mut f32,
        grids: Grids,
        block: usize,
        y: usize,
        j0: usize,
    ) {
        use std::arch::x86_64::*;
        // (input row, tap row) pairs of output row y.
        let i = y / 2;
        let mut taps = [(0usize, 0usize); 2];
        let mut tap_rows = 0;
        let candidates = if y.is_multiple_of(2) {
            [(1, Some(i)), (1, None)]
        } else {
            [(0, Some(i + 1)), (2, Some(i))]
        };
        for (ky, iy) in candidates {
            if let Some(iy) = iy.filter(|&iy| iy < grids.in_rows) {
                taps[tap_rows] = (iy, ky);
                tap_rows += 1;
            }
        }
        let in_plane = grids.in_rows * grids.in_columns;
        let out_plane = grids.out_rows * grids.out_columns;
        let lanes = |n: isize| lanes_within(0, n);
        let columns = grids.in_columns as isize;
        let mut here = [0u16; VECTORS];
        let mut next = [0u16; VECTORS];
        for v in 0..VECTORS {
            let j = (j0 + v * LANES) as isize;
            here[v] = lanes(columns - j);
            next[v] = lanes(columns - j - 1);
        }
        let bias = self.bias.as_ptr().add(block * CHANNELS);
        let mut even = [[_mm512_setzero_ps(); VECTORS]; CHANNELS];
        let mut odd = [[_mm512_setzero_ps(); VECTORS]; CHANNELS];
        for o in 0..CHANNELS {
            let b = _mm512_set1_ps(*bias.add(o));
            even[o] = [b; VECTORS];
            odd[o] = [b; VECTORS];
        }
        let weights = self
            .packed
            .as_ptr()
            .add(block * self.in_channels * 9 * CHANNELS);
        let xp = x.as_ptr();
        for c in 0..self.in_channels {
            for &(iy, ky) in &taps[..tap_rows] {
                let row = xp.add(c * in_plane + iy * grids.in_columns + j0);
                let mut at_j = [_mm512_setzero_ps(); VECTORS];
                let mut at_next = [_mm512_setzero_ps(); VECTORS];
                for v in 0..VECTORS {
                    // Masked-off lanes are never read: the addresses past the row are not touched.
                    at_j[v] = _mm512_maskz_loadu_ps(here[v], row.wrapping_add(v * LANES));
                    at_next[v] = _mm512_maskz_loadu_ps(next[v], row.wrapping_add(v * LANES + 1));
                }
                let w = weights.add((c * 9 + ky * 3) * CHANNELS);
                for o in 0..CHANNELS {
                    let (w0, w1, w2) = (
                        _mm512_set1_ps(*w.add(o)),
                        _mm512_set1_ps(*w.add(CHANNELS + o)),
                        _mm512_set1_ps(*w.add(2 * CHANNELS + o)),
                    );
                    for v in 0..VECTORS {
                        even[o][v] = _mm512_fmadd_ps(w1, at_j[v], even[o][v]);
                        odd[o][v] = _mm512_fmadd_ps(w0, at_next[v], odd[o][v]);
                        odd[o][v] = _mm512_fmadd_ps(w2, at_j[v], odd[o][v]);
                    }
                }
            }
        }
        let low = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
        let high = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
        let out_columns = grids.out_columns as isize;
        for o in 0..CHANNELS {
            let channel = block * CHANNELS + o;
            if channel >= self.out_channels {
                break;
            }
            for v in 0..VECTORS {
                let first = 2 * (j0 + v * LANES);
                // Past the row (and, for the last channel, the buffer) where the masks
                // below are empty: hence wrapping, never dereferenced there.
                let at = out.wrapping_add(channel * out_plane + y * grids.out_columns + first);
                let first = first as isize;
                _mm512_mask_storeu_ps(
                    at,
                    lanes(out_columns - first),
                    _mm512_permutex2var_ps(even[o][v], low, odd[o][v]),
                );
                _mm512_mask_storeu_ps(
                    at.wrapping_add(LANES),
                    lanes(out_columns - first - LANES as isize),
                    _mm512_permutex2var_ps(even[o][v], high, odd[o][v]),
                );
            }
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    unsafe fn tile(&self, _: &[f32], _: *mut f32, _: Grids, _: usize, _: usize, _: usize) {
        unreachable!("cpu_has_avx512() is false off x86_64")
    }
}

/// The output pointer shared by the pieces, which write disjoint rows.
struct SharedOut(*mut f32);
// SAFETY: the pieces of one `run` write disjoint output rows, and `run` holds the `&mut`
// borrow of the output until they are done.
unsafe impl Sync for SharedOut {}

#[cfg(test)]
mod tests;
