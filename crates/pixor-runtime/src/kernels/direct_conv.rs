//! Direct 1×1 and 3×3 convolutions (stride 1 or 2) on NCHW data with AVX-512: no im2col, no padding copy.
//!
//! Why: tract lowers these convolutions to a `Pad` node and a matrix product over an
//! im2col view and reaches 20–50 GFLOP/s here on PIXOR's shapes (few output channels,
//! inner dimensions of 24 to 864); onnxruntime's blocked direct kernels reach ~100. This
//! kernel keeps 8 output channels × 48 pixels of one output row in 24 AVX-512
//! accumulators and streams the input rows once per tile: each step is 3 vector loads
//! (masked at the image border, which stands in for the zero padding; for a 3×3 at
//! stride 2, two loads and a permute keeping the even lanes), 8 broadcasts and 24 fused
//! multiply-adds; a row's last tile takes only the vectors its pixels need. A 1×1 at
//! stride 2 first copies each chunk's even input pixels out ([`subsample`]) and runs the
//! stride-1 tiles over the copy. Bias, residual and ReLU are applied before the single
//! store, and the output (and residual) two tiles on is prefetched. Output channels are
//! taken 8 at a time, the last block padded with zero weights and never stored.
//!
//! [`DirectConv::new`] packs the weights once; [`DirectConv::run`] splits output rows
//! (or, for 1×1, pixel ranges) among the caller's threads. [`available`] says whether the
//! CPU can run it; without AVX-512 the caller keeps tract's kernels.

use std::ops::Range;

use rayon::prelude::*;

use crate::kernels::cpu;
use crate::options::Kernels;

mod subsample;

/// Output channels per tile: one broadcast weight per channel and step.
const CHANNELS: usize = 8;
/// 16-float vectors per tile along the output row.
const VECTORS: usize = 3;
const LANES: usize = 16;
const TILE: usize = VECTORS * LANES;
/// Bytes of input a chunk of output pixels reads, computed for every channel block before
/// moving on: it stays in L1/L2 between blocks.
const CHUNK_INPUT_BYTES: usize = 96 * 1024;
/// How many tiles ahead a 1×1's input (measured here: 96→24 over 400×350 took 14 ms with
/// it, 23–25 without; the other shapes unchanged within the noise), and every tile's
/// output and residual, are prefetched.
const PREFETCH_TILES: usize = 2;
/// Input channels a 1×1 tile's loop takes per iteration.
const CHANNEL_UNROLL: usize = 4;

/// Whether a model loaded with the kernel path `isa` runs [`DirectConv`]: AVX-512 only
/// (elsewhere the 3×3s and the transposed convolutions stay on tract, the 1×1s go to
/// sgemm).
pub(crate) fn runs_on(isa: Kernels) -> bool {
    isa == Kernels::Avx512 && cpu::has_avx512()
}

/// Whether the CPU can run [`DirectConv`] at all.
pub(crate) fn cpu_has_avx512() -> bool {
    cpu::has_avx512()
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
    /// `[blocks][in][ky][kx][8]`: the 8 weights a step broadcasts are adjacent; channels
    /// past `out_channels` in the last block are zero and never stored.
    packed: Vec<f32>,
    bias: Vec<f32>,
    relu: bool,
}

