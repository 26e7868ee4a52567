//! The direct convolution's register tile, written once over [`Simd`].

use std::ops::Range;

use super::{subsample, DirectConv, Grids, PREFETCH_TILES};
use crate::kernels::simd::{ConvTile, Lanes, Simd, TileFn, WithSimd};

/// One piece of a run: output rows `rows` (pixels `columns` of each), on one thread.
pub(super) struct Piece<'a> {
    pub conv: &'a DirectConv,
    pub x: &'a [f32],
    /// The residual, of the output's length (it may be the output itself: each element
    /// is read before it is written, by the one tile that writes it).
    pub residual: Option<*const f32>,
    pub out: *mut f32,
    pub grids: Grids,
    pub rows: Range<usize>,
    pub columns: Range<usize>,
    /// Pixels of a chunk: its input stays in cache through every channel block.
    pub chunk_pixels: usize,
    /// For a strided 1×1, the copy of each chunk's even input pixels, `chunk_pixels` a
    /// channel.
    pub chunk_input: Option<&'a mut [f32]>,
}

impl WithSimd for Piece<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) {
        // The tile's shape as constants: the accumulators an array of exactly its size,
        // which the compiler keeps in registers.
        let g = self.conv.geometry;
        S::conv_tile(self, ConvTile::of(g.kernel, g.stride))
    }
}

impl TileFn for Piece<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn call<S: Simd, const C: usize, const V: usize>(self) {
        self.compute::<S, C, V>()
    }
}

impl Piece<'_> {
    #[inline(always)]
    fn compute<S: Simd, const C: usize, const V: usize>(mut self) {
        let conv = self.conv;
        let g = conv.geometry;
        debug_assert_eq!(conv.channels, C, "weights packed for another tile");
        let tile_pixels = V * S::LANES;
        let blocks = g.out_channels.div_ceil(conv.channels);
        let grids = self.grids;
        for y in self.rows.clone() {
            // Channel block outside the tiles of a chunk: the tiles write a block's output
            // planes at a time (all of them at once defeated the prefetchers), and the
            // chunk's input stays in L2 between blocks.
            for chunk in self.columns.clone().step_by(self.chunk_pixels) {
                let chunk_end = self.columns.end.min(chunk + self.chunk_pixels);
                let chunk_grids = Grids {
                    in_rows: 1,
                    in_columns: self.chunk_pixels,
                    ..grids
                };
                if let Some(copy) = self.chunk_input.as_deref_mut() {
                    // SAFETY: the reads are of row 2y of each input plane, at its even
                    // columns from 2 chunk (within the row: the output row's pixels map
                    // into it), the writes the first `chunk_end - chunk` floats of each
                    // channel's stretch of `chunk_pixels`.
                    unsafe {
                        subsample::even_pixels::<S>(
                            self.x,
                            grids,
                            2 * y,
                            2 * chunk,
                            chunk_end - chunk,
                            copy,
                            self.chunk_pixels,
                        )
                    };
                }
                for block in 0..blocks {
                    for x0 in (chunk..chunk_end).step_by(tile_pixels) {
                        let width = tile_pixels.min(chunk_end - x0);
                        let at = (y, x0);
                        let (input, input_grids, input_at) = match self.chunk_input.as_deref() {
                            Some(copy) => (copy, chunk_grids, (0, x0 - chunk)),
                            None => (self.x, grids, at),
                        };
                        let t = Tile {
                            conv,
                            x: input,
                            residual: self.residual,
                            out: self.out,
                            grids: input_grids,
                            block,
                            at,
                            input_at,
                            width,
                        };
                        // Kernel, stride and the vectors a tile takes as constants: the
                        // tap loops unroll and the partial loads' lanes stay in
                        // registers (as run-time values the 1×1s ran at half the speed).
                        // A row's last tile takes as many vectors as it has pixels for.
                        // SAFETY: the tile's reads stay inside its input (`x`, or the
                        // chunk's copy) and `residual` (partial loads, lengths asserted
                        // by `run`) and its writes are the pixels (y, x0..x0 + width) of
                        // the block's channels below `out_channels`, which no other
                        // piece writes (pieces partition output rows or pixels).
                        unsafe {
                            match (g.kernel, g.stride) {
                                (1, _) => t.run::<S, 1, 1, C, V>(),
                                (3, 1) => t.run::<S, 3, 1, C, V>(),
                                (3, 2) => t.run::<S, 3, 2, C, V>(),
                                _ => unreachable!(
                                    "DirectConv::new takes kernels 1 and 3, strides 1 and 2"
                                ),
                            }
                        }
                    }
                }
            }
        }
    }
}

