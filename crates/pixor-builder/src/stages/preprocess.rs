//! The voxelizer as ONNX operators: `(N, 4)` points in, the network's BEV tensor out,
//! bit for bit the runtime's voxelizer (`pixor_runtime::Voxelizer`, the contract in
//! its docs and in `tools/voxelize_reference.py`).
//!
//! How each rule of the contract is written, and why so:
//!
//! * Points with a non-finite value are dropped first (`IsNaN`, `IsInf`), so no NaN ever
//!   reaches an index cast.
//! * The cell index `floor((v - min) / res)` is found without trusting any runtime's
//!   division: an estimate `floor((v - min) · (1 / res))`, clamped to `[-1, n]`, is off
//!   by at most one near a boundary, and is corrected by comparing `v` itself with the
//!   first value of its cell and of the next ([`pixor_config::cell_boundaries`]).
//!   Comparisons are exact everywhere; OpenVINO, for one, turns a division by a constant
//!   into a multiplication by its reciprocal, which moves points across cell lines.
//! * Occupancy is a `ScatterND` (reduction `add`) of ones, clamped to 1; counts and the
//!   reflectance sums are `ScatterND` adds too, in float64, the sums in file order where
//!   the runtime accumulates a repeated index in update order (onnxruntime and tract
//!   do; where a column's float64 sum is exact, as it is for real sweeps, the order
//!   does not matter), the
//!   mean a float64 division cast to float32, as the contract says, computed so that a
//!   runtime's inexact division changes nothing ([`super::quotient`]).

use pixor_config::{cell_boundaries, DetectorConfig, OutOfRange};
use tract_onnx::pb::tensor_proto::DataType;

use super::nodes::{Attr, StageWriter};

/// One axis of the grid: the points' column, the ROI's start, the cell size and count.
#[derive(Clone, Copy)]
struct Axis {
    column: i64,
    min: f32,
    res: f32,
    cells: usize,
}

