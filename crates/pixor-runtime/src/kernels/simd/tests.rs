//! Every [`Simd`] method on every instruction set this host runs, against its definition
//! lane by lane: partial loads and stores at every offset, the shuffles, the compares,
//! left-packing every mask.

use super::*;

/// What one instruction set computed for the fixed inputs below, lane by lane.
#[derive(Debug, PartialEq)]
struct Results {
    lanes: usize,
    floats: Vec<Vec<u32>>,
    ints: Vec<Vec<u32>>,
    masks: Vec<u32>,
}

const INPUT: [f32; 64] = {
    let mut v = [0f32; 64];
    let mut i = 0;
    while i < 64 {
        // Mixed signs, halves (floor's edge) and values past i32's range.
        v[i] = (i as f32 - 23.5) * 0.75;
        i += 1;
    }
    v[5] = 3.0e9;
    v[6] = -3.0e9;
    v
};

/// NaN in every third lane, for the compares (false where either side is NaN).
const WITH_NAN: [f32; 64] = {
    let mut v = INPUT;
    let mut i = 0;
    while i < 64 {
        v[i] = f32::NAN;
        i += 3;
    }
    v
};

struct Battery;

impl WithSimd for Battery {
    type Output = Results;

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) -> Results {
        // SAFETY: `dispatch` runs this where the CPU has S; every pointer below stays in
        // `INPUT` or in the local buffers, which hold 64 values.
        unsafe {
            let n = S::LANES;
            let f = |v: S::F| {
                let mut out = [0f32; 64];
                S::store(out.as_mut_ptr(), v);
                out[..n].iter().map(|x| x.to_bits()).collect::<Vec<u32>>()
            };
            let a = S::load(INPUT.as_ptr());
            let b = S::load(INPUT.as_ptr().add(n));
            let c = S::load(INPUT.as_ptr().add(2 * n));
            let mut floats = vec![
                f(S::mul_add(a, b, c)),
                f(S::add(a, b)),
                f(S::sub(a, b)),
                f(S::div(a, b)),
                f(S::max(a, S::zero())),
                f(S::floor(a)),
                f(S::even(a, b)),
                f(S::zip(a, b).0),
                f(S::zip(a, b).1),
                f(S::splat(2.5)),
            ];
            for lo in 0..=n {
                for hi in lo..=n {
                    let part = Lanes { lo, hi };
                    // Loads from a point where the part starts at INPUT[8].
                    floats.push(f(S::load_part(INPUT.as_ptr().add(8), S::part(part))));
                    let mut out = [f32::NAN; 64];
                    S::store_part(out.as_mut_ptr().add(8), S::part(part), a);
                    floats.push(out[..n + 16].iter().map(|x| x.to_bits()).collect());
                }
            }
            let mut points = [[0f32; 4]; 16];
            for (k, p) in points.iter_mut().enumerate() {
                *p = [
                    k as f32,
                    100.0 + k as f32,
                    200.0 + k as f32,
                    300.0 + k as f32,
                ];
            }
            for coordinate in S::load_points(points.as_ptr()) {
                floats.push(f(coordinate));
            }
            let i = |v: S::I| {
                let mut out = [0u32; 64];
                S::compress_store_i(out.as_mut_ptr(), (1 << n) - 1, v);
                out[..n].to_vec()
            };
            let ai = S::to_i(a);
            let bi = S::to_i(b);
            // In i32's range on every lane, whatever the width.
            let ci = S::to_i(c);
            // `a`'s lanes in i32's range (mixed signs), 7 elsewhere.
            let in_range = S::and(S::ge(a, S::splat(-2.0e9)), S::lt(a, S::splat(2.0e9)));
            let di = S::select_i(in_range, S::splat_i(7), ai);
            let mut ints = vec![
                i(ai),
                i(S::mul_add_i(ai, bi, S::splat_i(7))),
                i(S::select_i(S::lt(a, b), ai, bi)),
                i(S::select_i(S::ge(a, S::zero()), ai, S::splat_i(-1))),
            ];
            let mut masks = vec![
                S::bits(S::ge(a, b)),
                S::bits(S::lt(a, S::zero())),
                S::bits(S::eq(a, a)),
                S::bits(S::and(S::ge(a, S::zero()), S::lt(a, c))),
                S::bits(S::or(S::lt(a, S::zero()), S::ge(b, S::splat(10.0)))),
                S::ge_u32(ci, 3),
                S::ge_u32(ci, 0x8000_0000),
                // Negative lanes are large unsigned.
                S::ge_u32(di, 3),
                S::ge_u32(di, 0x8000_0000),
                S::ge_u32(di, 0xffff_fff0),
            ];
            let nan = S::load(WITH_NAN.as_ptr());
            masks.extend([
                S::bits(S::eq(nan, nan)),
                S::bits(S::ge(nan, S::zero())),
                S::bits(S::lt(nan, S::zero())),
                S::bits(S::ge(a, nan)),
            ]);
            for keep in 0..(1u32 << n).min(1 << 10) {
                // Masks over every lane pattern of the first ten lanes, the rest set.
                let keep = if n > 10 {
                    keep | (((1u32 << n) - 1) & !0x3ff)
                } else {
                    keep
                };
                let mut out = [u32::MAX; 64];
                S::compress_store_i(out.as_mut_ptr(), keep, ci);
                let kept = keep.count_ones() as usize;
                ints.push(out[..kept].to_vec());
                let mut out = [f32::NAN; 64];
                S::compress_store_f(out.as_mut_ptr(), keep, a);
                floats.push(out[..kept].iter().map(|x| x.to_bits()).collect());
            }
            Results {
                lanes: n,
                floats,
                ints,
                masks,
            }
        }
    }
}

