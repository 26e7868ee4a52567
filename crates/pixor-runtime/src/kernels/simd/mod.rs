//! One trait over the vector units the kernels run on, and the dispatch to an instruction set.
//!
//! Each kernel is written once, generic over [`Simd`], and runs on every instruction set
//! through [`dispatch`]: its body is instantiated inside a function compiled for that
//! instruction set (`#[target_feature]`), so the trait's methods, all `#[inline(always)]`,
//! become its instructions. The implementations are zero-sized tokens: `Avx512`
//! (16 lanes, 32 registers), `Avx2` (AVX2 + FMA, 8 lanes, 16 registers), `Neon`
//! (aarch64, 4 lanes, 32 registers) and `Portable` (plain Rust over 8-lane arrays,
//! whatever the compiler makes of them). Kernels size their register tiles per token.
//!
//! The trait holds exactly what the kernels need: loads and stores of whole vectors and
//! of a contiguous part of one (a row's border: only the part's addresses are touched),
//! fused multiply-add, the even lanes of two vectors (stride 2), two vectors interleaved
//! (the transposed convolution's output), and for the voxelizer's classification the
//! float and integer lane arithmetic, compares and left-packing of the kept lanes.
//!
//! Why a trait of our own rather than `pulp` or `macerator`: `pulp`'s `Simd` has the
//! loads, masked tails and (de)interleaving the convolutions need, but neither the
//! left-packing of kept lanes the voxelizer needs (`vpcompressd`, a table on AVX2 and
//! NEON) nor prefetches, its AVX-512 tier is behind an opt-in feature and its method
//! names still change between releases; `macerator` has no masked loads. The kernels use
//! about thirty operations, most of them one or two intrinsics per instruction set (NEON
//! has no masked loads: a partial load there goes lane by lane, as in `pulp`, and only
//! at a row's ends).

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "aarch64")]
mod neon;
mod portable;

use portable::Portable;

use crate::kernels::cpu;
use crate::options::Kernels;

/// The lanes `lo..hi` of a vector: the part of it a partial load or store touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Lanes {
    pub lo: usize,
    pub hi: usize,
}

impl Lanes {
    /// The lanes of a `lanes`-wide vector whose lane 0 is at index `first` of a row of
    /// `end` elements that lie in the row: `0 <= first + lane < end`.
    #[inline(always)]
    pub fn within(first: isize, end: isize, lanes: usize) -> Lanes {
        let lo = (-first).clamp(0, lanes as isize) as usize;
        let hi = (end - first).clamp(0, lanes as isize) as usize;
        Lanes { lo, hi: hi.max(lo) }
    }

    /// All `lanes` lanes.
    #[inline(always)]
    pub fn all(lanes: usize) -> Lanes {
        Lanes { lo: 0, hi: lanes }
    }

    #[inline(always)]
    pub fn is_all(self, lanes: usize) -> bool {
        self.lo == 0 && self.hi == lanes
    }

    /// As a bit mask: bit `i` set for lane `i` in `lo..hi`.
    #[cfg(any(target_arch = "x86_64", test))]
    #[inline(always)]
    pub fn bits(self) -> u32 {
        let below = |n: usize| if n >= 32 { u32::MAX } else { (1u32 << n) - 1 };
        below(self.hi) & !below(self.lo)
    }
}

