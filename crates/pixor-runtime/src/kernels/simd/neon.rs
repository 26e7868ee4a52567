//! [`Simd`] on aarch64 NEON: 4 lanes; partial loads and stores through a stack copy,
//! left-packing through a byte-shuffle table.

use std::arch::aarch64::*;

use super::{ConvTile, Lanes, Simd, TileFn, WithSimd};

/// The NEON (Advanced SIMD) vector unit of aarch64.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Neon;

/// Runs `kernel` compiled for NEON.
///
/// # Safety
/// The CPU has NEON (every aarch64 Linux CPU does).
#[target_feature(enable = "neon")]
pub(super) unsafe fn run<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Neon>()
}

/// As [`run`], never inlined: see [`Simd::apart`].
#[inline(never)]
#[target_feature(enable = "neon")]
unsafe fn run_apart<K: WithSimd>(kernel: K) -> K::Output {
    kernel.with_simd::<Neon>()
}

/// Per 4-lane mask, the byte shuffle that packs those lanes' 32-bit values to the
/// front, in order (the bytes past them are zero: written, never read).
const PACK: [[u8; 16]; 16] = {
    let mut table = [[0u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut to, mut lane) = (0, 0);
        while lane < 4 {
            if mask >> lane & 1 == 1 {
                let mut byte = 0;
                while byte < 4 {
                    table[mask][4 * to + byte] = (4 * lane + byte) as u8;
                    byte += 1;
                }
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

#[inline(always)]
unsafe fn pack(keep: u32) -> uint8x16_t {
    vld1q_u8(PACK[(keep & 0xf) as usize].as_ptr())
}

// SAFETY: every method uses NEON intrinsics only; `dispatch` runs them where the CPU has
// NEON.
unsafe impl Simd for Neon {
    type F = float32x4_t;
    type I = int32x4_t;
    type M = uint32x4_t;
    type Part = Lanes;
    const LANES: usize = 4;

    #[inline(always)]
    unsafe fn conv_tile<F: TileFn>(tile: F, kind: ConvTile) -> F::Output {
        // AVX-512's shapes: the same 32 registers (not measured on ARM hardware).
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
    unsafe fn zero() -> float32x4_t {
        vdupq_n_f32(0.0)
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> float32x4_t {
        vdupq_n_f32(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> float32x4_t {
        vld1q_f32(p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: float32x4_t) {
        vst1q_f32(p, v)
    }
    #[inline(always)]
    unsafe fn part(lanes: Lanes) -> Lanes {
        lanes
    }
    #[inline(always)]
    unsafe fn load_part(p: *const f32, part: Lanes) -> float32x4_t {
        if part.is_all(4) {
            return vld1q_f32(p);
        }
        // Only the part's addresses are read: `p` may point before or past the row.
        let mut lanes = [0f32; 4];
        for (i, lane) in lanes.iter_mut().enumerate().take(part.hi).skip(part.lo) {
            *lane = *p.add(i);
        }
        vld1q_f32(lanes.as_ptr())
    }
    #[inline(always)]
    unsafe fn store_part(p: *mut f32, part: Lanes, v: float32x4_t) {
        if part.is_all(4) {
            return vst1q_f32(p, v);
        }
        let mut lanes = [0f32; 4];
        vst1q_f32(lanes.as_mut_ptr(), v);
        for (i, &value) in lanes.iter().enumerate().take(part.hi).skip(part.lo) {
            *p.add(i) = value;
        }
    }
    #[inline(always)]
    unsafe fn mul_add(a: float32x4_t, b: float32x4_t, c: float32x4_t) -> float32x4_t {
        vfmaq_f32(c, a, b)
    }
    #[inline(always)]
    unsafe fn add(a: float32x4_t, b: float32x4_t) -> float32x4_t {
        vaddq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn sub(a: float32x4_t, b: float32x4_t) -> float32x4_t {
        vsubq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn div(a: float32x4_t, b: float32x4_t) -> float32x4_t {
        vdivq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn max(a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // `fmax` semantics as x86's `maxps` for the kernels' ReLU (a finite b): NaN
        // lanes of `a` give `b`.
        vmaxnmq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn floor(a: float32x4_t) -> float32x4_t {
        vrndmq_f32(a)
    }
    #[inline(always)]
    unsafe fn even(lo: float32x4_t, hi: float32x4_t) -> float32x4_t {
        vuzp1q_f32(lo, hi)
    }
    #[inline(always)]
    unsafe fn zip(even: float32x4_t, odd: float32x4_t) -> (float32x4_t, float32x4_t) {
        (vzip1q_f32(even, odd), vzip2q_f32(even, odd))
    }
    #[inline(always)]
    unsafe fn apart<K: WithSimd>(kernel: K) -> K::Output {
        run_apart(kernel)
    }
    #[inline(always)]
    unsafe fn prefetch(p: *const u8) {
        // `prfm pldl1keep`: a hint, never a fault.
        std::arch::asm!("prfm pldl1keep, [{0}]", in(reg) p, options(nostack, preserves_flags, readonly));
    }

    #[inline(always)]
    unsafe fn load_points(p: *const [f32; 4]) -> [float32x4_t; 4] {
        let v = vld4q_f32(p.cast::<f32>());
        [v.0, v.1, v.2, v.3]
    }
    #[inline(always)]
    unsafe fn ge(a: float32x4_t, b: float32x4_t) -> uint32x4_t {
        vcgeq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn lt(a: float32x4_t, b: float32x4_t) -> uint32x4_t {
        vcltq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn eq(a: float32x4_t, b: float32x4_t) -> uint32x4_t {
        vceqq_f32(a, b)
    }
    #[inline(always)]
    unsafe fn and(a: uint32x4_t, b: uint32x4_t) -> uint32x4_t {
        vandq_u32(a, b)
    }
    #[inline(always)]
    unsafe fn or(a: uint32x4_t, b: uint32x4_t) -> uint32x4_t {
        vorrq_u32(a, b)
    }
    #[inline(always)]
    unsafe fn bits(m: uint32x4_t) -> u32 {
        let weights: [u32; 4] = [1, 2, 4, 8];
        vaddvq_u32(vandq_u32(m, vld1q_u32(weights.as_ptr())))
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> int32x4_t {
        vdupq_n_s32(x)
    }
    #[inline(always)]
    unsafe fn to_i(a: float32x4_t) -> int32x4_t {
        vcvtq_s32_f32(a)
    }
    #[inline(always)]
    unsafe fn mul_add_i(a: int32x4_t, b: int32x4_t, c: int32x4_t) -> int32x4_t {
        vmlaq_s32(c, a, b)
    }
    #[inline(always)]
    unsafe fn select_i(m: uint32x4_t, a: int32x4_t, b: int32x4_t) -> int32x4_t {
        vbslq_s32(m, b, a)
    }
    #[inline(always)]
    unsafe fn ge_u32(a: int32x4_t, b: u32) -> u32 {
        Self::bits(vcgeq_u32(vreinterpretq_u32_s32(a), vdupq_n_u32(b)))
    }
    #[inline(always)]
    unsafe fn compress_store_i(p: *mut u32, keep: u32, v: int32x4_t) {
        let packed = vqtbl1q_u8(vreinterpretq_u8_s32(v), pack(keep));
        vst1q_u32(p, vreinterpretq_u32_u8(packed))
    }
    #[inline(always)]
    unsafe fn compress_store_f(p: *mut f32, keep: u32, v: float32x4_t) {
        let packed = vqtbl1q_u8(vreinterpretq_u8_f32(v), pack(keep));
        vst1q_f32(p, vreinterpretq_f32_u8(packed))
    }
}
