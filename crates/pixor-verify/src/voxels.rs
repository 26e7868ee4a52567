//! The voxel stage: two NCHW input tensors compared bit for bit (or, for a runtime
//! without float64, the last channel, the mean reflectance, within some units in the
//! last place).

use serde::Serialize;

/// At most this many differing cells are listed in a report.
pub const LISTED_CELLS: usize = 10;

/// One cell where the tensors differ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellDifference {
    /// Channel (C index).
    pub channel: usize,
    /// Row (H index).
    pub row: usize,
    /// Column (W index).
    pub col: usize,
    /// Our value.
    pub ours: f32,
    /// The reference's value.
    pub reference: f32,
}

/// The voxel stage's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VoxelReport {
    /// Cells compared (C × H × W); 0 when the shapes disagree.
    pub cells: usize,
    /// Cells whose bits differ beyond what is allowed, all of them counted.
    pub differing: usize,
    /// Cells of the last channel whose bits differ within the allowance (0 when none
    /// is given).
    pub tolerated: usize,
    /// The first [`LISTED_CELLS`] differing cells in memory order.
    pub first_differences: Vec<CellDifference>,
    /// Set when the tensors cannot be compared at all.
    pub shape_error: Option<String>,
    /// The verdict: shapes agree and no cell differs.
    pub ok: bool,
}

/// Compares `ours` with `reference`, both laid out as `shape` = (1, C, H, W).
/// Bit equality, so −0.0 ≠ 0.0 and NaN = NaN of the same payload.
///
/// Never fails: slices whose lengths do not match `shape` give a report with
/// `shape_error` set and `ok` false. One pass over the cells.
pub fn compare_voxels(ours: &[f32], reference: &[f32], shape: [usize; 4]) -> VoxelReport {
    compare_voxels_allowing(ours, reference, shape, 0)
}

/// Units in the last place between two finite f32 values of the same sign or zero.
fn ulps_apart(a: f32, b: f32) -> u64 {
    let key = |v: f32| {
        let bits = v.to_bits() as i32 as i64;
        if bits < 0 {
            -(bits & 0x7fff_ffff)
        } else {
            bits
        }
    };
    key(a).abs_diff(key(b))
}

/// As [`compare_voxels`], except that values of the last channel (the mean reflectance)
/// may differ by up to `last_channel_ulps` units in the last place: what a runtime that
/// computes the contract's float64 sums in float32 gets. Such cells are counted in
/// `tolerated`, not `differing`.
pub fn compare_voxels_allowing(
    ours: &[f32],
    reference: &[f32],
    shape: [usize; 4],
    last_channel_ulps: u32,
) -> VoxelReport {
    let cells = shape.iter().product::<usize>();
    if ours.len() != cells || reference.len() != cells {
        return VoxelReport {
            cells: 0,
            differing: 0,
            tolerated: 0,
            first_differences: Vec::new(),
            shape_error: Some(format!(
                "shape {shape:?} has {cells} cells, ours has {}, the reference {}",
                ours.len(),
                reference.len()
            )),
            ok: false,
        };
    }
    let (h, w) = (shape[2], shape[3]);
    let last_channel = (shape[1].saturating_sub(1)) * h * w;
    let (mut differing, mut tolerated) = (0, 0);
    let mut first_differences = Vec::new();
    for (i, (a, b)) in ours.iter().zip(reference).enumerate() {
        if a.to_bits() != b.to_bits() {
            let allowed = last_channel_ulps > 0
                && i >= last_channel
                && a.is_finite()
                && b.is_finite()
                && ulps_apart(*a, *b) <= last_channel_ulps as u64;
            if allowed {
                tolerated += 1;
                continue;
            }
            differing += 1;
            if first_differences.len() < LISTED_CELLS {
                first_differences.push(CellDifference {
                    channel: i / (h * w),
                    row: i / w % h,
                    col: i % w,
                    ours: *a,
                    reference: *b,
                });
            }
        }
    }
    VoxelReport {
        cells,
        differing,
        tolerated,
        first_differences,
        shape_error: None,
        ok: differing == 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_tensors_pass_and_a_flipped_cell_is_located() {
        let shape = [1, 2, 3, 4];
        let a = vec![0.0f32; 24];
        assert!(compare_voxels(&a, &a, shape).ok);
        let mut b = a.clone();
        b[12 + 2 * 4 + 3] = 1.0; // channel 1, row 2, column 3 of 3 × 4
        let r = compare_voxels(&a, &b, shape);
        assert!(!r.ok);
        assert_eq!(r.differing, 1);
        assert_eq!(
            r.first_differences,
            vec![CellDifference {
                channel: 1,
                row: 2,
                col: 3,
                ours: 0.0,
                reference: 1.0
            }]
        );
    }

    #[test]
    fn an_allowance_covers_the_last_channel_only() {
        let shape = [1, 2, 1, 2];
        let a = [1.0f32, 1.0, 0.5, 0.5];
        let mut b = a;
        b[2] = f32::from_bits(0.5f32.to_bits() + 3);
        assert!(!compare_voxels(&a, &b, shape).ok);
        let r = compare_voxels_allowing(&a, &b, shape, 3);
        assert!(r.ok && r.tolerated == 1 && r.differing == 0, "{r:?}");
        assert!(!compare_voxels_allowing(&a, &b, shape, 2).ok);
        b[0] = f32::from_bits(1.0f32.to_bits() + 1);
        let r = compare_voxels_allowing(&a, &b, shape, 3);
        assert_eq!((r.differing, r.first_differences[0].channel), (1, 0));
    }

    #[test]
    fn negative_zero_is_a_difference() {
        let r = compare_voxels(&[0.0], &[-0.0], [1, 1, 1, 1]);
        assert_eq!(r.differing, 1);
    }

    #[test]
    fn lists_at_most_ten_but_counts_all() {
        let r = compare_voxels(&[1.0; 30], &[0.0; 30], [1, 1, 5, 6]);
        assert_eq!((r.differing, r.first_differences.len()), (30, LISTED_CELLS));
    }

    #[test]
    fn a_length_mismatch_is_reported_not_panicked() {
        let r = compare_voxels(&[0.0; 3], &[0.0; 4], [1, 1, 2, 2]);
        assert!(!r.ok);
        assert!(r.shape_error.unwrap().contains("ours has 3"));
    }
}
