//! Direct 1×1 and 3×3 convolutions (stride 1 or 2) on NCHW data: no im2col, no padding copy.
//!
//! Why: tract lowers these convolutions to a `Pad` node and a matrix product over an
//! im2col view, a poor fit for PIXOR's shapes (few output channels, inner dimensions of
//! 24 to 864); onnxruntime runs blocked direct kernels. This kernel, written once over
//! [`Simd`], keeps a register tile of output channels × vectors of one output row in
//! accumulators ([`Simd::conv_tile`]: on AVX-512 8 × 3 vectors for a 1×1 or a strided
//! 3×3, 6 × 4 for a 3×3; 6 × 2 on AVX2's 16 registers) and streams the input rows once per tile: each step is one load per
//! vector (a partial load at the image border, which stands in for the zero padding;
//! for a 3×3 at stride 2, two loads and their even lanes), one broadcast per channel and
//! a fused multiply-add per accumulator; a row's last tile takes only the vectors its
//! pixels need. A 1×1 at stride 2 first copies each chunk's even input pixels out
//! ([`subsample`]) and runs the stride-1 tiles over the copy. Bias, residual and ReLU
//! are applied before the single store, and the output (and residual) two tiles on is
//! prefetched. Output channels are taken a tile's worth at a time, the last block
//! padded with zero weights and never stored.
//!
//! [`DirectConv::new`] packs the weights once for the kernel path it will run on;
//! [`DirectConv::run`] splits output rows (or, for 1×1, pixel ranges) among the caller's
//! threads, each piece dispatched to that path.

use std::ops::Range;

use rayon::prelude::*;

use crate::kernels::simd::{dispatch, ConvTile, Simd, TileChannels, WithSimd};
use crate::options::Kernels;

mod subsample;
mod tile;

/// Bytes of input a chunk of output pixels reads, computed for every channel block before
/// moving on: it stays in L1/L2 between blocks.
const CHUNK_INPUT_BYTES: usize = 96 * 1024;
/// How many tiles ahead a 1×1's input, and every tile's output and residual, are
/// prefetched: without it the loads and stores wait on memory.
const PREFETCH_TILES: usize = 2;

/// The output channels of one tile of a convolution of `kind` on the kernel path `isa`
/// (resolved).
fn tile_channels(isa: Kernels, kind: ConvTile) -> usize {
    struct Channels(ConvTile);
    impl WithSimd for Channels {
        type Output = usize;
        #[inline(always)]
        unsafe fn with_simd<S: Simd>(self) -> usize {
            // SAFETY: `dispatch` runs this for `S` on a CPU that has it.
            unsafe { S::conv_tile(TileChannels, self.0) }
        }
    }
    dispatch(isa, Channels(kind))
}

/// What the convolution computes: `relu?(conv(x, W) + b [+ residual])`, padding
/// `kernel / 2` on every side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ConvGeometry {
    pub in_channels: usize,
    pub out_channels: usize,
    /// 1 or 3.
    pub kernel: usize,
    /// 1 or 2, along both axes.
    pub stride: usize,
}

impl ConvGeometry {
    /// ONNX's output size: floor((n + 2·pad − kernel) / stride) + 1 per axis.
    pub fn output_grid(&self, (rows, columns): (usize, usize)) -> (usize, usize) {
        let along =
            |n: usize| (n + 2 * (self.kernel / 2)).saturating_sub(self.kernel) / self.stride + 1;
        (along(rows), along(columns))
    }
}

#[derive(Debug, Clone)]
pub(crate) struct DirectConv {
    geometry: ConvGeometry,
    /// The kernel path it runs on, and its tile's output channels.
    isa: Kernels,
    channels: usize,
    /// `[blocks][in][ky][kx][channels]`: the weights a step broadcasts are adjacent;
    /// channels past `out_channels` in the last block are zero and never stored.
    packed: Vec<f32>,
    bias: Vec<f32>,
    relu: bool,
}

