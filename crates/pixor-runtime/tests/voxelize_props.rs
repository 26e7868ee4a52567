//! Property tests (proptest): the fast [`Voxelizer`], one instance and one buffer reused
//! frame after frame, against [`voxelize_naive`] on random clouds full of boundary
//! values, bit for bit, and its stats against counts taken from the contract.
//!
//! Boundary values per axis: exactly min and max, the floats just below and above each
//! cell border (by bit manipulation), −0.0, subnormals, ±f32::MAX, ±3e38, ±inf and NaN.
//! The reused tensor is where incremental clearing can leave a stale 1.0 or mean behind,
//! so sequences mix large and empty frames, swap in fresh tensors, interleave a refused
//! call with a tensor of another shape, which must leave the voxelizer's state as it was,
//! and write into tensors a second voxelizer wrote, which must be cleared whole. Each
//! sequence runs on one of the kernel paths this host has.

use std::collections::HashSet;

mod common;
#[path = "common/naive.rs"]
mod naive;

use common::test_config;
use naive::voxelize_naive;
use pixor_config::{
    axis_cells, cell_index, CellAnchor, DetectorConfig, OutOfRange, Resolution, Roi,
};
use pixor_runtime::{Kernels, VoxelStats, VoxelizeError, Voxelizer};
use proptest::prelude::*;

/// A 3.2 m × 3.2 m ROI (32 × 32 cells) with KITTI's heights: small enough for hundreds
/// of cases, with y straddling 0 so that −0.0 and subnormals land on a cell border.
const ROI: Roi = Roi {
    x: [0.0, 3.2],
    y: [-1.6, 1.6],
    z: [-2.5, 1.0],
};
const RESOLUTION: Resolution = Resolution { xy: 0.1, z: 0.1 };
const SLICES: usize = 35;
/// Cell borders are drawn along ±this many metres beyond the ROI, uniform values too.
const MARGIN: f32 = 1.0;
/// Hand-picked points of a frame; a frame may add a bulk of uniform points on top, to
/// span several of the voxelizer's parallel chunks (4096 points).
const MAX_PICKED_POINTS: usize = 300;
const BULK_SIZES: [usize; 3] = [0, 5000, 20_000];
const MAX_FRAMES: usize = 6;

/// The paper's layout (below/above channels, centre anchor) or philip-huang's (points
/// outside the heights dropped, corner anchor) on the small ROI.
fn config(out_of_range: OutOfRange) -> DetectorConfig {
    let anchor = match out_of_range {
        OutOfRange::Channels => CellAnchor::Center,
        OutOfRange::Drop => CellAnchor::Corner,
    };
    DetectorConfig {
        pre_nms_top_k: 100,
        ..test_config(ROI, RESOLUTION, SLICES, out_of_range, anchor)
    }
}

/// The next float towards −∞ (`f32::next_down`, stable only from Rust 1.86).
fn next_down(v: f32) -> f32 {
    match v {
        0.0 => -f32::from_bits(1), // both zeros
        v if v > 0.0 => f32::from_bits(v.to_bits() - 1),
        v => f32::from_bits(v.to_bits() + 1),
    }
}

fn next_up(v: f32) -> f32 {
    -next_down(-v)
}

const SPECIAL_VALUES: [f32; 14] = [
    0.0,
    -0.0,
    f32::from_bits(1), // smallest subnormal
    -f32::from_bits(1),
    f32::from_bits(0x007f_ffff), // largest subnormal
    -f32::MIN_POSITIVE,
    3e38,
    -3e38,
    f32::MAX,
    f32::MIN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NAN,
    f32::from_bits(0xffc0_0001), // a negative NaN with a payload
];

/// Floats in their numeric order as unsigned integers (−0.0 just below +0.0).
fn order_key(v: f32) -> u32 {
    let bits = v.to_bits();
    if bits >> 31 == 1 {
        !bits
    } else {
        bits | 0x8000_0000
    }
}

fn from_order_key(key: u32) -> f32 {
    f32::from_bits(if key >> 31 == 1 {
        key & 0x7fff_ffff
    } else {
        !key
    })
}