/// A vector unit, as the kernels use it: `F` holds `LANES` f32, `I` as many i32, `M` a
/// per-lane mask as compares give it.
///
/// # Safety
/// Every method may use the instruction set's intrinsics: call them only where the CPU
/// has the instruction set, from code [`dispatch`] runs (where they are inlined into a
/// function compiled for it). Pointer arguments follow each method's contract.
pub(crate) unsafe trait Simd: Copy + Send + Sync + 'static {
    /// `LANES` f32.
    type F: Copy;
    /// `LANES` i32 (or u32, as the method says).
    type I: Copy;
    /// A per-lane mask.
    type M: Copy;
    /// A [`Lanes`] as this instruction set's partial loads and stores take it (a mask
    /// register, a mask vector), made once by [`Simd::part`] and reused.
    type Part: Copy;
    /// Lanes of a vector.
    const LANES: usize;

    /// Runs `tile` with the direct convolution's register tile for `kind`, `C` output
    /// channels × `V` vectors of one output row: as many accumulators as the register
    /// file holds beside a vector per load and one broadcast, shaped by measurement on
    /// x86 (the 1×1s are bound by memory, the 3×3s by the multiply-adds, the strided
    /// 3×3s by their two loads and a shuffle a vector). Only the token's own shapes are
    /// instantiated.
    ///
    /// # Safety
    /// The CPU has this instruction set.
    unsafe fn conv_tile<F: TileFn>(tile: F, kind: ConvTile) -> F::Output;
    /// As [`Simd::conv_tile`], the transposed convolution's tile: `C` output channels ×
    /// `V` vectors of input columns, each with an even and an odd accumulator.
    ///
    /// # Safety
    /// As [`Simd::conv_tile`].
    unsafe fn deconv_tile<F: TileFn>(tile: F) -> F::Output;

    unsafe fn zero() -> Self::F;
    unsafe fn splat(x: f32) -> Self::F;
    /// A whole vector from `p` (no alignment needed).
    unsafe fn load(p: *const f32) -> Self::F;
    unsafe fn store(p: *mut f32, v: Self::F);
    /// `lanes` for [`Simd::load_part`] and [`Simd::store_part`].
    unsafe fn part(lanes: Lanes) -> Self::Part;
    /// The part's lanes from `p + lane`, zero elsewhere; only the part's addresses are read.
    unsafe fn load_part(p: *const f32, part: Self::Part) -> Self::F;
    /// The part's lanes of `v` to `p + lane`; only the part's addresses are written.
    unsafe fn store_part(p: *mut f32, part: Self::Part, v: Self::F);
    /// `a * b + c`, fused where the instruction set has it.
    unsafe fn mul_add(a: Self::F, b: Self::F, c: Self::F) -> Self::F;
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn div(a: Self::F, b: Self::F) -> Self::F;
    /// The larger of each lane; where a lane holds NaN or zeros of both signs the result
    /// is the instruction set's (the kernels take `max(x, 0)` of finite sums only).
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F;
    /// Rounded towards −∞.
    unsafe fn floor(a: Self::F) -> Self::F;
    /// Lanes 0, 2, 4, … of `lo` then `hi` (`lo`'s even lanes first).
    unsafe fn even(lo: Self::F, hi: Self::F) -> Self::F;
    /// `[e0, o0, e1, o1, …]`: the first `LANES` of it, then the rest.
    unsafe fn zip(even: Self::F, odd: Self::F) -> (Self::F, Self::F);
    /// Asks for the cache line of `p` (any address: a prefetch never faults).
    unsafe fn prefetch(p: *const u8);
    /// Runs `kernel` in a function of its own, compiled for this instruction set and
    /// never inlined into the caller: for a kernel's inner tile, which the compiler then
    /// optimizes alone (inlined into a large loop nest, its accumulators were spilled).
    unsafe fn apart<K: WithSimd>(kernel: K) -> K::Output;

    /// `LANES` points of `[x, y, z, r]` from `p`, as one vector per coordinate.
    unsafe fn load_points(p: *const [f32; 4]) -> [Self::F; 4];
    /// Lanes where `a >= b` (false where either is NaN).
    unsafe fn ge(a: Self::F, b: Self::F) -> Self::M;
    /// Lanes where `a < b` (false where either is NaN).
    unsafe fn lt(a: Self::F, b: Self::F) -> Self::M;
    /// Lanes where `a == b` (false where either is NaN).
    unsafe fn eq(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn and(a: Self::M, b: Self::M) -> Self::M;
    unsafe fn or(a: Self::M, b: Self::M) -> Self::M;
    /// Bit `i` set where lane `i` is.
    unsafe fn bits(m: Self::M) -> u32;
    unsafe fn splat_i(x: i32) -> Self::I;
    /// Truncated towards zero (lanes out of i32's range: any value).
    unsafe fn to_i(a: Self::F) -> Self::I;
    /// `a * b + c` in wrapping 32-bit arithmetic.
    unsafe fn mul_add_i(a: Self::I, b: Self::I, c: Self::I) -> Self::I;
    /// `b` where `m`, else `a`.
    unsafe fn select_i(m: Self::M, a: Self::I, b: Self::I) -> Self::I;
    /// Bit `i` set where lane `i` of `a`, as u32, is at or past `b` (as u32).
    unsafe fn ge_u32(a: Self::I, b: u32) -> u32;
    /// The lanes of `v` whose bit is set in `keep`, in order, to `p..p + LANES`: the
    /// lanes after them are written with anything. `p` has `LANES` writable values.
    unsafe fn compress_store_i(p: *mut u32, keep: u32, v: Self::I);
    /// As [`Self::compress_store_i`], for floats.
    unsafe fn compress_store_f(p: *mut f32, keep: u32, v: Self::F);
}