/// A tile with its shape as constants: kernel, stride, channels, vectors, vectors used.
/// `EDGE`: whether any of its loads or stores is partial (a row's border or a row's last
/// tile); the other tiles, most of them, take whole vectors without a check a load.
struct Shaped<
    'a,
    const K: usize,
    const ST: usize,
    const C: usize,
    const V: usize,
    const W: usize,
    const EDGE: bool,
>(&'a Tile<'a>);

impl<
        const K: usize,
        const ST: usize,
        const C: usize,
        const V: usize,
        const W: usize,
        const EDGE: bool,
    > WithSimd for Shaped<'_, K, ST, C, V, W, EDGE>
{
    type Output = ();

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) {
        // SAFETY: `Simd::apart` runs this for `S`, within the piece's run (see `compute`).
        unsafe { self.0.compute::<S, K, ST, C, V, W, EDGE>() }
    }
}

/// One tile: the block's channels, output pixels `at = (y, x0..x0 + width)`, whose input
/// is taken as if they were the output pixels `input_at = (y_in, x0_in..)` of `grids`'
/// input (the same place, but for a subsampled chunk).
struct Tile<'a> {
    conv: &'a DirectConv,
    x: &'a [f32],
    residual: Option<*const f32>,
    out: *mut f32,
    grids: Grids,
    block: usize,
    at: (usize, usize),
    input_at: (usize, usize),
    width: usize,
}

