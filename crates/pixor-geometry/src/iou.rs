//! Exact intersection and intersection-over-union of two oriented boxes, in f64.
//!
//! A pair is first rejected cheaply by bounding circles; otherwise one box's corners
//! are moved into the other's frame (relative to its centre) and clipped by it. The
//! pair is put in a fixed order first, so `iou(a, b)` and `iou(b, a)` are the same
//! bits.

use std::cmp::Ordering;

use crate::clip::ClipScratch;
use crate::BevBox;

/// A box with everything the overlap test needs, computed once (NMS reuses it).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PreparedBox {
    source: BevBox,
    cos: f64,
    sin: f64,
    half_l: f64,
    half_w: f64,
    corner_offsets: [[f64; 2]; 4],
    area: f64,
    radius: f64,
    valid: bool,
}

impl PreparedBox {
    pub(crate) fn new(source: &BevBox) -> Self {
        let (sin, cos) = source.yaw.sin_cos();
        PreparedBox {
            source: *source,
            cos,
            sin,
            half_l: 0.5 * source.l,
            half_w: 0.5 * source.w,
            corner_offsets: source.corner_offsets_at(sin, cos),
            area: source.area(),
            radius: source.circumradius(),
            valid: source.is_valid(),
        }
    }
}

/// Area of `a ∩ b` in square metres: 0.0 when either box is invalid (a non-finite
/// field or a negative size, see [`BevBox::is_valid`]), otherwise within
/// `[0, min(area a, area b)]`. Symmetric to the bit.
///
/// Costs a bounding-circle test, and for pairs within reach one clip of a quadrilateral
/// by four edges; nothing is allocated.
pub fn intersection_area(a: &BevBox, b: &BevBox) -> f64 {
    prepared_intersection(
        &PreparedBox::new(a),
        &PreparedBox::new(b),
        &mut ClipScratch::new(),
    )
}

/// Intersection over union of the two boxes' areas, always in `[0, 1]`, never NaN.
///
/// 0.0 when either box is invalid (see [`BevBox::is_valid`]), when the union has no
/// area (two degenerate boxes) or when the arithmetic overflows. Identical boxes give
/// 1.0 to within rounding (1e-12), never more. Symmetric to the bit. Costs what
/// [`intersection_area`] costs.
pub fn iou(a: &BevBox, b: &BevBox) -> f64 {
    prepared_iou(
        &PreparedBox::new(a),
        &PreparedBox::new(b),
        &mut ClipScratch::new(),
    )
}

pub(crate) fn prepared_iou(a: &PreparedBox, b: &PreparedBox, scratch: &mut ClipScratch) -> f64 {
    let inter = prepared_intersection(a, b, scratch);
    if inter == 0.0 {
        return 0.0;
    }
    let union = a.area + b.area - inter;
    let ratio = inter / union;
    // Comparisons with NaN are false, so an overflowed union (inf - inf) lands on 0.
    if union > 0.0 && ratio >= 0.0 {
        ratio.min(1.0)
    } else {
        0.0
    }
}

pub(crate) fn prepared_intersection(
    a: &PreparedBox,
    b: &PreparedBox,
    scratch: &mut ClipScratch,
) -> f64 {
    if !a.valid || !b.valid {
        return 0.0;
    }
    let (dx, dy) = (b.source.x - a.source.x, b.source.y - a.source.y);
    let reach = a.radius + b.radius;
    if dx * dx + dy * dy > reach * reach {
        return 0.0;
    }
    let (clipper, subject, dx, dy) = if canonical_order(&a.source, &b.source) == Ordering::Greater {
        (b, a, -dx, -dy)
    } else {
        (a, b, dx, dy)
    };
    // Subject corners relative to the clipper's centre, rotated into its frame
    // (rotation keeps them counter-clockwise).
    let quad = subject.corner_offsets.map(|[ox, oy]| {
        let (px, py) = (dx + ox, dy + oy);
        [
            px * clipper.cos + py * clipper.sin,
            py * clipper.cos - px * clipper.sin,
        ]
    });
    let area = scratch.clipped_area(&quad, clipper.half_l, clipper.half_w);
    if area >= 0.0 {
        area.min(a.area.min(b.area))
    } else {
        0.0 // NaN from overflowing coordinates
    }
}

/// A total order on boxes (lexicographic over the fields, by `f64::total_cmp`), used
/// only to decide which box of a pair clips the other.
fn canonical_order(a: &BevBox, b: &BevBox) -> Ordering {
    a.x.total_cmp(&b.x)
        .then(a.y.total_cmp(&b.y))
        .then(a.yaw.total_cmp(&b.yaw))
        .then(a.w.total_cmp(&b.w))
        .then(a.l.total_cmp(&b.l))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// Rounding allowance for results that are exact in real arithmetic.
    const ROUNDING: f64 = 1e-12;

    #[test]
    fn identical_boxes_give_one() {
        for yaw in [0.0, 0.3, FRAC_PI_2, PI, -2.9, 1e-9] {
            let b = BevBox::new(35.2, -12.7, yaw, 1.63, 3.88);
            let v = iou(&b, &b);
            assert!(
                v <= 1.0 && (v - 1.0).abs() <= ROUNDING,
                "yaw {yaw}: iou {v}"
            );
        }
    }

    #[test]
    fn quarter_turn_with_swapped_sizes_is_the_same_box() {
        let a = BevBox::new(1.0, 2.0, 0.4, 1.7, 4.1);
        let b = BevBox::new(1.0, 2.0, 0.4 + FRAC_PI_2, 4.1, 1.7);
        assert!((iou(&a, &b) - 1.0).abs() <= ROUNDING);
    }

    #[test]
    fn containment_gives_the_area_ratio() {
        let outer = BevBox::new(0.0, 0.0, 0.5, 2.0, 4.0);
        let inner = BevBox::new(0.1, 0.1, 0.5, 1.0, 2.0);
        assert!((iou(&outer, &inner) - 0.25).abs() <= ROUNDING);
        assert!((intersection_area(&outer, &inner) - 2.0).abs() <= ROUNDING);
    }

    #[test]
    fn degenerate_and_invalid_boxes_overlap_nothing() {
        let line = BevBox::new(0.0, 0.0, 0.0, 0.0, 4.0);
        let real = BevBox::new(0.0, 0.0, 0.0, 2.0, 4.0);
        assert_eq!(iou(&line, &line), 0.0);
        assert_eq!(iou(&line, &real), 0.0);
        let point = BevBox::new(0.0, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(iou(&point, &point), 0.0);
        for bad in [
            BevBox::new(f64::NAN, 0.0, 0.0, 2.0, 4.0),
            BevBox::new(0.0, f64::INFINITY, 0.0, 2.0, 4.0),
            BevBox::new(0.0, 0.0, f64::NAN, 2.0, 4.0),
            BevBox::new(0.0, 0.0, 0.0, f64::INFINITY, 4.0),
            BevBox::new(0.0, 0.0, 0.0, -2.0, 4.0),
        ] {
            assert_eq!(iou(&bad, &real), 0.0, "{bad:?}");
            assert_eq!(iou(&bad, &bad), 0.0, "{bad:?}");
            assert_eq!(intersection_area(&bad, &real), 0.0, "{bad:?}");
        }
    }

    #[test]
    fn overflowing_sizes_give_a_number_in_range() {
        let huge = BevBox::new(0.0, 0.0, 0.0, 1e200, 1e200);
        let v = iou(&huge, &huge);
        assert!((0.0..=1.0).contains(&v), "{v}");
    }
}
