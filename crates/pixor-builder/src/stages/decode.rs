//! The decoder as ONNX operators: the `cls` and `reg` maps in, the `K` best cells out as
//! `scores` (K) and `boxes` (K, 5: x, y, yaw, w, l in the LiDAR frame), with
//! `K = min(pre_nms_top_k, cells)`.
//!
//! The runtime's decoder (`pixor_runtime::Decoder`) is the definition: cells by
//! descending score, ties by ascending cell index (made explicit: [`best_cells`]);
//! regression values de-normalized as `v · std + mean`; the centre the cell's
//! reference point plus `(dx, dy)`; `yaw = atan2(sin, cos)`, built from `Atan` and
//! `Where` (ONNX has no atan2); `w, l = exp`. The graph computes in float32 where the
//! runtime computes in float64: the boxes agree within a few micrometres and
//! microradians. No threshold is applied: a consumer keeps the rows whose score is
//! above `score_threshold` (they come first) and runs oriented NMS, which ONNX lacks.

use pixor_config::{CellAnchor, DetectorConfig, REG_CHANNELS};
use tract_onnx::pb::tensor_proto::DataType;

use super::nodes::{Attr, StageWriter};

/// Writes the stage into `w`, reading the maps `cls` and `reg` and producing the tensors
/// `scores` and `boxes`.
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
    let best = best_cells(w, &cls, k as i64);
    w.op_into(
        "Gather",
        &[&cls, &best],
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

    // Each cell's reference point, from tables computed in f64 and rounded once.
    let cell_size = config.resolution.xy as f64 * config.output_stride as f64;
    let offset = match config.cell_anchor {
        CellAnchor::Center => 0.5 * cell_size,
        CellAnchor::Corner => 0.0,
    };
    let reference = |min: f32, n: usize| -> Vec<f32> {
        (0..n)
            .map(|i| (min as f64 + offset + i as f64 * cell_size) as f32)
            .collect()
    };
    let ref_x = w.f32s(
        "reference_x",
        &[width as i64],
        &reference(config.roi.x[0], width),
    );
    let ref_y = w.f32s(
        "reference_y",
        &[height as i64],
        &reference(config.roi.y[0], height),
    );
    let width = w.i64_scalar("width", width as i64);
    let row = w.op("Div", &[&best, &width], vec![]);
    let column = w.op("Mod", &[&best, &width], vec![]);
    let ref_x = w.gather(&ref_x, &column, 0);
    let ref_y = w.gather(&ref_y, &row, 0);
    let x = w.op("Add", &[&ref_x, &dx], vec![]);
    let y = w.op("Add", &[&ref_y, &dy], vec![]);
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

/// `atan2(y, x)` in `(-π, π]`: `atan(y / x)`, shifted by ±π where `x < 0`; 0 at the origin.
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
    let x0 = w.op("Equal", &[x, &zero], vec![]);
    let y0 = w.op("Equal", &[y, &zero], vec![]);
    let origin = w.op("And", &[&x0, &y0], vec![]);
    w.op("Where", &[&origin, &zero, &angle], vec![])
}