/// Writes the stage into `w`, reading `points` and producing the tensor `bev` (the
/// network's input), named by the node `bev_node`.
pub(crate) fn write(
    w: &mut StageWriter,
    config: &DetectorConfig,
    points: &str,
    bev: &str,
    bev_node: &str,
) {
    let (nx, ny) = config.grid_xy();
    let nz = config.height_slices();
    let channels = config.channels.len();
    let cells = (nx * ny) as i64;
    let drop_out_of_height = config
        .layout()
        .map(|l| l.out_of_range == OutOfRange::Drop)
        .unwrap_or(false);
    let axes = [
        Axis {
            column: 0,
            min: config.roi.x[0],
            res: config.resolution.xy,
            cells: nx,
        },
        Axis {
            column: 1,
            min: config.roi.y[0],
            res: config.resolution.xy,
            cells: ny,
        },
        Axis {
            column: 2,
            min: config.roi.z[0],
            res: config.resolution.z,
            cells: nz,
        },
    ];

    // Finite points only, in file order.
    let nan = w.op("IsNaN", &[points], vec![]);
    let inf = w.op("IsInf", &[points], vec![]);
    let bad = w.op("Or", &[&nan, &inf], vec![]);
    let bad = w.cast(&bad, DataType::Float);
    let any_bad = w.op(
        "ReduceMax",
        &[&bad],
        vec![Attr::Ints("axes", vec![1]), Attr::Int("keepdims", 0)],
    );
    let zero = w.f32_scalar("zero", 0.0);
    let finite = w.op("Equal", &[&any_bad, &zero], vec![]);
    let finite = w.indices_where(&finite);
    let points = w.gather(points, &finite, 0);

    // The estimate, clamped so that its lookups stay inside the boundary tables.
    let starts = w.i64s("starts", &[1], &[0]);
    let ends = w.i64s("ends", &[1], &[3]);
    let along = w.i64s("axes", &[1], &[1]);
    let xyz = w.op("Slice", &[&points, &starts, &ends, &along], vec![]);
    let mins = w.f32s("mins", &[3], &axes.map(|a| a.min));
    let inverse = w.f32s("inverse_res", &[3], &axes.map(|a| 1.0 / a.res));
    let shifted = w.op("Sub", &[&xyz, &mins], vec![]);
    let scaled = w.op("Mul", &[&shifted, &inverse], vec![]);
    let estimate = w.op("Floor", &[&scaled], vec![]);
    let below_all = w.f32s("lowest", &[3], &[-1.0; 3]);
    let above_all = w.f32s("highest", &[3], &axes.map(|a| a.cells as f32));
    let estimate = w.op("Max", &[&estimate, &below_all], vec![]);
    let estimate = w.op("Min", &[&estimate, &above_all], vec![]);
    let one_f = w.f32_scalar("one", 1.0);
    let slot = w.op("Add", &[&estimate, &one_f], vec![]);
    let slot = w.cast(&slot, DataType::Int64);

    // Per axis, the exact index in [-1, n]: -1 below the grid, n at or beyond its end.
    let one = w.i64_scalar("one", 1);
    let index = axes.map(|a| {
        let bounds = cell_boundaries(a.min, a.res, a.cells);
        // Table row j = estimate + 1: the first value of cell `estimate` and of the next.
        let starts: Vec<f32> = std::iter::once(f32::NEG_INFINITY)
            .chain(bounds.iter().copied())
            .collect();
        let nexts: Vec<f32> = bounds
            .iter()
            .copied()
            .chain(std::iter::once(f32::INFINITY))
            .collect();
        let starts = w.f32s("cell_starts", &[starts.len() as i64], &starts);
        let nexts = w.f32s("next_cell_starts", &[nexts.len() as i64], &nexts);
        let j = w.pick(&slot, a.column, 1);
        let v = w.pick(&xyz, a.column, 1);
        let start = w.gather(&starts, &j, 0);
        let next = w.gather(&nexts, &j, 0);
        let before = w.op("Less", &[&v, &start], vec![]);
        let before = w.cast(&before, DataType::Int64);
        let beyond = w.op("GreaterOrEqual", &[&v, &next], vec![]);
        let beyond = w.cast(&beyond, DataType::Int64);
        let k = w.op("Add", &[&j, &beyond], vec![]);
        let k = w.op("Sub", &[&k, &before], vec![]);
        w.op("Sub", &[&k, &one], vec![])
    });

    // Which points count: in the x-y grid, and in the height range for the Drop layout.
    let zero_i = w.i64_scalar("zero", 0);
    let mut kept: Option<String> = None;
    for (a, k) in axes.iter().zip(&index) {
        if a.column == 2 && !drop_out_of_height {
            continue;
        }
        let n = w.i64_scalar("cells", a.cells as i64);
        let from = w.op("GreaterOrEqual", &[k, &zero_i], vec![]);
        let to = w.op("Less", &[k, &n], vec![]);
        let inside = w.op("And", &[&from, &to], vec![]);
        kept = Some(match kept {
            Some(prev) => w.op("And", &[&prev, &inside], vec![]),
            None => inside,
        });
    }
    let kept = w.indices_where(&kept.expect("x and y are always checked"));

    // Each kept point's column and height slot (slices, then below, then above).
    let [ix, iy, iz] = &index;
    let width = w.i64_scalar("width", nx as i64);
    let row = w.op("Mul", &[iy, &width], vec![]);
    let column = w.op("Add", &[&row, ix], vec![]);
    let column = w.gather(&column, &kept, 0);
    let slices = w.i64_scalar("slices", nz as i64);
    let above = w.i64_scalar("above_slot", nz as i64 + 1);
    let is_below = w.op("Less", &[iz, &zero_i], vec![]);
    let is_above = w.op("GreaterOrEqual", &[iz, &slices], vec![]);
    let height = w.op("Where", &[&is_above, &above, iz], vec![]);
    let height = w.op("Where", &[&is_below, &slices, &height], vec![]);
    let height = w.gather(&height, &kept, 0);

    // Occupancy: ones scattered into the planes before the reflectance channel.
    let cells_i = w.i64_scalar("plane", cells);
    let plane = w.op("Mul", &[&height, &cells_i], vec![]);
    let element = w.op("Add", &[&plane, &column], vec![]);
    let element = w.op("Unsqueeze", &[&element, &along], vec![]);
    let kept_shape = w.op("Shape", &[&kept], vec![]);
    let ones = w.filled(&kept_shape, DataType::Float, 1.0);
    let occupancy_len = w.i64s("occupancy_len", &[1], &[(channels as i64 - 1) * cells]);
    let occupancy = w.filled(&occupancy_len, DataType::Float, 0.0);
    let occupancy = w.scatter_add(&occupancy, &element, &ones);
    let occupancy = w.op("Min", &[&occupancy, &one_f], vec![]);

    // The mean reflectance: float64 sums over float64 counts.
    let reflectance = w.pick(&points, 3, 1);
    let reflectance = w.gather(&reflectance, &kept, 0);
    let reflectance = w.cast(&reflectance, DataType::Double);
    let column = w.op("Unsqueeze", &[&column, &along], vec![]);
    let plane_len = w.i64s("plane_len", &[1], &[cells]);
    let ones_f64 = w.filled(&kept_shape, DataType::Double, 1.0);
    let counts = w.filled(&plane_len, DataType::Double, 0.0);
    let counts = w.scatter_add(&counts, &column, &ones_f64);
    let sums = w.filled(&plane_len, DataType::Double, 0.0);
    let sums = w.scatter_add(&sums, &column, &reflectance);
    let one_f64 = w.f64s("one", &[], &[1.0]);
    let counts = w.op("Max", &[&counts, &one_f64], vec![]);
    let mean = super::quotient::exact_quotient(w, &sums, &counts);

    let flat = w.op("Concat", &[&occupancy, &mean], vec![Attr::Int("axis", 0)]);
    let shape: Vec<i64> = config.input_shape.iter().map(|&d| d as i64).collect();
    let shape = w.i64s("bev_shape", &[4], &shape);
    w.op_into("Reshape", &[&flat, &shape], vec![], &[bev], bev_node);
}
