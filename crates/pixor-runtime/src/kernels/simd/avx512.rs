//! [`Simd`] on AVX-512F: 16 lanes, masked loads and stores, `vcompressps`.

use std::arch::x86_64::*;

use super::{ConvTile, Lanes, Simd, TileFn, WithSimd};

/// The AVX-512F vector unit (with POPCNT, which every AVX-512 CPU has).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx512;

/// Runs `kernel` compiled for AVX-512F.
///
/// # Safety
/// The CPU has AVX-512F and POPCNT.
#[target_feature(enable = "avx512f,popcnt,fma,avx2")]
pub(super) unsafe fn run<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Avx512>()
}

/// As [`run`], never inlined: see [`Simd::apart`].
#[inline(never)]
#[target_feature(enable = "avx512f,popcnt,fma,avx2")]
unsafe fn run_apart<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Avx512>()
}

const EVENS: [i32; 16] = [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30];
const ZIP_LOW: [i32; 16] = [0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23];
const ZIP_HIGH: [i32; 16] = [8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31];
/// Of two registers holding points 0-3 and 4-7: lanes 0-7 get their x (y), 8-15 their y (r).
const PICK_XY: [i32; 16] = [0, 4, 8, 12, 16, 20, 24, 28, 1, 5, 9, 13, 17, 21, 25, 29];
const PICK_ZR: [i32; 16] = [2, 6, 10, 14, 18, 22, 26, 30, 3, 7, 11, 15, 19, 23, 27, 31];

#[inline(always)]
unsafe fn indices(table: &[i32; 16]) -> __m512i {
    _mm512_loadu_si512(table.as_ptr().cast())
}

// SAFETY: every method uses AVX-512F (and POPCNT) intrinsics only; `dispatch` runs them
// where the CPU has both.
unsafe impl Simd for Avx512 {
    type F = __m512;
    type I = __m512i;
    type M = __mmask16;
    type Part = __mmask16;
    const LANES: usize = 16;

    #[inline(always)]
    unsafe fn conv_tile<F: TileFn>(tile: F, kind: ConvTile) -> F::Output {
        match kind {
            ConvTile::Pointwise | ConvTile::SpatialStrided => tile.call::<Self, 8, 3>(),
            ConvTile::Spatial => tile.call::<Self, 6, 4>(),
        }
    }
    #[inline(always)]
    unsafe fn deconv_tile<F: TileFn>(tile: F) -> F::Output {
        tile.call::<Self, 4, 3>()
    }

