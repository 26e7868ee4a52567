//! The decoder as ONNX operators: the `cls` and `reg` maps in, the `K` best cells out as
//! `scores` (K) and `boxes` (K, 5: x, y, yaw, w, l in the LiDAR frame), with
//! `K = min(pre_nms_top_k, cells)`.
//!
//! The runtime's decoder (`pixor_runtime::Decoder`) is the definition: cells by
//! descending score, ties by ascending cell index (made explicit, see `best_cells`);
//! regression values de-normalized as `v · std + mean`; the centre the cell's
//! reference point plus `(dx, dy)`; `yaw = atan2(sin, cos)`, built from `Atan` and
//! `Where` (ONNX has no atan2); `w, l = exp`. The graph computes in float32 where the
//! runtime computes in float64: the boxes agree within a few micrometres and
//! microradians for centres within 256 m of the sensor (the centre is rounded to
//! float32 once). No threshold is applied: a consumer keeps the rows whose score is
//! above `score_threshold` (they come first) and whose box is finite (the runtime's
//! decoder drops a box that is not: a NaN in `reg`, an overflowing `exp`), and runs
//! oriented NMS, which ONNX lacks. A NaN score comes out as -inf, last.

use pixor_config::{CellAnchor, DetectorConfig, REG_CHANNELS};
use tract_onnx::pb::tensor_proto::DataType;

use super::nodes::{Attr, StageWriter};

/// The largest `pre_nms_top_k` the stage takes: its ranking holds k × k comparisons.
pub const MAX_TOP_K: usize = 4096;

/// Writes the stage into `w`, reading the maps `cls` and `reg` and producing the tensors
/// `scores` and `boxes`.
///
/// `k` must be at most [`MAX_TOP_K`] (the ranking compares k × k pairs).
pub(crate) fn write(
    w: &mut StageWriter,
    config: &DetectorConfig,
    (cls, reg): (&str, &str),
    (scores, boxes): (&str, &str),
) {
    let (height, width) = config.output_hw();
    let cells = height * width;
    let k = config.pre_nms_top_k.min(cells);

    let flat = w.i64s("cells", &[1], &[cells as i64]);
    let cls = w.op("Reshape", &[cls, &flat], vec![]);
    // A NaN score ranks below every other (as -inf): the runtime's decoder keeps none.
    let nan = w.op("IsNaN", &[&cls], vec![]);
    let lowest = w.f32_scalar("lowest", f32::NEG_INFINITY);
    let ranked = w.op("Where", &[&nan, &lowest, &cls], vec![]);
    let best = best_cells(w, &ranked, k as i64);
    w.op_into(
        "Gather",
        &[&ranked, &best],
        vec![Attr::Int("axis", 0)],
        &[scores],
        "scores",
    );

    let maps = w.i64s("reg_shape", &[2], &[REG_CHANNELS as i64, cells as i64]);
    let reg = w.op("Reshape", &[reg, &maps], vec![]);
    let values = w.gather(&reg, &best, 1);
    let std = w.f32s("target_std", &[REG_CHANNELS as i64, 1], &config.target_std);
    let mean = w.f32s(
        "target_mean",
        &[REG_CHANNELS as i64, 1],
        &config.target_mean,
    );
    let values = w.op("Mul", &[&values, &std], vec![]);
    let values = w.op("Add", &[&values, &mean], vec![]);
    let [cos, sin, dx, dy, log_w, log_l] =
        std::array::from_fn::<_, REG_CHANNELS, _>(|c| c as i64).map(|c| w.pick(&values, c, 0));

    // Each cell's reference point (computed in f64) as a float32 and the float32 of what
    // that leaves out, the offset added to the small part first: the centre is then
    // rounded once, not twice.
    let cell_size = config.resolution.xy as f64 * config.output_stride as f64;
    let offset = match config.cell_anchor {
        CellAnchor::Center => 0.5 * cell_size,
        CellAnchor::Corner => 0.0,
    };
    let width_i = w.i64_scalar("width", width as i64);
    let row = w.op("Div", &[&best, &width_i], vec![]);
    let column = w.op("Mod", &[&best, &width_i], vec![]);
    let mut centre = |axis: &str, min: f32, n: usize, cells: &str, delta: &str| -> String {
        let exact: Vec<f64> = (0..n)
            .map(|i| min as f64 + offset + i as f64 * cell_size)
            .collect();
        let high: Vec<f32> = exact.iter().map(|&v| v as f32).collect();
        let low: Vec<f32> = exact
            .iter()
            .zip(&high)
            .map(|(&v, &h)| (v - h as f64) as f32)
            .collect();
        let high = w.f32s(&format!("reference_{axis}"), &[n as i64], &high);
        let low = w.f32s(&format!("reference_{axis}_rest"), &[n as i64], &low);
        let high = w.gather(&high, cells, 0);
        let low = w.gather(&low, cells, 0);
        let small = w.op("Add", &[&low, delta], vec![]);
        w.op("Add", &[&high, &small], vec![])
    };
    let x = centre("x", config.roi.x[0], width, &column, &dx);
    let y = centre("y", config.roi.y[0], height, &row, &dy);
    let yaw = atan2(w, &sin, &cos);
    let w_ = w.op("Exp", &[&log_w], vec![]);
    let l = w.op("Exp", &[&log_l], vec![]);

    let axis0 = w.i64s("axes", &[1], &[0]);
    let rows: Vec<String> = [x, y, yaw, w_, l]
        .iter()
        .map(|c| w.op("Unsqueeze", &[c, &axis0], vec![]))
        .collect();
    let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
    let stacked = w.op("Concat", &rows, vec![Attr::Int("axis", 0)]);
    w.op_into(
        "Transpose",
        &[&stacked],
        vec![Attr::Ints("perm", vec![1, 0])],
        &[boxes],
        "boxes",
    );
}