/// The same, from the trait's definitions, lane by lane, for `n` lanes.
fn definition(n: usize) -> Results {
    let a = &INPUT[..n];
    let b = &INPUT[n..2 * n];
    let c = &INPUT[2 * n..3 * n];
    let bits = |v: Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    let each = |f: &dyn Fn(usize) -> f32| bits((0..n).map(f).collect());
    let concat: Vec<f32> = a.iter().chain(b).copied().collect();
    let zipped: Vec<f32> = (0..2 * n)
        .map(|j| if j % 2 == 0 { a[j / 2] } else { b[j / 2] })
        .collect();
    let mut floats = vec![
        each(&|l| a[l].mul_add(b[l], c[l])),
        each(&|l| a[l] + b[l]),
        each(&|l| a[l] - b[l]),
        each(&|l| a[l] / b[l]),
        each(&|l| if a[l] > 0.0 { a[l] } else { 0.0 }),
        each(&|l| a[l].floor()),
        each(&|l| concat[2 * l]),
        bits(zipped[..n].to_vec()),
        bits(zipped[n..].to_vec()),
        each(&|_| 2.5),
    ];
    for lo in 0..=n {
        for hi in lo..=n {
            floats.push(each(&|l| {
                if (lo..hi).contains(&l) {
                    INPUT[8 + l]
                } else {
                    0.0
                }
            }));
            let mut out = vec![f32::NAN; n + 16];
            out[8 + lo..8 + hi].copy_from_slice(&a[lo..hi]);
            floats.push(bits(out));
        }
    }
    for coordinate in 0..4 {
        floats.push(each(&|k| 100.0 * coordinate as f32 + k as f32));
    }
    let to_i = |v: f32| v as i32 as u32;
    let ai: Vec<i32> = a.iter().map(|&v| v as i32).collect();
    let bi: Vec<i32> = b.iter().map(|&v| v as i32).collect();
    let ci: Vec<i32> = c.iter().map(|&v| v as i32).collect();
    let di: Vec<i32> = (0..n)
        .map(|l| if a[l].abs() < 2.0e9 { ai[l] } else { 7 })
        .collect();
    let mut ints = vec![
        (0..n).map(|l| to_i(a[l])).collect::<Vec<u32>>(),
        (0..n)
            .map(|l| ai[l].wrapping_mul(bi[l]).wrapping_add(7) as u32)
            .collect(),
        (0..n)
            .map(|l| if a[l] < b[l] { bi[l] } else { ai[l] } as u32)
            .collect(),
        (0..n)
            .map(|l| if a[l] >= 0.0 { -1 } else { ai[l] } as u32)
            .collect(),
    ];
    let mask = |f: &dyn Fn(usize) -> bool| (0..n).map(|l| u32::from(f(l)) << l).sum::<u32>();
    let mut masks = vec![
        mask(&|l| a[l] >= b[l]),
        mask(&|l| a[l] < 0.0),
        mask(&|l| !a[l].is_nan()),
        mask(&|l| a[l] >= 0.0 && a[l] < c[l]),
        mask(&|l| a[l] < 0.0 || b[l] >= 10.0),
        mask(&|l| ci[l] as u32 >= 3),
        mask(&|l| ci[l] as u32 >= 0x8000_0000),
        mask(&|l| di[l] as u32 >= 3),
        mask(&|l| di[l] as u32 >= 0x8000_0000),
        mask(&|l| di[l] as u32 >= 0xffff_fff0),
    ];
    let nan = &WITH_NAN[..n];
    masks.extend([
        mask(&|l| !nan[l].is_nan()),
        mask(&|l| nan[l] >= 0.0),
        mask(&|l| nan[l] < 0.0),
        mask(&|l| a[l] >= nan[l]),
    ]);
    for keep in 0..(1u32 << n).min(1 << 10) {
        let keep = if n > 10 {
            keep | (((1u32 << n) - 1) & !0x3ff)
        } else {
            keep
        };
        let lanes: Vec<usize> = (0..n).filter(|l| keep >> l & 1 == 1).collect();
        ints.push(lanes.iter().map(|&l| ci[l] as u32).collect());
        floats.push(lanes.iter().map(|&l| a[l].to_bits()).collect());
    }
    Results {
        lanes: n,
        floats,
        ints,
        masks,
    }
}