/// The first float of cell `k` along an axis, by the contract's own arithmetic
/// ([`cell_index`], monotone in the value): the float below it lies in cell k − 1.
/// A binary search over the floats in order: stepping one ulp at a time from
/// `lo + k·res` takes ~10^9 steps where the border is 0.0 and the guess 1e-7.
fn exact_border(lo: f32, res: f32, k: i64) -> f32 {
    let guess = lo + k as f32 * res;
    let (mut below, mut above) = (order_key(guess - 4.0 * res), order_key(guess + 4.0 * res));
    debug_assert!(cell_index(from_order_key(below), lo, res) < Some(k));
    debug_assert!(cell_index(from_order_key(above), lo, res) >= Some(k));
    while above - below > 1 {
        let middle = below + (above - below) / 2;
        if cell_index(from_order_key(middle), lo, res) >= Some(k) {
            above = middle;
        } else {
            below = middle;
        }
    }
    from_order_key(above)
}

/// A coordinate along an axis of range `[lo, hi)` cut into cells of `res`: uniform, on
/// or next to a cell border (exact, by [`exact_border`]), at the range's ends, special.
fn axis_value([lo, hi]: [f32; 2], res: f32) -> impl Strategy<Value = f32> {
    let margin_cells = (MARGIN / res).round() as i64;
    let borders = -margin_cells..=axis_cells([lo, hi], res) as i64 + margin_cells;
    prop_oneof![
        5 => (lo - MARGIN)..(hi + MARGIN),
        3 => (borders, -1..=1i32).prop_map(move |(k, nudge)| {
            let border = exact_border(lo, res, k);
            match nudge {
                -1 => next_down(border),
                1 => next_up(border),
                _ => border,
            }
        }),
        1 => prop::sample::select(vec![lo, next_up(lo), next_down(lo), hi, next_down(hi), next_up(hi)]),
        1 => prop::sample::select(SPECIAL_VALUES.to_vec()),
    ]
}

/// Reflectances, including values whose f64 sum depends on the order of summation.
fn reflectance() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => 0.0..1.0f32,
        1 => prop::sample::select(vec![0.0, 1.0, 0.5, 1e20, -1e20, 1e-30]),
        1 => prop::sample::select(SPECIAL_VALUES.to_vec()),
    ]
}

fn point() -> impl Strategy<Value = [f32; 4]> {
    (
        axis_value(ROI.x, RESOLUTION.xy),
        axis_value(ROI.y, RESOLUTION.xy),
        axis_value(ROI.z, RESOLUTION.z),
        reflectance(),
    )
        .prop_map(|(x, y, z, r)| [x, y, z, r])
}

/// One call of the sequence.
#[derive(Debug, Clone)]
struct Frame {
    picked: Vec<[f32; 4]>,
    bulk: usize,
    bulk_seed: u64,
    /// Voxelize into a new tensor instead of the reused one.
    fresh_buffer: bool,
    /// First try a tensor of another shape, which must be refused without side effects.
    refused_call_first: bool,
    /// Voxelize into a tensor a second voxelizer wrote with another frame (this one's
    /// stays as it was, and the next frame must still clear it right).
    foreign_tensor: bool,
}

fn frame() -> impl Strategy<Value = Frame> {
    (
        prop::collection::vec(point(), 0..MAX_PICKED_POINTS),
        prop::sample::select(BULK_SIZES.to_vec()),
        any::<u64>(),
        prop::bool::weighted(0.2),
        prop::bool::weighted(0.2),
        prop::bool::weighted(0.3),
    )
        .prop_map(
            |(picked, bulk, bulk_seed, fresh_buffer, refused_call_first, foreign_tensor)| Frame {
                picked,
                bulk,
                bulk_seed,
                fresh_buffer,
                refused_call_first,
                foreign_tensor,
            },
        )
}

