//! The voxelizer against `tools/voxelize_reference.py` (numpy), bit for bit, on every
//! shared KITTI sweep and on crafted boundary clouds, for both channel layouts; and the
//! reused fast voxelizer against the naive one on a sequence of random clouds.

mod common;
#[path = "common/kernel_paths.rs"]
mod kernel_paths;
#[path = "common/naive.rs"]
mod naive;
#[path = "voxelize_reference/support.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::time::Instant;

use kernel_paths::kernel_paths;
use naive::voxelize_naive;
use pixor_config::{CellAnchor, DetectorConfig, OutOfRange, Resolution, Roi};
use pixor_runtime::{Kernels, OptionsError, VoxelizeError, Voxelizer};
use support::{
    assert_same_bits, config, paper, philip_huang, read_bin, stem, write_bin, Reference, KITTI_ROI,
};

/// `Auto` takes the best path this CPU has; a forced path runs where the CPU has it and
/// is refused, naming what it runs, where it does not.
#[test]
fn the_classification_path_is_the_best_the_cpu_has_or_the_one_forced() {
    let config = paper();
    let best = Voxelizer::new(&config, Kernels::Auto).unwrap().kernels();
    assert_eq!(best, Kernels::available()[0]);
    for k in Kernels::PATHS {
        match Voxelizer::new(&config, k) {
            Ok(voxelizer) => assert!(k.runs_here() && voxelizer.kernels() == k, "{k}"),
            Err(VoxelizeError::Kernels(OptionsError::Kernels {
                requested,
                available,
            })) => {
                assert!(!k.runs_here() && requested == k && available == Kernels::available())
            }
            Err(e) => panic!("{k}: {e}"),
        }
    }
}

#[test]
fn kitti_sweeps_match_the_numpy_reference_bit_for_bit() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let files = pixor_testkit::kitti_velodyne_files();
    let paths = kernel_paths("voxelizer on the KITTI sweeps");
    for config in [paper(), philip_huang()] {
        let mut voxelizers: Vec<Voxelizer> = paths
            .iter()
            .map(|&k| Voxelizer::new(&config, k).unwrap())
            .collect();
        let mut tensors: Vec<_> = voxelizers.iter().map(|v| v.tensor().unwrap()).collect();
        // velodyne/ and velodyne_reduced/ share stems: one reference run per folder.
        let mut folders: Vec<&Path> = files.iter().map(|f| f.parent().unwrap()).collect();
        folders.dedup();
        for folder in folders {
            let work = tempfile::tempdir().unwrap();
            let bins: Vec<PathBuf> = files
                .iter()
                .filter(|f| f.parent() == Some(folder))
                .cloned()
                .collect();
            let reference = Reference::run(&python, &config, work.path(), &bins);
            // One voxelizer and one tensor per path across all frames: each frame clears
            // only what the previous one wrote.
            for bin in &bins {
                let points = read_bin(bin);
                for (voxelizer, bev) in voxelizers.iter_mut().zip(tensors.iter_mut()) {
                    let started = Instant::now();
                    let stats = voxelizer.voxelize(&points, bev).unwrap();
                    let elapsed = started.elapsed();
                    let label = format!(
                        "{} ({:?}, {})",
                        bin.display(),
                        config.layout().unwrap().out_of_range,
                        voxelizer.kernels()
                    );
                    // Informational only: other tests run alongside, and the first frame faults pages in.
                    println!(
                        "{label}: {} points in {:.2} ms",
                        points.len(),
                        elapsed.as_secs_f64() * 1e3
                    );
                    let (shape, expected) = reference.tensor(&stem(bin));
                    assert_eq!(shape, voxelizer.shape(), "{label}: reference shape");
                    assert_same_bits(&label, voxelizer.shape(), bev.as_slice(), &expected);
                    assert_eq!(stats, reference.stats(&stem(bin)), "{label}: stats");
                }
            }
        }
    }
}

fn next_down(v: f32) -> f32 {
    match v {
        0.0 => -f32::from_bits(1),
        v if v > 0.0 => f32::from_bits(v.to_bits() - 1),
        v => f32::from_bits(v.to_bits() + 1),
    }
}

