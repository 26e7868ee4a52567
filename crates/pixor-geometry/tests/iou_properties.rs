//! IoU properties that need no reference: symmetry, range, identity, separation.

mod common;

use std::f64::consts::PI;

use common::{near_identical_pairs, random_pairs, special_cases, Rng};
use pixor_geometry::{intersection_area, iou, BevBox};

/// Allowed asymmetry and distance from 1 for identical boxes: rounding only.
const ROUNDING_TOLERANCE: f64 = 1e-12;

fn all_pairs() -> Vec<(BevBox, BevBox)> {
    let mut rng = Rng::new(0x5eed_0001);
    let mut pairs: Vec<(BevBox, BevBox)> =
        special_cases().into_iter().map(|c| (c.a, c.b)).collect();
    pairs.extend(random_pairs(&mut rng, 5000));
    pairs.extend(near_identical_pairs(&mut rng, 2000));
    pairs
}

#[test]
fn iou_is_symmetric_and_in_the_unit_interval() {
    for (a, b) in all_pairs() {
        let (ab, ba) = (iou(&a, &b), iou(&b, &a));
        assert!(
            (0.0..=1.0).contains(&ab),
            "iou {ab} out of range for {a:?} {b:?}"
        );
        assert!(
            (ab - ba).abs() <= ROUNDING_TOLERANCE,
            "iou(a,b) {ab} vs iou(b,a) {ba} for {a:?} {b:?}"
        );
        let (i_ab, i_ba) = (intersection_area(&a, &b), intersection_area(&b, &a));
        assert!(
            (i_ab - i_ba).abs() <= ROUNDING_TOLERANCE * a.area().max(b.area()),
            "intersection {i_ab} vs {i_ba}"
        );
        assert!(
            i_ab >= 0.0 && i_ab <= a.area().min(b.area()),
            "intersection {i_ab} outside [0, min area] for {a:?} {b:?}"
        );
    }
}

#[test]
fn a_box_has_iou_one_with_itself() {
    let mut rng = Rng::new(0x5eed_0002);
    for (a, _) in random_pairs(&mut rng, 2000) {
        let v = iou(&a, &a);
        assert!(
            v <= 1.0 && 1.0 - v <= ROUNDING_TOLERANCE,
            "iou {v} for {a:?} with itself"
        );
        // The same region described with the heading reversed.
        let reversed = BevBox {
            yaw: a.yaw + PI,
            ..a
        };
        let r = iou(&a, &reversed);
        assert!(
            r <= 1.0 && 1.0 - r <= ROUNDING_TOLERANCE,
            "iou {r} for {a:?} with its half turn"
        );
    }
}

#[test]
fn boxes_beyond_each_others_reach_have_iou_zero() {
    let mut rng = Rng::new(0x5eed_0003);
    for (a, b) in random_pairs(&mut rng, 2000) {
        let direction = rng.uniform(-PI, PI);
        let gap = a.circumradius() + b.circumradius() + rng.uniform(1e-6, 10.0);
        let far = BevBox {
            x: a.x + gap * direction.cos(),
            y: a.y + gap * direction.sin(),
            ..b
        };
        assert_eq!(iou(&a, &far), 0.0, "{a:?} {far:?}");
        assert_eq!(intersection_area(&a, &far), 0.0, "{a:?} {far:?}");
    }
}

#[test]
fn non_finite_inputs_give_zero_not_nan() {
    let car = BevBox::new(10.0, 2.0, 0.3, 1.7, 4.2);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for field in 0..5 {
            let mut fields = [car.x, car.y, car.yaw, car.w, car.l];
            fields[field] = bad;
            let b = BevBox::new(fields[0], fields[1], fields[2], fields[3], fields[4]);
            assert_eq!(iou(&car, &b), 0.0, "{b:?}");
            assert_eq!(iou(&b, &car), 0.0, "{b:?}");
            assert_eq!(iou(&b, &b), 0.0, "{b:?}");
            assert_eq!(intersection_area(&b, &car), 0.0, "{b:?}");
        }
    }
}