/// SplitMix64 in [0, 1): the bulk points are many, so they come from a seed rather
/// than from proptest (which would shrink them one by one).
fn unit(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

impl Frame {
    /// The picked points with the bulk interleaved, half of it piled into a few columns
    /// so that means over many points (summed in file order) are exercised.
    fn cloud(&self) -> Vec<[f32; 4]> {
        let mut state = self.bulk_seed;
        let span = |state: &mut u64, [lo, hi]: [f32; 2]| {
            lo - MARGIN + (hi - lo + 2.0 * MARGIN) * unit(state)
        };
        let bulk: Vec<[f32; 4]> = (0..self.bulk)
            .map(|k| {
                let (x, y) = if k % 2 == 0 {
                    (
                        ROI.x[0] + 0.05 + 0.1 * (k % 7) as f32,
                        ROI.y[0] + 0.05 + 0.1 * (k % 3) as f32,
                    )
                } else {
                    (span(&mut state, ROI.x), span(&mut state, ROI.y))
                };
                [x, y, span(&mut state, ROI.z), unit(&mut state)]
            })
            .collect();
        // Each picked point goes before a random bulk point (or last), keeping both orders.
        let mut picked: Vec<(usize, [f32; 4])> = self
            .picked
            .iter()
            .map(|&p| {
                (
                    ((unit(&mut state) * (bulk.len() + 1) as f32) as usize).min(bulk.len()),
                    p,
                )
            })
            .collect();
        picked.sort_by_key(|&(at, _)| at);
        let mut points = Vec::with_capacity(bulk.len() + picked.len());
        let mut picked = picked.into_iter().peekable();
        for (k, &b) in bulk.iter().enumerate() {
            while let Some((_, p)) = picked.next_if(|&(at, _)| at == k) {
                points.push(p);
            }
            points.push(b);
        }
        points.extend(picked.map(|(_, p)| p));
        points
    }
}

/// What the module's contract says the stats are, counted point by point.
fn contract_stats(config: &DetectorConfig, points: &[[f32; 4]]) -> VoxelStats {
    let layout = config.layout().unwrap();
    let (width, height) = config.grid_xy();
    let mut stats = VoxelStats {
        points: points.len(),
        ..VoxelStats::default()
    };
    let mut occupied = HashSet::new();
    for &[x, y, z, r] in points {
        if ![x, y, z, r].iter().all(|v| v.is_finite()) {
            stats.non_finite += 1;
            continue;
        }
        let index = |v, min, res| cell_index(v, min, res).expect("finite values give an index");
        let (ix, iy, iz) = (
            index(x, ROI.x[0], RESOLUTION.xy),
            index(y, ROI.y[0], RESOLUTION.xy),
            index(z, ROI.z[0], RESOLUTION.z),
        );
        if !(0..width as i64).contains(&ix) || !(0..height as i64).contains(&iy) {
            stats.outside_grid += 1;
            continue;
        }
        let in_height = (0..SLICES as i64).contains(&iz);
        stats.outside_height += usize::from(!in_height);
        if in_height || layout.out_of_range == OutOfRange::Channels {
            occupied.insert((ix, iy));
        }
    }
    stats.occupied_columns = occupied.len();
    stats
}

/// Panics naming the first differing element, as (channel, row, column).
fn assert_same_bits(
    label: &str,
    shape: [usize; 4],
    ours: &[f32],
    naive: &[f32],
) -> Result<(), TestCaseError> {
    prop_assert_eq!(ours.len(), naive.len(), "{}: lengths", label);
    let [_, _, height, width] = shape;
    if let Some(i) = (0..ours.len()).find(|&i| ours[i].to_bits() != naive[i].to_bits()) {
        let (c, row, col) = (i / (height * width), i / width % height, i % width);
        prop_assert!(
            false,
            "{}: (c {}, row {}, col {}): voxelizer {:e} ({:#010x}), naive {:e} ({:#010x})",
            label,
            c,
            row,
            col,
            ours[i],
            ours[i].to_bits(),
            naive[i],
            naive[i].to_bits()
        );
    }
    Ok(())
}

/// Frames in pools of 2, 1 and 3 threads in turn: the voxelizer splits a frame into one
/// band of cells per thread, whatever the machine's core count.
fn check_sequence(
    out_of_range: OutOfRange,
    frames: &[Frame],
    path: usize,
) -> Result<(), TestCaseError> {
    check_config_sequence(&config(out_of_range), frames, &pools(&[2, 1, 3]), path)
}

/// Height slices of [`FINE_Z`]: more than 64 flag channels, so a column's channel mask
/// takes two words.
const FINE_SLICES: usize = 112;
const FINE_Z: Resolution = Resolution {
    xy: 0.1,
    z: 0.031_25,
};

/// As [`check_sequence`], with `FINE_SLICES` height slices, frame k voxelized in a pool
/// of `threads[k % threads.len()]` threads (so with that many groups of planes written in
/// parallel, changing from one frame to the next).
fn check_threads_sequence(
    threads: &[usize],
    frames: &[Frame],
    path: usize,
) -> Result<(), TestCaseError> {
    let config = DetectorConfig {
        pre_nms_top_k: 100,
        ..test_config(
            ROI,
            FINE_Z,
            FINE_SLICES,
            OutOfRange::Channels,
            CellAnchor::Center,
        )
    };
    check_config_sequence(&config, frames, &pools(threads), path)
}

/// Height slices of [`MID_Z`]: 58 flag channels, leaving 6 bits of the voxelizer's
/// per-cell word for a count, so a frame with 64 kept points or more goes by its
/// cell-to-column table and a smaller one by its accumulators: sequences switch between
/// the two.
const MID_SLICES: usize = 56;
const MID_Z: Resolution = Resolution { xy: 0.1, z: 0.0625 };

fn check_mid_sequence(
    threads: &[usize],
    frames: &[Frame],
    path: usize,
) -> Result<(), TestCaseError> {
    let config = DetectorConfig {
        pre_nms_top_k: 100,
        ..test_config(
            ROI,
            MID_Z,
            MID_SLICES,
            OutOfRange::Channels,
            CellAnchor::Center,
        )
    };
    check_config_sequence(&config, frames, &pools(threads), path)
}

/// One rayon pool per thread count.
fn pools(threads: &[usize]) -> Vec<rayon::ThreadPool> {
    threads
        .iter()
        .map(|&n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        })
        .collect()
}