/// Bit for bit, so that NaN weights compare equal to themselves (tract compares ops).
impl PartialEq for DirectConv {
    fn eq(&self, other: &Self) -> bool {
        (self.geometry, self.isa, self.relu) == (other.geometry, other.isa, other.relu)
            && same_bits(&self.packed, &other.packed)
            && same_bits(&self.bias, &other.bias)
    }
}

impl Eq for DirectConv {}

/// What a run adds to the convolution before the ReLU.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Residual<'a> {
    None,
    /// A tensor of the output's shape.
    Separate(&'a [f32]),
    /// The output buffer holds it on entry: the sum is written in place, so that the
    /// residual's lines are written back rather than a fresh tensor's read for ownership.
    InOutput,
}

/// Input and output grids of one run, and where a tile's pixels are.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grids {
    pub in_rows: usize,
    pub in_columns: usize,
    pub out_rows: usize,
    pub out_columns: usize,
}

impl DirectConv {
    /// `weights` is ONNX's `[out][in][ky][kx]`, packed for the kernel path `isa` (a
    /// resolved [`Kernels`] this CPU runs). `None` when the shapes do not suit the kernel
    /// (kernel other than 1 or 3, stride other than 1 or 2, lengths that disagree).
    pub fn new(
        geometry: ConvGeometry,
        weights: &[f32],
        bias: &[f32],
        relu: bool,
        isa: Kernels,
    ) -> Option<DirectConv> {
        let ConvGeometry {
            in_channels,
            out_channels,
            kernel,
            stride,
        } = geometry;
        let taps = kernel * kernel;
        let fits = matches!(kernel, 1 | 3)
            && matches!(stride, 1 | 2)
            && out_channels > 0
            && in_channels > 0
            && weights.len() == out_channels * in_channels * taps
            && bias.len() == out_channels;
        if !fits {
            return None;
        }
        let channels = tile_channels(isa, ConvTile::of(kernel, stride));
        let blocks = out_channels.div_ceil(channels);
        let mut packed = vec![0.0; blocks * channels * in_channels * taps];
        for o in 0..out_channels {
            for step in 0..in_channels * taps {
                let (block, lane) = (o / channels, o % channels);
                packed[(block * in_channels * taps + step) * channels + lane] =
                    weights[o * in_channels * taps + step];
            }
        }
        let mut padded_bias = bias.to_vec();
        padded_bias.resize(blocks * channels, 0.0);
        Some(DirectConv {
            geometry,
            isa,
            channels,
            packed,
            bias: padded_bias,
            relu,
        })
    }

    /// The kernel path it runs on.
    pub fn isa(&self) -> Kernels {
        self.isa
    }