/// Column (x, y) centres used for single-purpose points of the crafted cloud.
const Z_MAX_COLUMN: [f32; 2] = [20.05, 10.05];
const OUT_OF_HEIGHT_COLUMN: [f32; 2] = [30.05, 5.05];
/// Reflectances whose f64 sum depends on the order: 1e20 - 1e20 + 1 = 1, 1 - 1e20 + 1e20 = 0.
const ORDER_SENSITIVE: [f32; 3] = [1e20, -1e20, 1.0];

/// Boundary values of the paper's ROI, non-finite values, and order-sensitive means;
/// returns the cloud and how many of its points have a non-finite value.
fn crafted_cloud() -> (Vec<[f32; 4]>, usize) {
    let tiny = f32::from_bits(1);
    let [x0, x1] = KITTI_ROI.x;
    let [y0, y1] = KITTI_ROI.y;
    let [z0, z1] = KITTI_ROI.z;
    let mut points = vec![
        [x0, y0, z0, 0.25],
        [-0.0, -0.0, -0.0, -0.0],
        [next_down(x1), next_down(y1), 0.0, 0.5],
        [x1, 0.0, 0.0, 0.5],
        [next_down(x0), 0.0, 0.0, 0.5],
        [-tiny, 0.0, 0.0, 0.5],
        [tiny, tiny, tiny, tiny],
        [f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 0.5, 0.5],
        [5.0, y1, 0.0, 0.5],
        [5.0, next_down(y0), 0.0, 0.5],
        [5.0, y0, next_down(z0), 0.5],
        [6.0, 1.0, next_down(z1), 0.5],
        [6.0, 1.0, 3e38, 0.5],
        [6.0, 1.0, -3e38, 0.5],
        [3e38, 1.0, 0.0, 0.5],
        [-3e38, 1.0, 0.0, 0.5],
        [7.0, 3e38, 0.0, 0.5],
        [7.0, -3e38, 0.0, 0.5],
        [f32::MAX, f32::MAX, f32::MAX, f32::MAX],
        [7.0, 2.0, 0.0, 3e38],
        [7.0, 2.0, 0.1, 3e38],
        [Z_MAX_COLUMN[0], Z_MAX_COLUMN[1], z1, 0.75],
        [OUT_OF_HEIGHT_COLUMN[0], OUT_OF_HEIGHT_COLUMN[1], 5.0, 0.9],
        [OUT_OF_HEIGHT_COLUMN[0], OUT_OF_HEIGHT_COLUMN[1], -5.0, 0.1],
    ];
    // The order-sensitive column, interleaved with points of other columns of its row.
    for (k, r) in ORDER_SENSITIVE.into_iter().enumerate() {
        points.push([10.05, 0.05, -2.0 + k as f32, r]);
        points.push([11.05 + k as f32, 0.05, -1.0, 0.5]);
    }
    // Values on or near cell boundaries all over the grid.
    for k in 0..=700 {
        let step = k as f32 * 0.1;
        points.push([
            step,
            y0 + step,
            z0 + (k % 37) as f32 * 0.1,
            (k % 100) as f32 / 100.0,
        ]);
    }
    let finite = points.len();
    let bad = [
        f32::NAN,
        -f32::NAN,
        f32::from_bits(0xffc0_0001),
        f32::INFINITY,
        f32::NEG_INFINITY,
    ];
    for value in bad {
        for axis in 0..4 {
            let mut point = [10.05, 0.05, 0.0, 0.5];
            point[axis] = value;
            points.push(point);
        }
    }
    let non_finite = points.len() - finite;
    (points, non_finite)
}

/// Index of element (channel, the cell holding `xy`) of `config`'s tensor, from the contract.
fn element(config: &DetectorConfig, channel: usize, [x, y]: [f32; 2]) -> usize {
    let [_, _, height, width] = config.input_shape;
    let ix = ((x - config.roi.x[0]) / config.resolution.xy).floor() as usize;
    let iy = ((y - config.roi.y[0]) / config.resolution.xy).floor() as usize;
    channel * height * width + iy * width + ix
}

