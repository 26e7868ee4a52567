//! The vector classification paths against the scalar definition, on borders and special floats.

use pixor_config::OutOfRange;

use super::*;

/// 32 × 32 cells of 0.1 m with KITTI's 35 height slices.
fn grid(out_of_range: OutOfRange) -> Grid {
    Grid { columns: 32, rows: 32, slices: 35, origin: [0.0, -1.6, -2.5], res_xy: 0.1, res_z: 0.1, out_of_range }
}

/// Values on and next to every cell border of an axis, and the special floats.
fn axis_values(lo: f32, res: f32, cells: usize) -> Vec<f32> {
    let mut v = vec![0.0, -0.0, f32::MIN_POSITIVE, 1e-45, -1e-45, f32::MAX, f32::MIN, 3e38, -3e38, f32::INFINITY, f32::NEG_INFINITY, f32::NAN];
    for k in -2..=cells as i32 + 2 {
        let border = lo + k as f32 * res;
        v.extend([border, border.next_up(), border.next_down()]);
    }
    v
}

/// A cloud crossing every border, with every kind of special value in every coordinate.
fn hard_cloud(grid: &Grid) -> Vec<[f32; 4]> {
    let xs = axis_values(grid.origin[0], grid.res_xy, grid.columns);
    let ys = axis_values(grid.origin[1], grid.res_xy, grid.rows);
    let zs = axis_values(grid.origin[2], grid.res_z, grid.slices);
    let reflectances = [0.5, 0.0, -0.0, 1e-45, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3e38];
    let mut points = Vec::new();
    for (i, &x) in xs.iter().enumerate() {
        for (j, &y) in ys.iter().enumerate() {
            points.push([x, y, zs[(i * 7 + j * 3) % zs.len()], reflectances[(i + 3 * j) % reflectances.len()]]);
        }
    }
    points.extend(zs.iter().map(|&z| [1.05, 0.05, z, 0.5]));
    // Finite values whose quotients pass 2^31, where a float-to-int conversion saturates.
    for big in [1e9f32, -1e9, 1e10, -1e10, 2.2e9, 3e38] {
        points.extend([[big, 0.05, 0.0, 0.5], [1.05, big, 0.0, 0.5], [1.05, 0.05, big, 0.5]]);
    }
    points
}

/// The kept points of `points` as one chunk on `path`, and the tally.
fn run(path: Path, grid: &Grid, points: &[[f32; 4]]) -> (Tally, Vec<(u32, u32, u32)>) {
    let (mut cells, mut slots, mut reflectances) = (vec![0; points.len()], vec![0; points.len()], vec![0.0; points.len()]);
    let out = Stretch { cells: &mut cells, slots: &mut slots, reflectances: &mut reflectances };
    let (tally, n) = classify_chunk_with(path, grid, points, out);
    // Reflectances by their bits: NaN never reaches here, but -0.0 and 0.0 must stay apart.
    let kept = (0..n).map(|i| (cells[i], slots[i], reflectances[i].to_bits())).collect();
    (tally, kept)
}

/// Every vector path this CPU has keeps what the scalar definition keeps, for whole
/// vectors and for every remainder the portable tail takes.
fn check_path(path: Path) {
    for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
        let grid = grid(out_of_range);
        let points = hard_cloud(&grid);
        for len in [0, 1, 3, 4, 5, 15, 16, 17, 31, 33, 1000, points.len()] {
            let (expected_tally, expected) = run(Path::Portable, &grid, &points[..len]);
            let (tally, kept) = run(path, &grid, &points[..len]);
            assert_eq!(tally, expected_tally, "{path:?} {out_of_range:?} {len} points");
            assert_eq!(kept, expected, "{path:?} {out_of_range:?} {len} points");
        }
        let (tally, kept) = run(Path::Portable, &grid, &points);
        assert!(kept.len() > 1000 && tally.outside_grid > 1000 && tally.non_finite > 1000 && tally.outside_height > 10, "{tally:?}");
    }
}

#[test]
fn the_sse_path_keeps_what_the_scalar_definition_keeps() {
    #[cfg(target_arch = "x86_64")]
    {
        assert!(std::arch::is_x86_feature_detected!("sse4.1"), "this test is meant to run where the SSE4.1 path exists");
        check_path(Path::Sse41);
    }
}

#[test]
fn the_avx512_path_keeps_what_the_scalar_definition_keeps() {
    #[cfg(target_arch = "x86_64")]
    {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            eprintln!("skipped: this CPU has no AVX-512, the runtime classifies with SSE4.1 here");
            return;
        }
        check_path(Path::Avx512);
    }
}

#[test]
fn chunks_keep_their_points_at_the_front_of_their_stretch() {
    let grid = grid(OutOfRange::Channels);
    let points = hard_cloud(&grid);
    let mut kept = KeptPoints::default();
    kept.reserve(points.len()).unwrap();
    let tally = kept.classify(&grid, &points);
    let mut expected_tally = Tally::default();
    let mut chunks = 0;
    for (c, (chunk, ours)) in points.chunks(CHUNK).zip(kept.chunks()).enumerate() {
        let (t, expected) = run(Path::Portable, &grid, chunk);
        let ours: Vec<_> = (0..ours.cells.len()).map(|i| (ours.cells[i], ours.slots[i], ours.reflectances[i].to_bits())).collect();
        assert_eq!(ours, expected, "chunk {c}");
        expected_tally = expected_tally.merge(t);
        chunks += 1;
    }
    assert!(chunks > 2, "the cloud spans several chunks");
    assert_eq!(tally, expected_tally);
}