/// The `k` best cells of the 1-D `scores`, by descending score, ties by ascending index.
///
/// `TopK` alone does not say which cells tied at the cut it keeps, nor in which order it
/// gives ties (OpenVINO's differ from onnxruntime's). So its entries above the cut are
/// kept, the rest of the k places go to the lowest-indexed cells scoring exactly the cut,
/// and each chosen cell's place is counted from a k × k comparison of (score, index).
/// Every shape stays k, which tract's shape inference needs.
fn best_cells(w: &mut StageWriter, scores: &str, k: i64) -> String {
    let k_1d = w.i64s("k", &[1], &[k]);
    let top = format!("{}top_k_scores", pixor_config::DECODE_PREFIX);
    let top_cells = format!("{}top_k_cells", pixor_config::DECODE_PREFIX);
    w.op_into(
        "TopK",
        &[scores, &k_1d],
        vec![
            Attr::Int("axis", 0),
            Attr::Int("largest", 1),
            Attr::Int("sorted", 1),
        ],
        &[&top, &top_cells],
        "top_k",
    );
    let cut = w.op(
        "ReduceMin",
        &[&top],
        vec![Attr::Ints("axes", vec![0]), Attr::Int("keepdims", 0)],
    );
    let above = w.op("Greater", &[&top, &cut], vec![]);
    let above = w.cast(&above, DataType::Int64);
    let axis0 = w.i64s("axes", &[1], &[0]);
    let above = w.op(
        "ReduceSum",
        &[&above, &axis0],
        vec![Attr::Int("keepdims", 0)],
    );
    let at_cut = w.op("Equal", &[scores, &cut], vec![]);
    let at_cut = w.indices_where(&at_cut);
    let places: Vec<i64> = (0..k).collect();
    let places = w.i64s("places", &[k], &places);
    let nth_at_cut = w.op("Sub", &[&places, &above], vec![]);
    let zero = w.i64_scalar("zero", 0);
    let nth_at_cut = w.op("Max", &[&nth_at_cut, &zero], vec![]);
    let at_cut = w.gather(&at_cut, &nth_at_cut, 0);
    let is_above = w.op("Less", &[&places, &above], vec![]);
    let chosen = w.op("Where", &[&is_above, &top_cells, &at_cut], vec![]);

    // rank(i) = #{j : s_j > s_i, or s_j = s_i and j < i}, over the chosen cells.
    let score = w.gather(scores, &chosen, 0);
    let axis1 = w.i64s("axes", &[1], &[1]);
    let [score_row, index_row] = [&score, &chosen].map(|t| w.op("Unsqueeze", &[t, &axis0], vec![]));
    let [score_col, index_col] = [&score, &chosen].map(|t| w.op("Unsqueeze", &[t, &axis1], vec![]));
    let higher = w.op("Greater", &[&score_row, &score_col], vec![]);
    let tied = w.op("Equal", &[&score_row, &score_col], vec![]);
    let earlier = w.op("Less", &[&index_row, &index_col], vec![]);
    let tied_earlier = w.op("And", &[&tied, &earlier], vec![]);
    let before = w.op("Or", &[&higher, &tied_earlier], vec![]);
    let before = w.cast(&before, DataType::Int64);
    let rank = w.op(
        "ReduceSum",
        &[&before, &axis1],
        vec![Attr::Int("keepdims", 1)],
    );
    let k_shape = w.op("Shape", &[&chosen], vec![]);
    let slots = w.filled(&k_shape, DataType::Int64, 0.0);
    w.scatter_with(&slots, &rank, &chosen, "none")
}

/// `atan2(y, x)` in `(-π, π]`: `atan(y / x)`, shifted by ±π where `x < 0`; ±π/2 by the
/// sign of y where x is zero (of either sign), and 0 at the origin. Where the runtime's
/// float64 atan2 reads the sign of a zero (±π at `(±0, x < 0)`, π at `(0, -0)`), the
/// heading differs by 2π (the same angle) or is undefined (the origin); runtimes also
/// fold `x · 1 + 0` to `x`, which keeps a -0 the runtime's arithmetic would not.
fn atan2(w: &mut StageWriter, y: &str, x: &str) -> String {
    let ratio = w.op("Div", &[y, x], vec![]);
    let angle = w.op("Atan", &[&ratio], vec![]);
    let pi = w.f32_scalar("pi", std::f32::consts::PI);
    let zero = w.f32_scalar("zero", 0.0);
    let up = w.op("Add", &[&angle, &pi], vec![]);
    let down = w.op("Sub", &[&angle, &pi], vec![]);
    let upper = w.op("GreaterOrEqual", &[y, &zero], vec![]);
    let shifted = w.op("Where", &[&upper, &up, &down], vec![]);
    let left = w.op("Less", &[x, &zero], vec![]);
    let angle = w.op("Where", &[&left, &shifted, &angle], vec![]);
    let half_pi = w.f32_scalar("half_pi", std::f32::consts::FRAC_PI_2);
    let minus_half_pi = w.f32_scalar("minus_half_pi", -std::f32::consts::FRAC_PI_2);
    let above = w.op("Greater", &[y, &zero], vec![]);
    let below = w.op("Less", &[y, &zero], vec![]);
    let on_axis = w.op("Where", &[&below, &minus_half_pi, &zero], vec![]);
    let on_axis = w.op("Where", &[&above, &half_pi, &on_axis], vec![]);
    let x0 = w.op("Equal", &[x, &zero], vec![]);
    w.op("Where", &[&x0, &on_axis, &angle], vec![])
}