#[test]
fn crafted_clouds_match_the_numpy_reference_bit_for_bit() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let (cloud, non_finite) = crafted_cloud();
    let reversed: Vec<[f32; 4]> = cloud.iter().rev().copied().collect();
    for config in [paper(), philip_huang()] {
        let work = tempfile::tempdir().unwrap();
        let frames = [
            ("crafted", &cloud),
            ("empty", &Vec::new()),
            ("reversed", &reversed),
        ];
        let bins: Vec<PathBuf> = frames
            .iter()
            .map(|(name, points)| {
                let path = work.path().join(format!("{name}.bin"));
                write_bin(&path, points);
                path
            })
            .collect();
        let reference = Reference::run(&python, &config, work.path(), &bins);
        let layout = config.layout().unwrap();
        for kernels in kernel_paths("voxelizer on crafted clouds") {
            let mut voxelizer = Voxelizer::new(&config, kernels).unwrap();
            let mut tensor = voxelizer.tensor().unwrap();
            for (name, points) in frames.iter().chain(&frames[..1]) {
                let label = format!("{name} ({:?}, {kernels})", layout.out_of_range);
                let stats = voxelizer.voxelize(points, &mut tensor).unwrap();
                let bev = tensor.as_slice();
                let (_, expected) = reference.tensor(name);
                assert_same_bits(&label, voxelizer.shape(), bev, &expected);
                assert_same_bits(
                    &format!("{label}, naive"),
                    voxelizer.shape(),
                    &voxelize_naive(&config, points).unwrap(),
                    &expected,
                );
                assert_eq!(stats, reference.stats(name), "{label}: stats");
                if points.is_empty() {
                    assert!(
                        bev.iter().all(|v| v.to_bits() == 0),
                        "{label}: an empty cloud leaves +0.0 everywhere"
                    );
                    continue;
                }
                assert_eq!(stats.non_finite, non_finite, "{label}: non-finite points");
                // A point exactly at z max is 'above' (iz = nz), alone in its column.
                let (slices, mean) = (layout.height_slices, layout.reflectance_channel());
                let column: Vec<f32> = (0..layout.channel_count())
                    .map(|c| bev[element(&config, c, Z_MAX_COLUMN)])
                    .collect();
                let only_points_below_and_above: Vec<f32> = (0..layout.channel_count())
                    .map(|c| bev[element(&config, c, OUT_OF_HEIGHT_COLUMN)])
                    .collect();
                match layout.out_of_range {
                    OutOfRange::Channels => {
                        let mut expected = vec![0.0; layout.channel_count()];
                        expected[slices + 1] = 1.0;
                        expected[mean] = 0.75;
                        assert_eq!(column, expected, "{label}: the z max column");
                        expected = vec![0.0; layout.channel_count()];
                        expected[slices] = 1.0;
                        expected[slices + 1] = 1.0;
                        expected[mean] = ((0.9f32 as f64 + 0.1f32 as f64) / 2.0) as f32;
                        assert_eq!(
                            only_points_below_and_above, expected,
                            "{label}: the out-of-height column"
                        );
                    }
                    OutOfRange::Drop => {
                        assert!(
                            column.iter().all(|&v| v == 0.0),
                            "{label}: z max point not dropped: {column:?}"
                        );
                        assert!(
                            only_points_below_and_above.iter().all(|&v| v == 0.0),
                            "{label}: {only_points_below_and_above:?}"
                        );
                    }
                }
            }
        }
    }
}

/// xorshift64*: deterministic pseudo-random numbers without a dependency.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, [lo, hi]: [f32; 2]) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// A cloud over a margin around `roi`, a third of it piled into a few columns.
fn random_cloud(rng: &mut Rng, roi: &Roi, len: usize) -> Vec<[f32; 4]> {
    let widen = |[lo, hi]: [f32; 2]| [lo - 0.5, hi + 0.5];
    (0..len)
        .map(|k| {
            let (x, y) = if k % 3 == 0 {
                (roi.x[0] + (k % 5) as f32 * 0.1 + 0.05, roi.y[0] + 0.05)
            } else {
                (rng.range(widen(roi.x)), rng.range(widen(roi.y)))
            };
            let z = if k % 101 == 0 {
                f32::NAN
            } else {
                rng.range(widen(roi.z))
            };
            [x, y, z, rng.unit()]
        })
        .collect()
}