    #[inline(always)]
    unsafe fn zero() -> __m512 {
        _mm512_setzero_ps()
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> __m512 {
        _mm512_set1_ps(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> __m512 {
        _mm512_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m512) {
        _mm512_storeu_ps(p, v)
    }
    #[inline(always)]
    unsafe fn part(lanes: Lanes) -> __mmask16 {
        lanes.bits() as u16
    }
    #[inline(always)]
    unsafe fn load_part(p: *const f32, part: __mmask16) -> __m512 {
        // Masked-off lanes are never read, so `p` may point before or past the row.
        _mm512_maskz_loadu_ps(part, p)
    }
    #[inline(always)]
    unsafe fn store_part(p: *mut f32, part: __mmask16, v: __m512) {
        _mm512_mask_storeu_ps(p, part, v)
    }
    #[inline(always)]
    unsafe fn mul_add(a: __m512, b: __m512, c: __m512) -> __m512 {
        _mm512_fmadd_ps(a, b, c)
    }
    #[inline(always)]
    unsafe fn add(a: __m512, b: __m512) -> __m512 {
        _mm512_add_ps(a, b)
    }
    #[inline(always)]
    unsafe fn sub(a: __m512, b: __m512) -> __m512 {
        _mm512_sub_ps(a, b)
    }
    #[inline(always)]
    unsafe fn div(a: __m512, b: __m512) -> __m512 {
        _mm512_div_ps(a, b)
    }
    #[inline(always)]
    unsafe fn max(a: __m512, b: __m512) -> __m512 {
        _mm512_max_ps(a, b)
    }
    #[inline(always)]
    unsafe fn floor(a: __m512) -> __m512 {
        _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a)
    }
    #[inline(always)]
    unsafe fn even(lo: __m512, hi: __m512) -> __m512 {
        _mm512_permutex2var_ps(lo, indices(&EVENS), hi)
    }
    #[inline(always)]
    unsafe fn zip(even: __m512, odd: __m512) -> (__m512, __m512) {
        (
            _mm512_permutex2var_ps(even, indices(&ZIP_LOW), odd),
            _mm512_permutex2var_ps(even, indices(&ZIP_HIGH), odd),
        )
    }
    #[inline(always)]
    unsafe fn apart<K: WithSimd>(kernel: K) -> K::Output {
        run_apart(kernel)
    }
    #[inline(always)]
    unsafe fn prefetch(p: *const u8) {
        _mm_prefetch::<_MM_HINT_T0>(p.cast())
    }

    #[inline(always)]
    unsafe fn load_points(p: *const [f32; 4]) -> [__m512; 4] {
        let p = p.cast::<f32>();
        let (v0, v1, v2, v3) = (
            _mm512_loadu_ps(p),
            _mm512_loadu_ps(p.add(16)),
            _mm512_loadu_ps(p.add(32)),
            _mm512_loadu_ps(p.add(48)),
        );
        let (xy, zr) = (indices(&PICK_XY), indices(&PICK_ZR));
        let (xy_lo, zr_lo) = (
            _mm512_permutex2var_ps(v0, xy, v1),
            _mm512_permutex2var_ps(v0, zr, v1),
        );
        let (xy_hi, zr_hi) = (
            _mm512_permutex2var_ps(v2, xy, v3),
            _mm512_permutex2var_ps(v2, zr, v3),
        );
        // The first two 128-bit lanes of each, then the last two.
        [
            _mm512_shuffle_f32x4::<0b01_00_01_00>(xy_lo, xy_hi),
            _mm512_shuffle_f32x4::<0b11_10_11_10>(xy_lo, xy_hi),
            _mm512_shuffle_f32x4::<0b01_00_01_00>(zr_lo, zr_hi),
            _mm512_shuffle_f32x4::<0b11_10_11_10>(zr_lo, zr_hi),
        ]
    }
    #[inline(always)]
    unsafe fn ge(a: __m512, b: __m512) -> __mmask16 {
        _mm512_cmp_ps_mask::<_CMP_GE_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn lt(a: __m512, b: __m512) -> __mmask16 {
        _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn eq(a: __m512, b: __m512) -> __mmask16 {
        _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn and(a: __mmask16, b: __mmask16) -> __mmask16 {
        a & b
    }
    #[inline(always)]
    unsafe fn or(a: __mmask16, b: __mmask16) -> __mmask16 {
        a | b
    }
    #[inline(always)]
    unsafe fn bits(m: __mmask16) -> u32 {
        m as u32
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> __m512i {
        _mm512_set1_epi32(x)
    }
    #[inline(always)]
    unsafe fn to_i(a: __m512) -> __m512i {
        _mm512_cvttps_epi32(a)
    }
    #[inline(always)]
    unsafe fn mul_add_i(a: __m512i, b: __m512i, c: __m512i) -> __m512i {
        _mm512_add_epi32(_mm512_mullo_epi32(a, b), c)
    }
    #[inline(always)]
    unsafe fn select_i(m: __mmask16, a: __m512i, b: __m512i) -> __m512i {
        _mm512_mask_blend_epi32(m, a, b)
    }
    #[inline(always)]
    unsafe fn ge_u32(a: __m512i, b: u32) -> u32 {
        _mm512_cmpge_epu32_mask(a, _mm512_set1_epi32(b as i32)) as u32
    }
    #[inline(always)]
    unsafe fn compress_store_i(p: *mut u32, keep: u32, v: __m512i) {
        // Compressing into a register and storing it whole: compressing to memory is far
        // slower.
        _mm512_storeu_si512(p.cast(), _mm512_maskz_compress_epi32(keep as u16, v))
    }
    #[inline(always)]
    unsafe fn compress_store_f(p: *mut f32, keep: u32, v: __m512) {
        _mm512_storeu_ps(p, _mm512_maskz_compress_ps(keep as u16, v))
    }
}
