//! Direct 3×3 transposed convolutions at stride 2 (the FPN's upsampling) on NCHW data.
//!
//! Why: tract lowers a `ConvTranspose` to a matrix product into a column buffer of
//! `out × 9` rows per input pixel (30 MB for PIXOR's second one) and a single-threaded
//! `DeconvSum` scattering it into the output. At stride 2 with padding 1 an output pixel
//! takes one, two or four of the nine taps, by the parity of its row and column: an
//! even row (column) takes tap row (column) 1 of the input row (column) half its index,
//! an odd one taps 0 and 2 of the next and of the same. So this kernel, written once over
//! [`Simd`], keeps, for a tile of output channels and one output row, the even and the
//! odd output columns of a few vectors of input columns in accumulators
//! ([`Simd::deconv_tile`]): each step (an input channel and tap row) loads each vector
//! at columns `j` and `j + 1` (partial at the border), broadcasts three weights a channel
//! and multiply-adds three times a vector and channel, and the even and odd halves are
//! interleaved when stored.
//!
//! [`DirectDeconv::new`] packs the weights once for the kernel path it will run on;
//! [`DirectDeconv::run`] splits output rows among the caller's threads.

use std::ops::Range;

use crate::kernels::direct_conv::{for_each_piece, row_pieces, same_bits, Grids, SharedOut};
use crate::kernels::simd::{dispatch, Lanes, Simd, TileChannels, TileFn, WithSimd};
use crate::options::Kernels;

/// The output channels of one tile on the kernel path `isa` (resolved).
fn tile_channels(isa: Kernels) -> usize {
    struct Channels;
    impl WithSimd for Channels {
        type Output = usize;
        #[inline(always)]
        unsafe fn with_simd<S: Simd>(self) -> usize {
            // SAFETY: `dispatch` runs this for `S` on a CPU that has it.
            unsafe { S::deconv_tile(TileChannels) }
        }
    }
    dispatch(isa, Channels)
}

#[derive(Debug, Clone)]
pub(crate) struct DirectDeconv {
    in_channels: usize,
    out_channels: usize,
    /// The kernel path it runs on.
    isa: Kernels,
    /// Rows and columns of output past `2 n - 1` (ONNX `output_padding`), 0 or 1 each.
    output_padding: [usize; 2],
    /// `[blocks][in][ky][kx][channels]`; channels past `out_channels` are zero.
    packed: Vec<f32>,
    bias: Vec<f32>,
}

/// Bit for bit, so that NaN weights compare equal to themselves (tract compares ops).
impl PartialEq for DirectDeconv {
    fn eq(&self, other: &Self) -> bool {
        (
            self.in_channels,
            self.out_channels,
            self.output_padding,
            self.isa,
        ) == (
            other.in_channels,
            other.out_channels,
            other.output_padding,
            other.isa,
        ) && same_bits(&self.packed, &other.packed)
            && same_bits(&self.bias, &other.bias)
    }
}

impl Eq for DirectDeconv {}

impl DirectDeconv {
    /// `weights` is ONNX's `[in][out][3][3]`, packed for the kernel path `isa` (a
    /// resolved [`Kernels`] this CPU runs). `None` when the lengths disagree or an output
    /// padding is not 0 or 1.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        weights: &[f32],
        bias: &[f32],
        output_padding: [usize; 2],
        isa: Kernels,
    ) -> Option<DirectDeconv> {
        let fits = in_channels > 0
            && out_channels > 0
            && weights.len() == in_channels * out_channels * 9
            && bias.len() == out_channels
            && output_padding.iter().all(|&p| p <= 1);
        if !fits {
            return None;
        }
        let channels = tile_channels(isa);
        let blocks = out_channels.div_ceil(channels);
        let mut packed = vec![0.0; blocks * in_channels * 9 * channels];
        for i in 0..in_channels {
            for o in 0..out_channels {
                for tap in 0..9 {
                    let (block, lane) = (o / channels, o % channels);
                    packed[((block * in_channels + i) * 9 + tap) * channels + lane] =
                        weights[(i * out_channels + o) * 9 + tap];
                }
            }
        }
        let mut padded_bias = bias.to_vec();
        padded_bias.resize(blocks * channels, 0.0);
        Some(DirectDeconv {
            in_channels,
            out_channels,
            isa,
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

    /// The kernel path it runs on.
    pub fn isa(&self) -> Kernels {
        self.isa
    }

    pub fn in_channels(&self) -> usize {
        self.in_channels
    }

    pub fn out_channels(&self) -> usize {
        self.out_channels
    }

    /// Computes the whole output of an input of `in_channels × rows × columns` on
    /// `threads` threads of the current rayon pool. Panics if a slice's length
    /// disagrees or the input is empty.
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
        let pieces = row_pieces(out_rows, threads);
        let out_ptr = SharedOut(out.as_mut_ptr());
        let grids = Grids {
            in_rows: input.0,
            in_columns: input.1,
            out_rows,
            out_columns,
        };
        let work = |rows: Range<usize>| {
            // The whole `SharedOut` (Sync), not its pointer field, is what the closure holds.
            let out_ptr = &out_ptr;
            let piece = Piece {
                deconv: self,
                x,
                out: out_ptr.0,
                grids,
                rows,
            };
            dispatch(self.isa, piece);
        };
        for_each_piece(pieces, threads, work);
    }
}

/// Output rows `rows` of one run, on one thread.
struct Piece<'a> {
    deconv: &'a DirectDeconv,
    x: &'a [f32],
    out: *mut f32,
    grids: Grids,
    rows: Range<usize>,
}