/// Frame k is voxelized in `pools[k % pools.len()]`, or the global pool if there are
/// none, on the `path`-th kernel path this host has.
fn check_config_sequence(
    config: &DetectorConfig,
    frames: &[Frame],
    pools: &[rayon::ThreadPool],
    path: usize,
) -> Result<(), TestCaseError> {
    let out_of_range = config.layout().unwrap().out_of_range;
    let config = config.clone();
    let available = Kernels::available();
    let kernels = available[path % available.len()];
    let mut voxelizer = Voxelizer::new(&config, kernels).unwrap();
    let mut bev = voxelizer.tensor().unwrap();
    let mut second = Voxelizer::new(&config, Kernels::Portable).unwrap();
    let other_shape = Voxelizer::new(&half_grid(&config), kernels).unwrap();
    for (k, frame) in frames.iter().enumerate() {
        let label = format!("{out_of_range:?} frame {k} ({kernels})");
        let points = frame.cloud();
        if frame.refused_call_first {
            let mut wrong = other_shape.tensor().unwrap();
            let refused = voxelizer.voxelize(&points, &mut wrong);
            prop_assert!(
                matches!(refused, Err(VoxelizeError::BufferLength { .. })),
                "{}: {:?}",
                label,
                refused
            );
        }
        if frame.fresh_buffer {
            bev = voxelizer.tensor().unwrap();
        }
        let naive = voxelize_naive(&config, &points).unwrap();
        let pool = pools.get(k % pools.len().max(1));
        let in_pool = |f: &mut (dyn FnMut() -> Result<VoxelStats, VoxelizeError> + Send)| match pool
        {
            Some(pool) => pool.install(f),
            None => f(),
        };
        let stats = if frame.foreign_tensor {
            let mut foreign = second.tensor().unwrap();
            let mut other_points = points.clone();
            other_points.reverse();
            other_points.truncate(other_points.len() / 2);
            second.voxelize(&other_points, &mut foreign).unwrap();
            let stats = in_pool(&mut || voxelizer.voxelize(&points, &mut foreign)).unwrap();
            assert_same_bits(
                &format!("{label} (foreign tensor)"),
                voxelizer.shape(),
                foreign.as_slice(),
                &naive,
            )?;
            stats
        } else {
            let stats = in_pool(&mut || voxelizer.voxelize(&points, &mut bev)).unwrap();
            assert_same_bits(&label, voxelizer.shape(), bev.as_slice(), &naive)?;
            stats
        };
        prop_assert_eq!(stats, contract_stats(&config, &points), "{}: stats", label);
    }
    Ok(())
}

