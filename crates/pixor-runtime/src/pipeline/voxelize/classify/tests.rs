//! The vector classification paths against the scalar definition, on borders and special floats.

use pixor_config::OutOfRange;

use super::*;
use crate::pipeline::voxelize::grid::PointCode;

/// 32 × 32 cells of 0.1 m with KITTI's 35 height slices.
fn grid(out_of_range: OutOfRange) -> Grid {
    Grid {
        columns: 32,
        rows: 32,
        slices: 35,
        origin: [0.0, -1.6, -2.5],
        res_xy: 0.1,
        res_z: 0.1,
        out_of_range,
    }
}

/// Values on and next to every cell border of an axis, and the special floats.
fn axis_values(lo: f32, res: f32, cells: usize) -> Vec<f32> {
    let mut v = vec![
        0.0,
        -0.0,
        f32::MIN_POSITIVE,
        1e-45,
        -1e-45,
        f32::MAX,
        f32::MIN,
        3e38,
        -3e38,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
    ];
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
    let reflectances = [
        0.5,
        0.0,
        -0.0,
        1e-45,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        3e38,
    ];
    let mut points = Vec::new();
    for (i, &x) in xs.iter().enumerate() {
        for (j, &y) in ys.iter().enumerate() {
            points.push([
                x,
                y,
                zs[(i * 7 + j * 3) % zs.len()],
                reflectances[(i + 3 * j) % reflectances.len()],
            ]);
        }
    }
    points.extend(zs.iter().map(|&z| [1.05, 0.05, z, 0.5]));
    // Finite values whose quotients pass 2^31, where a float-to-int conversion saturates.
    for big in [1e9f32, -1e9, 1e10, -1e10, 2.2e9, 3e38] {
        points.extend([
            [big, 0.05, 0.0, 0.5],
            [1.05, big, 0.0, 0.5],
            [1.05, 0.05, big, 0.5],
        ]);
    }
    // Each border a few to a few hundred units in the last place away, one axis at a time,
    // grouped by distance so that whole vectors hold nothing closer.
    for ulps in [2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 128, 256] {
        for (axis, (lo, res, cells)) in [
            (grid.origin[0], grid.res_xy, grid.columns),
            (grid.origin[1], grid.res_xy, grid.rows),
            (grid.origin[2], grid.res_z, grid.slices),
        ]
        .into_iter()
        .enumerate()
        {
            for k in -1..=cells as i32 + 1 {
                let border = lo + k as f32 * res;
                for step in [f32::next_up, f32::next_down] {
                    let value = (0..ulps).fold(border, |v, _| step(v));
                    let mut point = [1.05, 0.05, 0.0, 0.5];
                    point[axis] = value;
                    points.push(point);
                }
            }
        }
    }
    points
}

/// Inner band bounds to sort into: one band; three; empty bands at both ends and between.
const INNER_BOUNDS: [&[u32]; 3] = [&[], &[341, 682], &[0, 500, 500, 1024]];

/// A kept point as compared: band, cell, slot, reflectance by its bits (NaN never
/// reaches here, but -0.0 and 0.0 must stay apart).
type Kept = (usize, u32, u32, u32);

/// Per chunk of [`CHUNK`], the kept points of `points` on `path` band by band, and the tally.
fn run(
    path: Kernels,
    grid: &Grid,
    points: &[[f32; 4]],
    inner_bounds: &[u32],
) -> (Tally, Vec<Vec<Kept>>) {
    let bands = inner_bounds.len() + 1;
    let mut tally = Tally::default();
    let mut chunks = Vec::new();
    for chunk in points.chunks(CHUNK) {
        let (mut cells, mut slots, mut reflectances) = (
            vec![0; bands * CHUNK],
            vec![0; bands * CHUNK],
            vec![0.0; bands * CHUNK],
        );
        let mut counts = vec![0; bands];
        let out = ChunkOut {
            cells: &mut cells,
            slots: &mut slots,
            reflectances: &mut reflectances,
            counts: &mut counts,
            inner_bounds,
        };
        tally = tally.merge(classify_chunk(path, grid, chunk, out));
        let kept = (0..bands)
            .flat_map(|b| (b * CHUNK..b * CHUNK + counts[b]).map(move |i| (b, i)))
            .map(|(b, i)| (b, cells[i], slots[i], reflectances[i].to_bits()))
            .collect();
        chunks.push(kept);
    }
    (tally, chunks)
}

/// The same from [`Grid::classify`] and [`band_of`], point by point: the definition.
fn definition(grid: &Grid, points: &[[f32; 4]], inner_bounds: &[u32]) -> Vec<Vec<Kept>> {
    points
        .chunks(CHUNK)
        .map(|chunk| {
            let mut kept: Vec<Kept> = chunk
                .iter()
                .filter_map(|p| match grid.classify(p) {
                    PointCode::Kept { cell, slot } => {
                        Some((band_of(cell, inner_bounds), cell, slot, p[3].to_bits()))
                    }
                    _ => None,
                })
                .collect();
            // Band by band, file order within each (a stable sort).
            kept.sort_by_key(|k| k.0);
            kept
        })
        .collect()
}

/// The tally from [`Grid::classify`], point by point.
fn definition_tally(grid: &Grid, points: &[[f32; 4]]) -> Tally {
    let mut tally = Tally::default();
    for p in points {
        match grid.classify(p) {
            PointCode::Kept { slot, .. } => {
                tally.outside_height += usize::from(slot as usize >= grid.slices)
            }
            PointCode::NonFinite => tally.non_finite += 1,
            PointCode::OutsideGrid => tally.outside_grid += 1,
            PointCode::DroppedHeight => tally.outside_height += 1,
        }
    }
    tally
}