impl WithSimd for Piece<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) {
        // The tile's shape as constants: the accumulators arrays of exactly its size.
        S::deconv_tile(self)
    }
}

impl TileFn for Piece<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn call<S: Simd, const C: usize, const V: usize>(self) {
        self.rows::<S, C, V>()
    }
}

impl Piece<'_> {
    #[inline(always)]
    fn rows<S: Simd, const C: usize, const V: usize>(self) {
        let tile_input = V * S::LANES;
        for y in self.rows.clone() {
            for block in 0..self.deconv.out_channels.div_ceil(C) {
                for j0 in (0..self.grids.in_columns).step_by(tile_input) {
                    // SAFETY: the tile's loads are partial to the input row, and it writes
                    // output row `y`'s columns `2 j0..` (partial to the row) of the
                    // block's channels below `out_channels`, which no other piece
                    // writes (pieces partition output rows).
                    unsafe { self.tile::<S, C, V>(block, y, j0) };
                }
            }
        }
    }

    /// Output row `y`, the block's channels, output columns `2 j0..` of one tile.
    #[inline(always)]
    unsafe fn tile<S: Simd, const C: usize, const V: usize>(
        &self,
        block: usize,
        y: usize,
        j0: usize,
    ) {
        let deconv = self.deconv;
        let grids = self.grids;
        let (channels, vectors) = (C, V);
        let lanes = S::LANES;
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
        let columns = grids.in_columns as isize;
        let whole = S::part(Lanes::all(lanes));
        let mut here = [whole; V];
        let mut next = [whole; V];
        for v in 0..vectors {
            let j = (j0 + v * lanes) as isize;
            here[v] = S::part(Lanes::within(0, columns - j, lanes));
            next[v] = S::part(Lanes::within(0, columns - j - 1, lanes));
        }
        let bias = deconv.bias.as_ptr().add(block * channels);
        let mut even = [[S::zero(); V]; C];
        let mut odd = [[S::zero(); V]; C];
        for o in 0..channels {
            let b = S::splat(*bias.add(o));
            for v in 0..vectors {
                even[o][v] = b;
                odd[o][v] = b;
            }
        }
        let weights = deconv
            .packed
            .as_ptr()
            .add(block * deconv.in_channels * 9 * channels);
        let xp = self.x.as_ptr();
        for c in 0..deconv.in_channels {
            for &(iy, ky) in &taps[..tap_rows] {
                let row = xp.add(c * in_plane + iy * grids.in_columns + j0);
                let mut at_j = [S::zero(); V];
                let mut at_next = [S::zero(); V];
                for v in 0..vectors {
                    // Lanes outside a part are never read: the addresses past the row are
                    // not touched.
                    at_j[v] = S::load_part(row.wrapping_add(v * lanes), here[v]);
                    at_next[v] = S::load_part(row.wrapping_add(v * lanes + 1), next[v]);
                }
                let w = weights.add((c * 9 + ky * 3) * channels);
                for o in 0..channels {
                    let (w0, w1, w2) = (
                        S::splat(*w.add(o)),
                        S::splat(*w.add(channels + o)),
                        S::splat(*w.add(2 * channels + o)),
                    );
                    for v in 0..vectors {
                        even[o][v] = S::mul_add(w1, at_j[v], even[o][v]);
                        odd[o][v] = S::mul_add(w0, at_next[v], odd[o][v]);
                        odd[o][v] = S::mul_add(w2, at_j[v], odd[o][v]);
                    }
                }
            }
        }
        let out_columns = grids.out_columns as isize;
        for o in 0..channels {
            let channel = block * channels + o;
            if channel >= deconv.out_channels {
                break;
            }
            for v in 0..vectors {
                let first = 2 * (j0 + v * lanes);
                // Past the row (and, for the last channel, the buffer) where the parts
                // below are empty: hence wrapping, never dereferenced there.
                let at = self
                    .out
                    .wrapping_add(channel * out_plane + y * grids.out_columns + first);
                let first = first as isize;
                let (low, high) = S::zip(even[o][v], odd[o][v]);
                let second = first + lanes as isize;
                let (low_part, high_part) = (
                    S::part(Lanes::within(0, out_columns - first, lanes)),
                    S::part(Lanes::within(0, out_columns - second, lanes)),
                );
                S::store_part(at, low_part, low);
                S::store_part(at.wrapping_add(lanes), high_part, high);
            }
        }
    }
}

#[cfg(test)]
mod tests;
