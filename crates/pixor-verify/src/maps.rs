//! The network stage: one output map against the reference runtime's, within tolerance.

use serde::Serialize;

/// |ours − reference| ≤ ATOL + RTOL × max|reference| element-wise: the same rule as the
/// golden bundle and `tools/onnx_check.py`. f32 convolutions summed in another order
/// differ by a few ulps of the map's scale per layer; 1e-4 of the scale leaves room
/// for the ~40 layers of the paper network and is still far below anything that
/// moves a box (a reg error of 1e-4 σ is well under a millimetre).
pub const RTOL: f32 = 1e-4;
/// The absolute part of the tolerance, so that a map of zeros still allows rounding.
pub const ATOL: f32 = 1e-5;

/// One map's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapReport {
    /// The map's name as given (`cls`, `reg`).
    pub name: String,
    /// max |reference| over its finite values.
    pub scale: f32,
    /// max |ours − reference| over the elements finite on both sides.
    pub max_abs_diff: f32,
    /// max_abs_diff / scale (0 when the scale is 0).
    pub max_rel_diff: f32,
    /// Flat index of the worst element.
    pub worst_index: usize,
    /// Elements where either side is NaN or infinite while the other is not the same.
    pub non_finite_mismatches: usize,
    /// The bound applied to `max_abs_diff`: [`ATOL`] + [`RTOL`] × `scale`.
    pub tolerance: f32,
    /// Set when the maps' lengths differ; nothing else is compared then.
    pub shape_error: Option<String>,
    /// The verdict: lengths agree, no non-finite mismatch, `max_abs_diff` ≤ `tolerance`.
    pub ok: bool,
}

/// Compares `ours` with `reference` element-wise under the rule of [`RTOL`], the scale
/// taken over the reference's finite values; non-finite values must match bit for bit.
///
/// Never fails: a length mismatch gives a report with `shape_error` set and `ok` false.
/// Two passes over the maps.
pub fn compare_map(name: &str, ours: &[f32], reference: &[f32]) -> MapReport {
    let mut report = MapReport {
        name: name.to_string(),
        scale: 0.0,
        max_abs_diff: 0.0,
        max_rel_diff: 0.0,
        worst_index: 0,
        non_finite_mismatches: 0,
        tolerance: ATOL,
        shape_error: None,
        ok: false,
    };
    if ours.len() != reference.len() {
        report.shape_error = Some(format!(
            "{name}: ours has {} elements, the reference {}",
            ours.len(),
            reference.len()
        ));
        return report;
    }
    report.scale = reference
        .iter()
        .filter(|v| v.is_finite())
        .map(|v| v.abs())
        .fold(0.0, f32::max);
    report.tolerance = ATOL + RTOL * report.scale;
    for (i, (a, b)) in ours.iter().zip(reference).enumerate() {
        if !(a.is_finite() && b.is_finite()) {
            if a.to_bits() != b.to_bits() {
                report.non_finite_mismatches += 1;
            }
            continue;
        }
        let d = (a - b).abs();
        if d > report.max_abs_diff {
            report.max_abs_diff = d;
            report.worst_index = i;
        }
    }
    report.max_rel_diff = if report.scale > 0.0 {
        report.max_abs_diff / report.scale
    } else {
        0.0
    };
    report.ok = report.non_finite_mismatches == 0 && report.max_abs_diff <= report.tolerance;
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerance_scales_with_the_reference() {
        let reference = [100.0f32, -50.0, 0.0];
        // 100 × 1e-4 + 1e-5 = 0.01001: 0.01 passes, 0.011 does not.
        assert!(compare_map("reg", &[100.01, -50.0, 0.0], &reference).ok);
        let r = compare_map("reg", &[100.0, -50.0, 0.011], &reference);
        assert!(!r.ok);
        assert_eq!(r.worst_index, 2);
        assert!((r.max_rel_diff - 0.011 / 100.0).abs() < 1e-7);
    }

    #[test]
    fn nan_on_one_side_fails() {
        let r = compare_map("cls", &[f32::NAN, 0.5], &[0.5, 0.5]);
        assert_eq!(r.non_finite_mismatches, 1);
        assert!(!r.ok);
    }

    #[test]
    fn a_length_mismatch_fails() {
        assert!(!compare_map("cls", &[0.0], &[0.0, 0.0]).ok);
    }

    #[test]
    fn identical_maps_pass_with_zero_difference() {
        let r = compare_map("cls", &[0.25, 0.75], &[0.25, 0.75]);
        assert!(r.ok);
        assert_eq!(r.max_abs_diff, 0.0);
    }
}