/// Every path keeps what the definition keeps, sorted into the same bands, for whole
/// vectors and for every remainder the portable tail takes.
fn check_path(path: Kernels) {
    for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
        let grid = grid(out_of_range);
        let points = hard_cloud(&grid);
        for inner_bounds in INNER_BOUNDS {
            for len in [
                0,
                1,
                3,
                4,
                5,
                15,
                16,
                17,
                31,
                33,
                1000,
                CHUNK - 1,
                CHUNK,
                CHUNK + 17,
                points.len(),
            ] {
                let label = format!("{path:?} {out_of_range:?} {inner_bounds:?} {len} points");
                let (tally, kept) = run(path, &grid, &points[..len], inner_bounds);
                assert_eq!(
                    kept,
                    definition(&grid, &points[..len], inner_bounds),
                    "{label}"
                );
                assert_eq!(tally, definition_tally(&grid, &points[..len]), "{label}");
            }
        }
        let (tally, kept) = run(Kernels::Portable, &grid, &points, &[]);
        assert!(
            kept.iter().map(Vec::len).sum::<usize>() > 1000
                && tally.outside_grid > 1000
                && tally.non_finite > 1000
                && tally.outside_height > 10,
            "{tally:?}"
        );
    }
}

#[test]
fn every_path_here_keeps_what_the_scalar_definition_keeps_in_its_bands() {
    for path in crate::kernels::paths_under_test("voxelizer classification") {
        check_path(path);
    }
}

#[test]
fn a_frame_keeps_each_chunks_points_in_their_bands() {
    let grid = grid(OutOfRange::Channels);
    let points = hard_cloud(&grid);
    let mut kept = KeptPoints {
        isa: Kernels::available()[0],
        ..KeptPoints::default()
    };
    kept.place_bounds(&grid, &points, 3);
    let bounds = kept.bounds().to_vec();
    assert_eq!(bounds.len(), 4, "three bands");
    assert!(
        bounds.windows(2).all(|b| b[0] <= b[1])
            && bounds[0] == 0
            && bounds[3] == grid.cells() as u32,
        "{bounds:?}"
    );
    kept.reserve(points.len()).unwrap();
    let tally = kept.classify(&grid, &points);
    let expected = definition(&grid, &points, &bounds[1..3]);
    assert!(expected.len() > 2, "the cloud spans several chunks");
    for band in 0..3 {
        let ours: Vec<Vec<Kept>> = kept
            .band(band)
            .map(|c| {
                (0..c.cells.len())
                    .map(|i| (band, c.cells[i], c.slots[i], c.reflectances[i].to_bits()))
                    .collect()
            })
            .collect();
        let theirs: Vec<Vec<Kept>> = expected
            .iter()
            .map(|c| c.iter().copied().filter(|k| k.0 == band).collect())
            .collect();
        assert_eq!(ours, theirs, "band {band}");
        assert!(
            theirs.iter().map(Vec::len).sum::<usize>() > 100,
            "band {band} holds points"
        );
    }
    assert_eq!(tally, definition_tally(&grid, &points));
}

/// A whole chunk kept in its last band fills that band's stretch to its very end: the
/// vector paths' whole-vector stores must stop there. The output is longer than the
/// stretches, with a sentinel past them.
#[test]
fn a_full_chunk_in_the_last_band_stays_within_its_stretch() {
    let grid = grid(OutOfRange::Channels);
    let inner_bounds: &[u32] = &[341, 682];
    let points: Vec<[f32; 4]> = (0..CHUNK)
        .map(|i| {
            [
                0.05 + 0.1 * (i % 31) as f32,
                0.95 + 0.1 * (i % 5) as f32,
                -2.45 + 0.1 * (i % 35) as f32,
                (i % 100) as f32 / 100.0,
            ]
        })
        .collect();
    let sentinel = 0xDEAD_BEEF;
    for path in crate::kernels::paths_under_test("voxelizer classification, a full stretch") {
        let len = 3 * CHUNK + 64;
        let (mut cells, mut slots, mut reflectances) = (
            vec![sentinel; len],
            vec![sentinel; len],
            vec![f32::from_bits(sentinel); len],
        );
        let mut counts = vec![0; 3];
        let out = ChunkOut {
            cells: &mut cells,
            slots: &mut slots,
            reflectances: &mut reflectances,
            counts: &mut counts,
            inner_bounds,
        };
        let tally = classify_chunk(path, &grid, &points, out);
        assert_eq!(
            (tally, counts.as_slice()),
            (Tally::default(), &[0, 0, CHUNK][..]),
            "{path:?}"
        );
        assert!(
            cells[3 * CHUNK..]
                .iter()
                .chain(&slots[3 * CHUNK..])
                .all(|&v| v == sentinel),
            "{path:?} wrote past the last stretch"
        );
        assert!(
            reflectances[3 * CHUNK..]
                .iter()
                .all(|v| v.to_bits() == sentinel),
            "{path:?} wrote past the last stretch"
        );
        let ours: Vec<Kept> = (2 * CHUNK..3 * CHUNK)
            .map(|i| (2, cells[i], slots[i], reflectances[i].to_bits()))
            .collect();
        assert_eq!(
            ours,
            definition(&grid, &points, inner_bounds)[0],
            "{path:?}"
        );
    }
}
