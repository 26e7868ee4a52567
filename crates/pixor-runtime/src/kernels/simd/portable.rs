//! [`Simd`] in plain Rust: 8-lane arrays, lane by lane, for any CPU.

use super::{ConvTile, Lanes, Simd, TileFn, WithSimd};

/// No explicit SIMD: what the compiler makes of loops over 8-lane arrays.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

const L: usize = 8;

#[inline(always)]
fn map(a: [f32; L], f: impl Fn(f32) -> f32) -> [f32; L] {
    a.map(f)
}

#[inline(always)]
fn zip_with(a: [f32; L], b: [f32; L], f: impl Fn(f32, f32) -> f32) -> [f32; L] {
    std::array::from_fn(|i| f(a[i], b[i]))
}

#[inline(always)]
fn compare(a: [f32; L], b: [f32; L], f: impl Fn(f32, f32) -> bool) -> [bool; L] {
    std::array::from_fn(|i| f(a[i], b[i]))
}

// SAFETY: nothing here needs a CPU feature; the pointer contracts are the trait's.
unsafe impl Simd for Portable {
    type F = [f32; L];
    type I = [i32; L];
    type M = [bool; L];
    type Part = Lanes;
    const LANES: usize = L;

    #[inline(always)]
    unsafe fn conv_tile<F: TileFn>(tile: F, _kind: ConvTile) -> F::Output {
        tile.call::<Self, 4, 2>()
    }
    #[inline(always)]
    unsafe fn deconv_tile<F: TileFn>(tile: F) -> F::Output {
        tile.call::<Self, 2, 2>()
    }

    #[inline(always)]
    unsafe fn zero() -> [f32; L] {
        [0.0; L]
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> [f32; L] {
        [x; L]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> [f32; L] {
        p.cast::<[f32; L]>().read_unaligned()
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: [f32; L]) {
        p.cast::<[f32; L]>().write_unaligned(v)
    }
    #[inline(always)]
    unsafe fn part(lanes: Lanes) -> Lanes {
        lanes
    }
    #[inline(always)]
    unsafe fn load_part(p: *const f32, part: Lanes) -> [f32; L] {
        let mut v = [0.0; L];
        for (i, lane) in v.iter_mut().enumerate().take(part.hi).skip(part.lo) {
            *lane = *p.add(i);
        }
        v
    }
    #[inline(always)]
    unsafe fn store_part(p: *mut f32, part: Lanes, v: [f32; L]) {
        for (i, &value) in v.iter().enumerate().take(part.hi).skip(part.lo) {
            *p.add(i) = value;
        }
    }
    #[inline(always)]
    unsafe fn mul_add(a: [f32; L], b: [f32; L], c: [f32; L]) -> [f32; L] {
        // Unfused: a library call per lane where the target has no FMA otherwise.
        std::array::from_fn(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    unsafe fn add(a: [f32; L], b: [f32; L]) -> [f32; L] {
        zip_with(a, b, |a, b| a + b)
    }
    #[inline(always)]
    unsafe fn sub(a: [f32; L], b: [f32; L]) -> [f32; L] {
        zip_with(a, b, |a, b| a - b)
    }
    #[inline(always)]
    unsafe fn div(a: [f32; L], b: [f32; L]) -> [f32; L] {
        zip_with(a, b, |a, b| a / b)
    }
    #[inline(always)]
    unsafe fn max(a: [f32; L], b: [f32; L]) -> [f32; L] {
        // As x86's `maxps`: `b` where either is NaN.
        zip_with(a, b, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    unsafe fn floor(a: [f32; L]) -> [f32; L] {
        map(a, f32::floor)
    }
    #[inline(always)]
    unsafe fn even(lo: [f32; L], hi: [f32; L]) -> [f32; L] {
        std::array::from_fn(|i| if i < L / 2 { lo[2 * i] } else { hi[2 * i - L] })
    }
    #[inline(always)]
    unsafe fn zip(even: [f32; L], odd: [f32; L]) -> ([f32; L], [f32; L]) {
        let pick = |j: usize| {
            if j.is_multiple_of(2) {
                even[j / 2]
            } else {
                odd[j / 2]
            }
        };
        (
            std::array::from_fn(pick),
            std::array::from_fn(|i| pick(L + i)),
        )
    }
    #[inline(always)]
    unsafe fn prefetch(_: *const u8) {}
    #[inline(always)]
    unsafe fn apart<K: WithSimd>(kernel: K) -> K::Output {
        run_apart(kernel)
    }

    #[inline(always)]
    unsafe fn load_points(p: *const [f32; 4]) -> [[f32; L]; 4] {
        let points = p.cast::<[[f32; 4]; L]>().read_unaligned();
        std::array::from_fn(|c| std::array::from_fn(|i| points[i][c]))
    }
    #[inline(always)]
    unsafe fn ge(a: [f32; L], b: [f32; L]) -> [bool; L] {
        compare(a, b, |a, b| a >= b)
    }
    #[inline(always)]
    unsafe fn lt(a: [f32; L], b: [f32; L]) -> [bool; L] {
        compare(a, b, |a, b| a < b)
    }
    #[inline(always)]
    unsafe fn eq(a: [f32; L], b: [f32; L]) -> [bool; L] {
        compare(a, b, |a, b| a == b)
    }
    #[inline(always)]
    unsafe fn and(a: [bool; L], b: [bool; L]) -> [bool; L] {
        std::array::from_fn(|i| a[i] & b[i])
    }
    #[inline(always)]
    unsafe fn or(a: [bool; L], b: [bool; L]) -> [bool; L] {
        std::array::from_fn(|i| a[i] | b[i])
    }
    #[inline(always)]
    unsafe fn bits(m: [bool; L]) -> u32 {
        m.iter().enumerate().map(|(i, &b)| u32::from(b) << i).sum()
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> [i32; L] {
        [x; L]
    }
    #[inline(always)]
    unsafe fn to_i(a: [f32; L]) -> [i32; L] {
        a.map(|v| v as i32)
    }
    #[inline(always)]
    unsafe fn mul_add_i(a: [i32; L], b: [i32; L], c: [i32; L]) -> [i32; L] {
        std::array::from_fn(|i| a[i].wrapping_mul(b[i]).wrapping_add(c[i]))
    }
    #[inline(always)]
    unsafe fn select_i(m: [bool; L], a: [i32; L], b: [i32; L]) -> [i32; L] {
        std::array::from_fn(|i| if m[i] { b[i] } else { a[i] })
    }
    #[inline(always)]
    unsafe fn ge_u32(a: [i32; L], b: u32) -> u32 {
        a.iter()
            .enumerate()
            .map(|(i, &v)| u32::from(v as u32 >= b) << i)
            .sum()
    }
    #[inline(always)]
    unsafe fn compress_store_i(p: *mut u32, keep: u32, v: [i32; L]) {
        let mut to = 0;
        for (i, &value) in v.iter().enumerate() {
            if keep >> i & 1 == 1 {
                *p.add(to) = value as u32;
                to += 1;
            }
        }
    }
    #[inline(always)]
    unsafe fn compress_store_f(p: *mut f32, keep: u32, v: [f32; L]) {
        let mut to = 0;
        for (i, &value) in v.iter().enumerate() {
            if keep >> i & 1 == 1 {
                *p.add(to) = value;
                to += 1;
            }
        }
    }
}

/// As `dispatch`'s direct call, never inlined: see [`Simd::apart`].
#[inline(never)]
fn run_apart<K: WithSimd>(kernel: K) -> K::Output {
    // SAFETY: plain Rust, on any CPU.
    unsafe { kernel.with_simd::<Portable>() }
}