#[test]
fn every_method_on_every_instruction_set_here_is_its_definition() {
    for isa in crate::kernels::paths_under_test("the SIMD methods") {
        let ours = dispatch(isa, Battery);
        let mut theirs = definition(ours.lanes);
        // The portable path's multiply-add is not fused: its rounding is a * b, then + c.
        if isa == Kernels::Portable {
            let n = ours.lanes;
            theirs.floats[0] = (0..n)
                .map(|l| (INPUT[l] * INPUT[n + l] + INPUT[2 * n + l]).to_bits())
                .collect();
        }
        // Lanes out of i32's range convert to anything (the trait's contract).
        for (row, (o, t)) in ours.ints.iter().zip(&theirs.ints).enumerate() {
            for (lane, (a, b)) in o.iter().zip(t).enumerate() {
                let out_of_range = (0..3).any(|k| {
                    let at = k * ours.lanes + lane;
                    row < 4 && at < 64 && INPUT[at].abs() >= 2.1e9
                });
                assert!(
                    out_of_range || a == b,
                    "{isa}: ints row {row}, lane {lane}: {a:#x} against {b:#x}"
                );
            }
        }
        assert_eq!(ours.floats, theirs.floats, "{isa}: floats");
        assert_eq!(ours.masks, theirs.masks, "{isa}: masks");
    }
}

#[test]
fn lanes_within_a_row() {
    assert_eq!(Lanes::within(-3, 100, 8), Lanes { lo: 3, hi: 8 });
    assert_eq!(Lanes::within(96, 100, 8), Lanes { lo: 0, hi: 4 });
    assert_eq!(Lanes::within(100, 100, 8), Lanes { lo: 0, hi: 0 });
    assert_eq!(Lanes::within(-9, 100, 8).bits(), 0);
    assert_eq!(Lanes::within(-2, 3, 8), Lanes { lo: 2, hi: 5 });
    assert_eq!(Lanes { lo: 2, hi: 5 }.bits(), 0b11100);
    assert_eq!(Lanes::all(16).bits(), 0xffff);
}