/// `config` over the lower half of its rows: a tensor of another shape.
fn half_grid(config: &DetectorConfig) -> DetectorConfig {
    let mut half = config.clone();
    half.input_shape[2] /= 2;
    half.roi.y[1] = half.roi.y[0] + half.input_shape[2] as f32 * half.resolution.xy;
    half
}

proptest! {
    #[test]
    fn reused_voxelizer_matches_the_naive_one_with_the_paper_layout(
        frames in prop::collection::vec(frame(), 1..=MAX_FRAMES),
        path in 0..4usize,
    ) {
        check_sequence(OutOfRange::Channels, &frames, path)?;
    }

    #[test]
    fn reused_voxelizer_matches_the_naive_one_with_the_philip_huang_layout(
        frames in prop::collection::vec(frame(), 1..=MAX_FRAMES),
        path in 0..4usize,
    ) {
        check_sequence(OutOfRange::Drop, &frames, path)?;
    }

    #[test]
    fn any_thread_count_and_two_word_channel_masks_match_the_naive_one(
        threads in prop::collection::vec(prop::sample::select(vec![1usize, 2, 3, 7, 64]), 1..=3),
        frames in prop::collection::vec(frame(), 1..=MAX_FRAMES),
        path in 0..4usize,
    ) {
        check_threads_sequence(&threads, &frames, path)?;
    }

    #[test]
    fn frames_too_large_for_the_per_cell_word_match_the_naive_one(
        threads in prop::collection::vec(prop::sample::select(vec![1usize, 2, 3]), 1..=2),
        frames in prop::collection::vec(frame(), 1..=MAX_FRAMES),
        path in 0..4usize,
    ) {
        check_mid_sequence(&threads, &frames, path)?;
    }
}

/// The strategies must really reach the boundaries they are written for; a strategy
/// that silently stopped producing them would make the properties above vacuous.
#[test]
fn the_border_strategy_produces_exact_borders_and_their_neighbours() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = axis_value(ROI.x, RESOLUTION.xy);
    let values: Vec<f32> = (0..4000)
        .map(|_| strategy.new_tree(&mut runner).unwrap().current())
        .collect();
    let has = |wanted: f32| values.iter().any(|v| v.to_bits() == wanted.to_bits());
    for wanted in [
        ROI.x[0],
        -0.0,
        next_down(ROI.x[1]),
        ROI.x[1],
        f32::from_bits(1),
        3e38,
        f32::INFINITY,
    ] {
        assert!(
            has(wanted),
            "{wanted:e} ({:#010x}) never drawn",
            wanted.to_bits()
        );
    }
    assert!(values.iter().any(|v| v.is_nan()), "NaN never drawn");
    let border = exact_border(ROI.x[0], RESOLUTION.xy, 5);
    assert_eq!(cell_index(border, ROI.x[0], RESOLUTION.xy), Some(5));
    assert_eq!(
        cell_index(next_down(border), ROI.x[0], RESOLUTION.xy),
        Some(4)
    );
    assert!(
        has(border) && has(next_down(border)) && has(next_up(border)),
        "border {border:e} or its neighbours never drawn"
    );
}