impl Tile<'_> {
    /// The tile for kernel `K`, stride `ST`, `C` channels, with as many of its `V`
    /// vectors as its width needs.
    #[inline(always)]
    unsafe fn run<S: Simd, const K: usize, const ST: usize, const C: usize, const V: usize>(&self) {
        // In a function of its own (see `Simd::apart`).
        let lanes = S::LANES;
        // Whether every load of the tile lies in its input row and every store in the
        // output row's pixels of the piece: then no part is needed.
        let pad = (K / 2) as isize;
        let first = (ST * self.input_at.1) as isize - pad;
        let reach = (ST * V * lanes) as isize + K as isize - 1 + if ST == 2 { 1 } else { 0 };
        let inside = first >= 0 && first + reach <= self.grids.in_columns as isize;
        let whole = self.width == V * lanes && inside;
        match (self.width.div_ceil(lanes), whole) {
            (_, true) => S::apart(Shaped::<K, ST, C, V, V, false>(self)),
            (1, false) => S::apart(Shaped::<K, ST, C, V, 1, true>(self)),
            (2, false) if V >= 2 => S::apart(Shaped::<K, ST, C, V, 2, true>(self)),
            (3, false) if V >= 3 => S::apart(Shaped::<K, ST, C, V, 3, true>(self)),
            (_, false) => S::apart(Shaped::<K, ST, C, V, V, true>(self)),
        }
    }

    /// `W` of the tile's `V` vectors; partial loads and stores only if `EDGE`.
    #[inline(always)]
    unsafe fn compute<
        S: Simd,
        const K: usize,
        const ST: usize,
        const C: usize,
        const V: usize,
        const W: usize,
        const EDGE: bool,
    >(
        &self,
    ) {
        let conv = self.conv;
        let g = conv.geometry;
        let (channels, vectors) = (C, V);
        let (y, x0) = self.at;
        let (y_in, x0_in) = self.input_at;
        let grids = self.grids;
        // A strided 1×1 runs as a stride-1 one over its chunk's copy.
        debug_assert!(
            g.kernel == K && (g.stride == ST || (K, ST) == (1, 1)),
            "tile::<{K}, {ST}> for {g:?}"
        );
        let lanes = S::LANES;
        let pad = (K / 2) as isize;
        let in_plane = grids.in_rows * grids.in_columns;
        let out_plane = grids.out_rows * grids.out_columns;
        let taps = K * K;
        // Per vector v and tap kx: the first input column read and the lanes of the (one
        // or, at stride 2, two) loads: lanes outside the row are the zero padding.
        let in_end = grids.in_columns as isize;
        let mut first_column = [[0isize; 3]; W];
        let whole = S::part(Lanes::all(lanes));
        let mut load_parts = [[[whole; 2]; 3]; W];
        let mut out_parts = [whole; W];
        for v in 0..W {
            let out_first = (x0 + v * lanes) as isize;
            let out_lanes = Lanes::within(0, (x0 + self.width) as isize - out_first, lanes);
            out_parts[v] = S::part(out_lanes);
            for kx in 0..K {
                let first = ST as isize * (x0_in + v * lanes) as isize + kx as isize - pad;
                first_column[v][kx] = first;
                load_parts[v][kx] = if ST == 1 {
                    // Within the row and within the tile's pixels.
                    let row = Lanes::within(first, in_end, lanes);
                    let both = Lanes {
                        lo: row.lo.max(out_lanes.lo),
                        hi: row.hi.min(out_lanes.hi),
                    };
                    [S::part(both); 2]
                } else {
                    [
                        S::part(Lanes::within(first, in_end, lanes)),
                        S::part(Lanes::within(first + lanes as isize, in_end, lanes)),
                    ]
                };
            }
        }
        let bias = conv.bias.as_ptr().add(self.block * channels);
        let mut acc = [[S::zero(); W]; C];
        for (o, row) in acc.iter_mut().enumerate() {
            *row = [S::splat(*bias.add(o)); W];
        }
        let weights = conv
            .packed
            .as_ptr()
            .add(self.block * g.in_channels * taps * channels);
        let xp = self.x.as_ptr();
        let prefetch = self.block == 0 && K == 1;
        // One input channel's taps into the accumulators.
        macro_rules! channel {
            ($c:expr) => {{
                let c: usize = $c;
                for ky in 0..K {
                    let yi = (ST * y_in) as isize + ky as isize - pad;
                    if yi < 0 || yi >= grids.in_rows as isize {
                        continue;
                    }
                    let row = (c * in_plane + yi as usize * grids.in_columns) as isize;
                    if prefetch {
                        // The input rows of the tile after next, on the first channel block's
                        // pass (the others find them in cache): with up to 192 channel planes
                        // read at once the hardware prefetchers lose track.
                        for v in 0..W * ST {
                            let ahead = row
                                + first_column[0][0]
                                + (ST * vectors * lanes * PREFETCH_TILES + v * lanes) as isize;
                            S::prefetch(xp.wrapping_offset(ahead).cast());
                        }
                    }
                    for kx in 0..K {
                        let w = weights.add(((c * K + ky) * K + kx) * channels);
                        let mut xv = [S::zero(); W];
                        for (v, xv) in xv.iter_mut().enumerate() {
                            // Lanes outside a part are never read, so the address may lie
                            // before the row (the left border) or past it.
                            let at = xp.wrapping_offset(row + first_column[v][kx]);
                            let [lo, hi] = load_parts[v][kx];
                            *xv = if ST == 1 {
                                load::<S, EDGE>(at, lo)
                            } else {
                                S::even(
                                    load::<S, EDGE>(at, lo),
                                    S::load_part(at.wrapping_add(lanes), hi),
                                )
                            };
                        }
                        for (o, row_acc) in acc.iter_mut().enumerate() {
                            let wb = S::splat(*w.add(o));
                            for v in 0..W {
                                row_acc[v] = S::mul_add(wb, xv[v], row_acc[v]);
                            }
                        }
                    }
                }
            }};
        }
        // One input channel a step: unrolling four of them into one step of the 1×1s
        // spilled the accumulators of the widest tiles.
        for c in 0..g.in_channels {
            channel!(c);
        }
        let zero = S::zero();
        let out = self.out;
        for (o, row_acc) in acc.iter().enumerate() {
            let channel = self.block * channels + o;
            if channel >= g.out_channels {
                break;
            }
            for v in 0..W {
                let at = channel * out_plane + y * grids.out_columns + x0 + v * lanes;
                let mut value = row_acc[v];
                // The same vector two tiles on: without it the stores and the residual's
                // loads wait on memory.
                let ahead = at + vectors * lanes * PREFETCH_TILES;
                S::prefetch(out.wrapping_add(ahead).cast());
                if let Some(r) = self.residual {
                    S::prefetch(r.wrapping_add(ahead).cast());
                    let part = out_parts[v];
                    value = S::add(value, load::<S, EDGE>(r.wrapping_add(at), part));
                }
                if conv.relu {
                    value = S::max(value, zero);
                }
                store::<S, EDGE>(out.wrapping_add(at), out_parts[v], value);
            }
        }
    }
}

/// A partial load where the tile is at an edge, a whole one elsewhere.
#[inline(always)]
unsafe fn load<S: Simd, const EDGE: bool>(p: *const f32, part: S::Part) -> S::F {
    if EDGE {
        S::load_part(p, part)
    } else {
        S::load(p)
    }
}

/// A partial store where the tile is at an edge, a whole one elsewhere.
#[inline(always)]
unsafe fn store<S: Simd, const EDGE: bool>(p: *mut f32, part: S::Part, v: S::F) {
    if EDGE {
        S::store_part(p, part, v)
    } else {
        S::store(p, v)
    }
}
