//! [`Simd`] on AVX2 with FMA: 8 lanes; partial loads through `vmaskmovps`, left-packing
//! through a permutation table.

use std::arch::x86_64::*;

use super::{ConvTile, Lanes, Simd, TileFn, WithSimd};

/// The AVX2 + FMA vector unit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2;

/// Runs `kernel` compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[target_feature(enable = "avx2,fma,popcnt")]
pub(super) unsafe fn run<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Avx2>()
}

/// As [`run`], never inlined: see [`Simd::apart`].
#[inline(never)]
#[target_feature(enable = "avx2,fma,popcnt")]
unsafe fn run_apart<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Avx2>()
}

/// Per 8-lane mask, the lane indices that pack its lanes to the front, in order, one
/// byte each (the lanes past them repeat lane 0: written, never read).
const PACK: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut mask = 0;
    while mask < 256 {
        let (mut to, mut lane) = (0, 0);
        while lane < 8 {
            if mask >> lane & 1 == 1 {
                table[mask] |= (lane as u64) << (8 * to);
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// The permutation that packs the lanes of `keep` to the front.
#[inline(always)]
unsafe fn pack(keep: u32) -> __m256i {
    _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(PACK[(keep & 0xff) as usize] as i64))
}

/// A part of a vector: whether it is whole (the common case, a plain load), its lanes,
/// and the `vmaskmovps` mask of them (sign bit set where a lane is in the part).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Part {
    whole: bool,
    lanes: Lanes,
    mask: __m256i,
}

// SAFETY: every method uses AVX2, FMA and SSE intrinsics only; `dispatch` runs them
// where the CPU has AVX2 and FMA.
unsafe impl Simd for Avx2 {
    type F = __m256;
    type I = __m256i;
    type M = __m256;
    type Part = Part;
    const LANES: usize = 8;

    #[inline(always)]
    unsafe fn conv_tile<F: TileFn>(tile: F, _kind: ConvTile) -> F::Output {
        // 12 accumulators, two vectors loaded and one broadcast, for every kind: 4 × 3
        // spilled, 8 × 1 and 4 × 2 ran slower.
        tile.call::<Self, 6, 2>()
    }
    #[inline(always)]
    unsafe fn deconv_tile<F: TileFn>(tile: F) -> F::Output {
        tile.call::<Self, 2, 2>()
    }

    #[inline(always)]
    unsafe fn zero() -> __m256 {
        _mm256_setzero_ps()
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> __m256 {
        _mm256_set1_ps(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> __m256 {
        _mm256_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m256) {
        _mm256_storeu_ps(p, v)
    }
    #[inline(always)]
    unsafe fn part(lanes: Lanes) -> Part {
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let at_or_past_lo = _mm256_cmpgt_epi32(lane, _mm256_set1_epi32(lanes.lo as i32 - 1));
        let before_hi = _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes.hi as i32), lane);
        Part {
            whole: lanes.is_all(8),
            lanes,
            mask: _mm256_and_si256(at_or_past_lo, before_hi),
        }
    }
    #[inline(always)]
    unsafe fn load_part(p: *const f32, part: Part) -> __m256 {
        if part.whole {
            return _mm256_loadu_ps(p);
        }
        // Masked-off lanes are never read (nor fault), so `p` may point before or past
        // the row.
        _mm256_maskload_ps(p, part.mask)
    }
    #[inline(always)]
    unsafe fn store_part(p: *mut f32, part: Part, v: __m256) {
        if part.whole {
            return _mm256_storeu_ps(p, v);
        }
        // Lane by lane: a masked store is many micro-ops on some CPUs, and parts are a
        // row's last vector only.
        let mut lanes = [0f32; 8];
        _mm256_storeu_ps(lanes.as_mut_ptr(), v);
        for (i, &value) in lanes
            .iter()
            .enumerate()
            .take(part.lanes.hi)
            .skip(part.lanes.lo)
        {
            *p.add(i) = value;
        }
    }
    #[inline(always)]
    unsafe fn mul_add(a: __m256, b: __m256, c: __m256) -> __m256 {
        _mm256_fmadd_ps(a, b, c)
    }
    #[inline(always)]
    unsafe fn add(a: __m256, b: __m256) -> __m256 {
        _mm256_add_ps(a, b)
    }
    #[inline(always)]
    unsafe fn sub(a: __m256, b: __m256) -> __m256 {
        _mm256_sub_ps(a, b)
    }
    #[inline(always)]
    unsafe fn div(a: __m256, b: __m256) -> __m256 {
        _mm256_div_ps(a, b)
    }
    #[inline(always)]
    unsafe fn max(a: __m256, b: __m256) -> __m256 {
        _mm256_max_ps(a, b)
    }
    #[inline(always)]
    unsafe fn floor(a: __m256) -> __m256 {
        _mm256_floor_ps(a)
    }
    #[inline(always)]
    unsafe fn even(lo: __m256, hi: __m256) -> __m256 {
        // [lo0 lo2 hi0 hi2 | lo4 lo6 hi4 hi6], then the 64-bit pairs in order.
        let picked = _mm256_shuffle_ps::<0b10_00_10_00>(lo, hi);
        _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(
            picked,
        )))
    }
    #[inline(always)]
    unsafe fn zip(even: __m256, odd: __m256) -> (__m256, __m256) {
        // [e0 o0 e1 o1 | e4 o4 e5 o5] and [e2 o2 e3 o3 | e6 o6 e7 o7], then the halves.
        let (low, high) = (_mm256_unpacklo_ps(even, odd), _mm256_unpackhi_ps(even, odd));
        (
            _mm256_permute2f128_ps::<0x20>(low, high),
            _mm256_permute2f128_ps::<0x31>(low, high),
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
    unsafe fn load_points(p: *const [f32; 4]) -> [__m256; 4] {
        let p = p.cast::<f32>();
        // Points k and k + 4 in the two 128-bit halves of one register, then a 4 × 4
        // transpose within each half.
        let half = |k: usize| {
            _mm256_insertf128_ps::<1>(
                _mm256_castps128_ps256(_mm_loadu_ps(p.add(4 * k))),
                _mm_loadu_ps(p.add(4 * k + 16)),
            )
        };
        let (p0, p1, p2, p3) = (half(0), half(1), half(2), half(3));
        let (t0, t1) = (_mm256_unpacklo_ps(p0, p1), _mm256_unpacklo_ps(p2, p3));
        let (t2, t3) = (_mm256_unpackhi_ps(p0, p1), _mm256_unpackhi_ps(p2, p3));
        [
            _mm256_shuffle_ps::<0b01_00_01_00>(t0, t1),
            _mm256_shuffle_ps::<0b11_10_11_10>(t0, t1),
            _mm256_shuffle_ps::<0b01_00_01_00>(t2, t3),
            _mm256_shuffle_ps::<0b11_10_11_10>(t2, t3),
        ]
    }
    #[inline(always)]
    unsafe fn ge(a: __m256, b: __m256) -> __m256 {
        _mm256_cmp_ps::<_CMP_GE_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn lt(a: __m256, b: __m256) -> __m256 {
        _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn eq(a: __m256, b: __m256) -> __m256 {
        _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b)
    }
    #[inline(always)]
    unsafe fn and(a: __m256, b: __m256) -> __m256 {
        _mm256_and_ps(a, b)
    }
    #[inline(always)]
    unsafe fn or(a: __m256, b: __m256) -> __m256 {
        _mm256_or_ps(a, b)
    }
    #[inline(always)]
    unsafe fn bits(m: __m256) -> u32 {
        _mm256_movemask_ps(m) as u32
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> __m256i {
        _mm256_set1_epi32(x)
    }
    #[inline(always)]
    unsafe fn to_i(a: __m256) -> __m256i {
        _mm256_cvttps_epi32(a)
    }
    #[inline(always)]
    unsafe fn mul_add_i(a: __m256i, b: __m256i, c: __m256i) -> __m256i {
        _mm256_add_epi32(_mm256_mullo_epi32(a, b), c)
    }
    #[inline(always)]
    unsafe fn select_i(m: __m256, a: __m256i, b: __m256i) -> __m256i {
        _mm256_blendv_epi8(a, b, _mm256_castps_si256(m))
    }
    #[inline(always)]
    unsafe fn ge_u32(a: __m256i, b: u32) -> u32 {
        // a >= b as unsigned: max(a, b) == a.
        let b = _mm256_set1_epi32(b as i32);
        let ge = _mm256_cmpeq_epi32(_mm256_max_epu32(a, b), a);
        _mm256_movemask_ps(_mm256_castsi256_ps(ge)) as u32
    }
    #[inline(always)]
    unsafe fn compress_store_i(p: *mut u32, keep: u32, v: __m256i) {
        _mm256_storeu_si256(p.cast(), _mm256_permutevar8x32_epi32(v, pack(keep)))
    }
    #[inline(always)]
    unsafe fn compress_store_f(p: *mut f32, keep: u32, v: __m256) {
        _mm256_storeu_ps(p, _mm256_permutevar8x32_ps(v, pack(keep)))
    }
}