#[test]
fn reused_voxelizer_matches_the_naive_one_frame_after_frame() {
    let roi = Roi {
        x: [0.0, 6.4],
        y: [-3.2, 3.2],
        z: [-1.0, 1.0],
    };
    let resolution = Resolution { xy: 0.1, z: 0.25 };
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let paths = kernel_paths("voxelizer frame after frame");
    for (out_of_range, kernels) in [OutOfRange::Channels, OutOfRange::Drop]
        .into_iter()
        .flat_map(|o| paths.iter().map(move |&k| (o, k)))
    {
        let config = config(roi, resolution, 8, out_of_range, CellAnchor::Center);
        let mut voxelizer = Voxelizer::new(&config, kernels).unwrap();
        let mut bev = voxelizer.tensor().unwrap();
        for (frame, len) in [3000, 0, 500, 17, 20_000, 1200, 1200]
            .into_iter()
            .enumerate()
        {
            let points = random_cloud(&mut rng, &roi, len);
            let stats = voxelizer.voxelize(&points, &mut bev).unwrap();
            let naive = voxelize_naive(&config, &points).unwrap();
            assert_same_bits(
                &format!("frame {frame} ({out_of_range:?}, {kernels})"),
                voxelizer.shape(),
                bev.as_slice(),
                &naive,
            );
            assert_eq!(stats.points, len);
        }
    }
}

/// A tensor of another shape is refused and leaves the voxelizer usable; a tensor of
/// the same shape that another voxelizer wrote, or this one before another, is cleared
/// whole: whatever tensor comes, it holds the frame's tensor afterwards.
#[test]
fn any_tensor_of_the_shape_holds_the_frame_and_another_shape_is_refused() {
    let config = paper();
    let mut voxelizer = Voxelizer::new(&config, Kernels::Auto).unwrap();
    let points = [[1.05, 0.05, 0.0, 0.5]];
    let small = config_with_grid(&config, 64, 64);
    let mut other_shape = Voxelizer::new(&small, Kernels::Auto)
        .unwrap()
        .tensor()
        .unwrap();
    let err = voxelizer.voxelize(&points, &mut other_shape).unwrap_err();
    assert!(matches!(err, VoxelizeError::BufferLength { .. }), "{err}");
    let message = err.to_string();
    assert!(
        message.contains(&(38 * 64 * 64).to_string()) && message.contains("[1, 38, 800, 700]"),
        "{message}"
    );
    let mut bev = voxelizer.tensor().unwrap();
    voxelizer.voxelize(&points, &mut bev).unwrap();
    let expected = voxelize_naive(&config, &points).unwrap();
    assert_same_bits(
        "after the error",
        voxelizer.shape(),
        bev.as_slice(),
        &expected,
    );
    // Another voxelizer's tensor, and this one's older tensor, both hold other frames.
    let elsewhere: Vec<[f32; 4]> = (0..400)
        .map(|i| [2.05 + i as f32 * 0.1, 1.05, -1.0, 0.25])
        .collect();
    let mut second = Voxelizer::new(&config, Kernels::Portable).unwrap();
    let mut foreign = second.tensor().unwrap();
    second.voxelize(&elsewhere, &mut foreign).unwrap();
    let mut newer = voxelizer.tensor().unwrap();
    voxelizer.voxelize(&elsewhere, &mut newer).unwrap();
    for (label, tensor) in [
        ("another voxelizer's", &mut foreign),
        ("an older", &mut bev),
    ] {
        voxelizer.voxelize(&points, tensor).unwrap();
        assert_same_bits(label, voxelizer.shape(), tensor.as_slice(), &expected);
    }
}

/// `config` over a `rows × columns` grid of its resolution from its ROI's corner.
fn config_with_grid(config: &DetectorConfig, rows: usize, columns: usize) -> DetectorConfig {
    let mut small = config.clone();
    let res = config.resolution.xy;
    small.roi.x[1] = small.roi.x[0] + columns as f32 * res;
    small.roi.y[1] = small.roi.y[0] + rows as f32 * res;
    small.input_shape[2] = rows;
    small.input_shape[3] = columns;
    small
}

#[test]
fn inconsistent_config_is_refused() {
    let mut config = paper();
    config.input_shape[3] = 704;
    let err = Voxelizer::new(&config, Kernels::Auto).unwrap_err();
    assert!(
        matches!(err, VoxelizeError::Config(_)) && err.to_string().contains("704"),
        "{err}"
    );
    assert!(voxelize_naive(&config, &[]).is_err());
}