    /// Computes the whole output (`out_channels ×` [`ConvGeometry::output_grid`]) of an
    /// input of `in_channels × rows × columns`, on `threads` threads of the current rayon
    /// pool. Panics if a slice's length disagrees with the geometry.
    pub fn run(
        &self,
        input: (usize, usize),
        x: &[f32],
        residual: Residual<'_>,
        out: &mut [f32],
        threads: usize,
    ) {
        let g = self.geometry;
        let (out_rows, out_columns) = g.output_grid(input);
        let (in_plane, out_plane) = (input.0 * input.1, out_rows * out_columns);
        assert!(
            x.len() == g.in_channels * in_plane,
            "direct conv: input of {} floats for {g:?} over {input:?}",
            x.len()
        );
        assert!(
            out.len() == g.out_channels * out_plane,
            "direct conv: output of {} floats for {g:?} over {input:?}",
            out.len()
        );
        // One pointer for the output and an in-place residual: each further
        // `as_mut_ptr` would invalidate the pointers taken before it.
        let out_ptr = SharedOut(out.as_mut_ptr());
        let residual = match residual {
            Residual::None => None,
            Residual::Separate(r) => {
                assert!(
                    r.len() == out_plane * g.out_channels,
                    "direct conv: residual of {} floats, output {}",
                    r.len(),
                    out_plane * g.out_channels
                );
                Some(SharedOut(r.as_ptr().cast_mut()))
            }
            Residual::InOutput => Some(SharedOut(out_ptr.0)),
        };
        // A 1×1 at stride 1 has no row structure: its pixels are one long row.
        let grids = if g.kernel == 1 && g.stride == 1 {
            Grids {
                in_rows: 1,
                in_columns: in_plane,
                out_rows: 1,
                out_columns: out_plane,
            }
        } else {
            Grids {
                in_rows: input.0,
                in_columns: input.1,
                out_rows,
                out_columns,
            }
        };
        // Pieces of whole tiles of every path (a multiple of each one's pixels).
        const TILE: usize = 192;
        let pieces = if grids.out_rows == 1 {
            let columns = grids.out_columns;
            let chunk = columns.div_ceil(threads.max(1) * 4).div_ceil(TILE).max(1) * TILE;
            (0..columns)
                .step_by(chunk)
                .map(|s| (0..1, s..columns.min(s + chunk)))
                .collect::<Vec<_>>()
        } else {
            row_pieces(grids.out_rows, threads)
                .into_iter()
                .map(|rows| (rows, 0..grids.out_columns))
                .collect()
        };
        // A strided 1×1 reads one input pixel in two: each chunk's are copied out once
        // (every channel block would otherwise pick them out again, two loads and a
        // shuffle a vector) and the tiles run as a stride-1 1×1 over the copy.
        let subsample = g.kernel == 1 && g.stride == 2;
        let input_rows = if subsample {
            g.in_channels
        } else {
            g.in_channels * g.kernel * g.stride
        };
        let chunk_pixels = (CHUNK_INPUT_BYTES / (input_rows * 4) / TILE).max(1) * TILE;
        let work = |(rows, columns): (Range<usize>, Range<usize>)| {
            // The whole `SharedOut` (Sync), not its pointer field, is what the closure holds.
            let out_ptr = &out_ptr;
            let mut chunk_input = if subsample {
                vec![0.0f32; g.in_channels * chunk_pixels]
            } else {
                Vec::new()
            };
            let piece = tile::Piece {
                conv: self,
                x,
                residual: residual.map(|r| r.0.cast_const()),
                out: out_ptr.0,
                grids,
                rows,
                columns,
                chunk_pixels,
                chunk_input: subsample.then_some(&mut chunk_input[..]),
            };
            dispatch(self.isa, piece);
        };
        for_each_piece(pieces, threads, work);
    }
}

/// Whether two float slices hold the same bits (NaN weights equal to themselves).
pub(crate) fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Output rows split into about four pieces a thread, for the pool to balance.
pub(crate) fn row_pieces(rows: usize, threads: usize) -> Vec<Range<usize>> {
    let per = rows.div_ceil(threads.max(1) * 4).max(1);
    (0..rows)
        .step_by(per)
        .map(|s| s..rows.min(s + per))
        .collect()
}

/// Runs `work` on each piece: on the current rayon pool's threads, or in turn for one.
pub(crate) fn for_each_piece<T: Send>(
    pieces: Vec<T>,
    threads: usize,
    work: impl Fn(T) + Sync + Send,
) {
    if threads <= 1 {
        pieces.into_iter().for_each(work);
    } else {
        pieces.into_par_iter().for_each(work);
    }
}

/// The output pointer shared by the pieces, which write disjoint pixels.
#[derive(Clone, Copy)]
pub(crate) struct SharedOut(pub *mut f32);
// SAFETY: the pieces of one `run` write disjoint elements (see `run`), and `run` holds
// the `&mut` borrow of the output until they are done.
unsafe impl Sync for SharedOut {}
unsafe impl Send for SharedOut {}

#[cfg(test)]
pub(crate) mod tests;