/// Which convolutions a register tile is shaped for ([`Simd::conv_tile`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ConvTile {
    /// 1×1, either stride.
    Pointwise,
    /// 3×3, stride 1.
    Spatial,
    /// 3×3, stride 2.
    SpatialStrided,
}

impl ConvTile {
    /// The tile kind of a `kernel` × `kernel` convolution of stride `stride`.
    pub(crate) fn of(kernel: usize, stride: usize) -> ConvTile {
        match (kernel, stride) {
            (1, _) => ConvTile::Pointwise,
            (_, 1) => ConvTile::Spatial,
            _ => ConvTile::SpatialStrided,
        }
    }
}

/// A kernel body for one register tile shape, given by [`Simd::conv_tile`] or
/// [`Simd::deconv_tile`]: its accumulators are arrays of exactly that size, which the
/// compiler keeps in registers.
pub(crate) trait TileFn {
    type Output;
    /// # Safety
    /// The CPU has `S`'s instruction set (the caller runs inside [`dispatch`]).
    unsafe fn call<S: Simd, const C: usize, const V: usize>(self) -> Self::Output;
}

/// The tile's output channels `C`, as a [`TileFn`]: what the convolutions pack their
/// weights by, asked of [`Simd::conv_tile`] or [`Simd::deconv_tile`] at load time.
pub(crate) struct TileChannels;

impl TileFn for TileChannels {
    type Output = usize;
    unsafe fn call<S: Simd, const C: usize, const V: usize>(self) -> usize {
        C
    }
}

/// A kernel's body, run for one instruction set by [`dispatch`]. Implementations mark
/// `with_simd` `#[inline(always)]`, so that it is compiled inside the function for
/// that instruction set.
pub(crate) trait WithSimd {
    type Output;
    /// # Safety
    /// The CPU has `S`'s instruction set: only [`dispatch`] (which checks it) and
    /// kernels it runs call this.
    unsafe fn with_simd<S: Simd>(self) -> Self::Output;
}

/// Runs `kernel` on the kernel path `isa` (a resolved [`Kernels`], not `Auto`).
///
/// # Panics
/// If the CPU lacks `isa`'s instruction set (checked here: a cached load).
#[inline]
pub(crate) fn dispatch<K: WithSimd>(isa: Kernels, kernel: K) -> K::Output {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx512 => {
            assert!(
                cpu::has_avx512(),
                "the AVX-512 kernels on a CPU without AVX-512"
            );
            // SAFETY: the CPU has AVX-512F (asserted).
            unsafe { avx512::run(kernel) }
        }
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx2 => {
            assert!(
                cpu::has_avx2_fma(),
                "the AVX2 kernels on a CPU without AVX2 and FMA"
            );
            // SAFETY: the CPU has AVX2 and FMA (asserted).
            unsafe { avx2::run(kernel) }
        }
        #[cfg(target_arch = "aarch64")]
        Kernels::Neon => {
            assert!(cpu::has_neon(), "the NEON kernels on a CPU without NEON");
            // SAFETY: the CPU has NEON (asserted).
            unsafe { neon::run(kernel) }
        }
        // SAFETY: plain Rust, on any CPU.
        Kernels::Portable => unsafe { kernel.with_simd::<Portable>() },
        other => unreachable!("the {other} kernels are not built for this architecture"),
    }
}

#[cfg(test)]
mod tests;