/// Bit for bit, so that NaN weights compare equal to themselves (tract compares ops).
impl PartialEq for DirectConv {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry
            && self.relu == other.relu
            && same_bits(&self.packed, &other.packed)
            && same_bits(&self.bias, &other.bias)
    }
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
    /// `weights` is ONNX's `[out][in][ky][kx]`. `None` when the shapes do not suit the
    /// kernel (kernel other than 1 or 3, stride other than 1 or 2, lengths that disagree).
    pub fn new(
        geometry: ConvGeometry,
        weights: &[f32],
        bias: &[f32],
        relu: bool,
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
        let blocks = out_channels.div_ceil(CHANNELS);
        let mut packed = vec![0.0; blocks * CHANNELS * in_channels * taps];
        for o in 0..out_channels {
            for step in 0..in_channels * taps {
                let (block, lane) = (o / CHANNELS, o % CHANNELS);
                packed[(block * in_channels * taps + step) * CHANNELS + lane] =
                    weights[o * in_channels * taps + step];
            }
        }
        let mut padded_bias = bias.to_vec();
        padded_bias.resize(blocks * CHANNELS, 0.0);
        Some(DirectConv {
            geometry,
            packed,
            bias: padded_bias,
            relu,
        })
    }

    /// Computes the whole output (`out_channels ×` [`ConvGeometry::output_grid`]) of an
    /// input of `in_channels × rows × columns`, on `threads` threads of the current rayon
    /// pool. Panics if a slice's length disagrees with the geometry or the CPU lacks
    /// AVX-512 (callers check [`available`] when they build it).
    pub fn run(
        &self,
        input: (usize, usize),
        x: &[f32],
        residual: Option<&[f32]>,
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
        if let Some(r) = residual {
            assert!(
                r.len() == out.len(),
                "direct conv: residual of {} floats, output {}",
                r.len(),
                out.len()
            );
        }
        assert!(cpu_has_avx512(), "direct conv needs AVX-512");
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
        // permute a vector) and the tiles run as a stride-1 1×1 over the copy.
        let subsample = g.kernel == 1 && g.stride == 2;
        let input_rows = if subsample {
            g.in_channels
        } else {
            g.in_channels * g.kernel * g.stride
        };
        let chunk_pixels = (CHUNK_INPUT_BYTES / (input_rows * 4) / TILE).max(1) * TILE;
        let out_ptr = SharedOut(out.as_mut_ptr());
        let work = |(rows_range, cols): (Range<usize>, Range<usize>)| {
            let out_ptr = &out_ptr;
            let mut chunk_input = if subsample {
                vec![0.0f32; g.in_channels * chunk_pixels]
            } else {
                Vec::new()
            };
            for y in rows_range {
                // Channel block outside the tiles of a chunk: the tiles write 8 output
                // planes at a time (96 concurrent write streams defeated the
                // prefetchers), and the chunk's input stays in L2 between blocks.
                for chunk in (cols.start..cols.end).step_by(chunk_pixels) {
                    let chunk_end = cols.end.min(chunk + chunk_pixels);
                    if subsample {
                        // SAFETY: AVX-512 checked above; the reads are of row 2y of each
                        // input plane, masked to its columns, and the writes the first
                        // `chunk_end - chunk` floats of each channel's stretch.
                        unsafe {
                            subsample::even_pixels(
                                x,
                                grids,
                                2 * y,
                                2 * chunk,
                                chunk_end - chunk,
                                &mut chunk_input,
                                chunk_pixels,
                            )
                        };
                    }
                    let chunk_grids = Grids {
                        in_rows: 1,
                        in_columns: chunk_pixels,
                        ..grids
                    };
                    for block in 0..g.out_channels.div_ceil(CHANNELS) {
                        for x0 in (chunk..chunk_end).step_by(TILE) {
                            let width = TILE.min(chunk_end - x0);
                            // Kernel and stride as constants: the tap loops unroll and the
                            // load masks stay in registers. As run-time values the 1×1s ran
                            // at half the speed (192→48 over 200×175 at 1 thread: 57 against
                            // 108 GFLOP/s; the header's 3×3 99 against 132).
                            // SAFETY: AVX-512 checked above; the tile's reads stay inside
                            // its input (`x`, or the chunk's copy) and `residual` (masked
                            // loads, lengths asserted above) and its writes are the pixels
                            // (y, x0..x0 + width) of the block's channels below
                            // `out_channels`, which no other piece writes (pieces
                            // partition output rows or pixels).
                            // A row's last tile takes as many vectors as it has pixels for
                            // (the header's 175 columns end in a tile of 31: 2 vectors, not 3).
                            unsafe {
                                let at = (y, x0);
                                let (input, input_grids, input_at) = if subsample {
                                    (&chunk_input[..], chunk_grids, (0, x0 - chunk))
                                } else {
                                    (x, grids, at)
                                };
                                macro_rules! tile {
                                    ($k:literal, $s:literal) => {
                                        match width.div_ceil(LANES) {
                                            1 => self.tile::<$k, $s, 1>(
                                                input,
                                                residual,
                                                out_ptr.0,
                                                input_grids,
                                                block,
                                                at,
                                                input_at,
                                                width,
                                            ),
                                            2 => self.tile::<$k, $s, 2>(
                                                input,
                                                residual,
                                                out_ptr.0,
                                                input_grids,
                                                block,
                                                at,
                                                input_at,
                                                width,
                                            ),
                                            _ => self.tile::<$k, $s, VECTORS>(
                                                input,
                                                residual,
                                                out_ptr.0,
                                                input_grids,
                                                block,
                                                at,
                                                input_at,
                                                width,
                                            ),
                                        }
                                    };
                                }
                                match (g.kernel, g.stride) {
                                    (1, 1) | (1, 2) => tile!(1, 1),
                                    (3, 1) => tile!(3, 1),
                                    (3, 2) => tile!(3, 2),
                                    _ => unreachable!(
                                        "DirectConv::new takes kernels 1 and 3, strides 1 and 2"
                                    ),
                                }
                            };
                        }
                    }
                }
            }
        };
        for_each_piece(pieces, threads, work);
    }

    /// One tile: channels `block*8..block*8+8`, output pixels `(y, x0..x0+width)`, whose
    /// input is taken as if they were the output pixels `(y_in, x0_in..)` of `grids`'
    /// input (the same place, but for a subsampled chunk, see [`Self::run`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const K: usize, const S: usize, const V: usize>(
        &self,
        x: &[f32],
        residual: Option<&[f32]>,
        out: *mut f32,
        grids: Grids,
        block: usize,
        (y, x0): (usize, usize),
        (y_in, x0_in): (usize, usize),
        width: usize,
    ) {
        use std::arch::x86_64::*;
        let g = self.geometry;
        // A strided 1×1 runs as a stride-1 one over its chunk's copy.
        debug_assert!(
            g.kernel == K && (g.stride == S || (K, S) == (1, 1)),
            "tile::<{K}, {S}> for {g:?}"
        );
        let (k, s) = (K, S);
        let pad = (k / 2) as isize;
        let in_plane = grids.in_rows * grids.in_columns;
        let out_plane = grids.out_rows * grids.out_columns;
        let taps = k * k;
        // Per vector v and tap kx: the first input column read and the masks of the (one
        // or, at stride 2, two) loads: lanes outside the row are the zero padding.
        let in_end = grids.in_columns as isize;
        let mut first_column = [[0isize; 3]; V];
        let mut load_masks = [[[0u16; 2]; 3]; V];
        let mut out_masks = [0u16; V];
        for v in 0..V {
            let out_first = (x0 + v * LANES) as isize;
            out_masks[v] = lanes_within(out_first, (x0 + width) as isize);
            for kx in 0..k {
                let first = s as isize * (x0_in + v * LANES) as isize + kx as isize - pad;
                first_column[v][kx] = first;
                if s == 1 {
                    load_masks[v][kx] = [out_masks[v] & lanes_within(first, in_end), 0];
                } else {
                    load_masks[v][kx] = [
                        lanes_within(first, in_end),
                        lanes_within(first + LANES as isize, in_end),
                    ];
                }
            }
        }
        let evens = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
        let bias = self.bias.as_ptr().add(block * CHANNELS);
        let mut acc = [[_mm512_setzero_ps(); V]; CHANNELS];
        for (o, row) in acc.iter_mut().enumerate() {
            let b = _mm512_set1_ps(*bias.add(o));
            for a in row.iter_mut() {
                *a = b;
            }
        }
        let weights = self
            .packed
            .as_ptr()
            .add(block * g.in_channels * taps * CHANNELS);
        let xp = x.as_ptr();
        let prefetch = block == 0 && k == 1;
        // One input channel's taps into the accumulators.
        macro_rules! channel {
            ($c:expr) => {{
                let c: usize = $c;
                for ky in 0..k {
                    let yi = (s * y_in) as isize + ky as isize - pad;
                    if yi < 0 || yi >= grids.in_rows as isize {
                        continue;
                    }
                    let row = (c * in_plane + yi as usize * grids.in_columns) as isize;
                    if prefetch {
                        // The input rows of the tile after next, on the first channel block's
                        // pass (the others find them in cache): with up to 192 channel planes
                        // read at once the hardware prefetchers lose track.
                        for v in 0..V * s {
                            let ahead = row
                                + first_column[0][0]
                                + (s * V * LANES * PREFETCH_TILES + v * LANES) as isize;
                            _mm_prefetch::<_MM_HINT_T0>(xp.wrapping_offset(ahead) as *const i8);
                        }
                    }
                    for kx in 0..k {
                        let w = weights.add(((c * k + ky) * k + kx) * CHANNELS);
                        let mut xv = [_mm512_setzero_ps(); V];
                        for v in 0..V {
                            // Masked-off lanes are never read, so the address may lie before
                            // the row (the left border) or past it.
                            let at = xp.wrapping_offset(row + first_column[v][kx]);
                            let [lo_mask, hi_mask] = load_masks[v][kx];
                            xv[v] = if s == 1 {
                                _mm512_maskz_loadu_ps(lo_mask, at)
                            } else {
                                let lo = _mm512_maskz_loadu_ps(lo_mask, at);
                                let hi = _mm512_maskz_loadu_ps(hi_mask, at.wrapping_add(LANES));
                                _mm512_permutex2var_ps(lo, evens, hi)
                            };
                        }
                        for (o, row_acc) in acc.iter_mut().enumerate() {
                            let wb = _mm512_set1_ps(*w.add(o));
                            for v in 0..V {
                                row_acc[v] = _mm512_fmadd_ps(wb, xv[v], row_acc[v]);
                            }
                        }
                    }
                }
            }};
        }
        // A 1×1 tile does one channel's 24 multiply-adds per step: in groups of
        // CHANNEL_UNROLL the loop's own instructions weigh less (192→48 over 200×175 in
        // isolation: 81–106 against 125 GFLOP/s). A 3×3's nine taps already amortize it.
        let whole = if k == 1 {
            g.in_channels - g.in_channels % CHANNEL_UNROLL
        } else {
            0
        };
        let mut c0 = 0;
        while c0 < whole {
            for u in 0..CHANNEL_UNROLL {
                channel!(c0 + u);
            }
            c0 += CHANNEL_UNROLL;
        }
        for c in whole..g.in_channels {
            channel!(c);
        }
        let zero = _mm512_setzero_ps();
        for (o, row_acc) in acc.iter().enumerate() {
            let channel = block * CHANNELS + o;
            if channel >= g.out_channels {
                break;
            }
            for v in 0..V {
                let at = channel * out_plane + y * grids.out_columns + x0 + v * LANES;
                let mut value = row_acc[v];
                // The same vector two tiles on: without it the stores and the residual's
                // loads wait on memory (a 1×1 96→24 over 400×350 at 2 threads, 6.6 against
                // 5.3 ms; 96→192 at stride 2, 23 against 17; the 3×3s within the noise).
                let ahead = at + V * LANES * PREFETCH_TILES;
                _mm_prefetch::<_MM_HINT_T0>(out.wrapping_add(ahead) as *const i8);
                if let Some(r) = residual {
                    _mm_prefetch::<_MM_HINT_T0>(r.as_ptr().wrapping_add(ahead) as *const i8);
                    value = _mm512_add_ps(
                        value,
                        _mm512_maskz_loadu_ps(out_masks[v], r.as_ptr().wrapping_add(at)),
                    );
                }
                if self.relu {
                    value = _mm512_max_ps(value, zero);
                }
                _mm512_mask_storeu_ps(out.wrapping_add(at), out_masks[v], value);
            }
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const K: usize, const S: usize, const V: usize>(
        &self,
        _: &[f32],
        _: Option<&[f32]>,
        _: *mut f32,
        _: Grids,
        _: usize,
        _: (usize, usize),
        _: (usize, usize),
        _: usize,
    ) {
        unreachable!("cpu_has_avx512() is false off x86_64")
    }
}

/// The lanes `first..first + 16` of a vector that lie in `0..end`, as a load or store mask.
pub(crate) fn lanes_within(first: isize, end: isize) -> u16 {
    let lo = (-first).clamp(0, LANES as isize) as u32;
    let hi = (end - first).clamp(0, LANES as isize) as u32;
    let below = |n: u32| if n >= 16 { u16::MAX } else { (1u16 << n) - 1 };
    below(hi) & !below(lo)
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
struct SharedOut(*mut f32);
// SAFETY: the pieces of one `run` write disjoint elements (see `run`), and `run` holds
// the `&mut` borrow of the output until they are done.
unsafe impl Sync for SharedOut {}

#[cfg(test)]
pub(crate) mod tests;
