//! The paper's metric on scenes whose AP follows by hand.

use super::*;
use crate::{evaluate_paper, RangeResult, Roi};

fn results(frames: &[Frame]) -> Vec<RangeResult> {
    evaluate_paper(frames, &Roi::PAPER).unwrap()
}

/// AP of the 0-30 m bin at `iou`.
fn near_ap(frames: &[Frame], iou: f64) -> Option<f64> {
    results(frames)[0].ap_at(iou)
}

#[test]
fn perfect_predictions_give_one_in_every_bin_and_threshold() {
    let gts = vec![
        car(10.0, 2.0),
        car(20.0, -5.0),
        car(40.0, 3.0),
        car(60.0, -8.0),
    ];
    let predictions = gts
        .iter()
        .enumerate()
        .map(|(i, g)| on(g, 0.9 - 0.1 * i as f64))
        .collect();
    for range in results(&[frame(gts, predictions)]) {
        assert_close(range.ap_at(0.7).unwrap(), 1.0, range.bin.name);
        assert_close(range.ap_avg().unwrap(), 1.0, range.bin.name);
    }
}

#[test]
fn every_second_car_found_gives_that_recall() {
    let gts: Vec<Label> = (0..6).map(|i| car(8.0 + 3.0 * i as f64, 0.0)).collect();
    let predictions = gts.iter().step_by(2).map(|g| on(g, 0.8)).collect();
    assert_close(
        near_ap(&[frame(gts, predictions)], 0.7).unwrap(),
        0.5,
        "3 of 6 found",
    );
}

#[test]
fn no_predictions_give_zero_and_no_ground_truth_no_ap() {
    let ranges = results(&[frame(vec![car(10.0, 0.0)], vec![])]);
    assert_eq!(ranges[0].ap_at(0.7), Some(0.0));
    assert_eq!(ranges[0].ap_avg(), Some(0.0));
    assert_eq!(ranges[1].ground_truth, 0);
    assert_eq!(ranges[1].ap_at(0.7), None, "30-50 m has no ground truth");
}

#[test]
fn false_positive_ranked_first() {
    // 2 cars; FP 0.9, TP 0.8, TP 0.7: points (r .5, p .5), (r 1, p 2/3); envelope 2/3.
    let gts = vec![car(10.0, 0.0), car(20.0, 0.0)];
    let predictions = vec![
        detection(&lidar_box(15.0, 5.0, 0.0), 0.9),
        on(&gts[0], 0.8),
        on(&gts[1], 0.7),
    ];
    assert_close(
        near_ap(&[frame(gts, predictions)], 0.7).unwrap(),
        2.0 / 3.0,
        "FP first",
    );
}

#[test]
fn duplicate_detection_is_a_false_positive() {
    // Car A 0.9, A again 0.8, car B 0.7: (r .5, p 1), (r .5, p .5), (r 1, p 2/3)
    // -> AP = .5 * 1 + .5 * 2/3.
    let gts = vec![car(10.0, 0.0), car(20.0, 0.0)];
    let predictions = vec![on(&gts[0], 0.9), on(&gts[0], 0.8), on(&gts[1], 0.7)];
    assert_close(
        near_ap(&[frame(gts, predictions)], 0.7).unwrap(),
        0.5 + 1.0 / 3.0,
        "duplicate",
    );
}

#[test]
fn detection_on_a_van_is_ignored_on_a_pedestrian_false() {
    // The same scene, the other object once a Van (ignored), once a Pedestrian (a FP).
    for (kind, expected) in [
        ("Van", 1.0),
        ("Truck", 1.0),
        ("Tram", 1.0),
        ("Pedestrian", 0.5),
    ] {
        let other = label(kind, &lidar_box(15.0, 4.0, 0.3));
        let gts = vec![car(10.0, 0.0), other.clone()];
        let predictions = vec![on(&other, 0.9), on(&gts[0], 0.8)];
        assert_close(
            near_ap(&[frame(gts, predictions)], 0.7).unwrap(),
            expected,
            kind,
        );
    }
}

#[test]
fn iou_just_over_and_just_under_the_threshold() {
    // Same 2 x 4 m box shifted by d along its length: IoU = (4 - d) / (4 + d);
    // d = 0.70 gives 0.70213 (a match at 0.7), d = 0.72 gives 0.69492 (none at 0.7,
    // a match at 0.65).
    let gt = car(10.0, 0.0);
    for (shift, expected_07) in [(0.70, 1.0), (0.72, 0.0)] {
        let moved = detection(&lidar_box(10.0 + shift, 0.0, 0.0), 0.9);
        let frames = [frame(vec![gt.clone()], vec![moved])];
        assert_close(
            near_ap(&frames, 0.7).unwrap(),
            expected_07,
            &format!("shift {shift} at 0.7"),
        );
        assert_close(
            near_ap(&frames, 0.65).unwrap(),
            1.0,
            &format!("shift {shift} at 0.65"),
        );
    }
}

#[test]
fn ranges_bin_ground_truth_and_detections_by_their_own_distance() {
    // Cars at 10, 40 and 60 m, the ones at 10 and 60 found; one more car at 29.8 m whose
    // detection sits at 30.1 m (IoU 3.7/4.3): in 0-30 the car is missed, in 30-50 the
    // detection overlaps a car of another bin and is ignored, in 0-70 it is a match.
    let gts = vec![
        car(10.0, 0.0),
        car(40.0, 0.0),
        car(60.0, 0.0),
        car(29.8, 0.0),
    ];
    let predictions = vec![
        on(&gts[0], 0.9),
        on(&gts[2], 0.8),
        detection(&lidar_box(30.1, 0.0, 0.0), 0.7),
    ];
    let ranges = results(&[frame(gts, predictions)]);
    let counts: Vec<usize> = ranges.iter().map(|r| r.ground_truth).collect();
    assert_eq!(counts, [2, 1, 1, 4]);
    let aps: Vec<f64> = ranges.iter().map(|r| r.ap_at(0.7).unwrap()).collect();
    for (got, expected) in aps.iter().zip([0.5, 0.0, 1.0, 0.75]) {
        assert_close(*got, expected, "per-range AP");
    }
}

#[test]
fn detections_outside_the_image_are_dropped_cars_outside_the_roi_ignored() {
    // A confident false detection at 70° off the axis (outside the image) does not count.
    let gt = car(10.0, 0.0);
    let outside_image = detection(&lidar_box(5.0, 13.7, 0.0), 0.95);
    let frames = [frame(vec![gt.clone()], vec![outside_image, on(&gt, 0.5)])];
    assert_close(
        near_ap(&frames, 0.7).unwrap(),
        1.0,
        "dropped outside the image",
    );
    // With a ROI of |y| <= 5 the car at y = 8 is not counted, and its detection is ignored.
    let beside = car(20.0, 8.0);
    let frames = [frame(
        vec![gt.clone(), beside.clone()],
        vec![on(&beside, 0.9), on(&gt, 0.5)],
    )];
    let narrow = Roi {
        x: [0.0, 70.0],
        y: [-5.0, 5.0],
    };
    let ranges = evaluate_paper(&frames, &narrow).unwrap();
    assert_eq!(ranges[0].ground_truth, 1);
    assert_close(ranges[0].ap_at(0.7).unwrap(), 1.0, "car outside the ROI");
}

#[test]
fn detection_in_a_dontcare_area_is_ignored() {
    let gt = car(10.0, 0.0);
    let stray = lidar_box(25.0, -6.0, 0.0);
    let stray_box = camera()
        .lidar_to_label(&stray, "Car", None, IMAGE_SIZE)
        .unwrap()
        .bbox;
    let dontcare = dontcare([
        stray_box[0] - 5.0,
        stray_box[1] - 5.0,
        stray_box[2] + 5.0,
        stray_box[3] + 5.0,
    ]);
    let predictions = vec![detection(&stray, 0.9), on(&gt, 0.5)];
    assert_close(
        near_ap(
            &[frame(vec![gt.clone(), dontcare], predictions.clone())],
            0.7,
        )
        .unwrap(),
        1.0,
        "in DontCare",
    );
    assert_close(
        near_ap(&[frame(vec![gt], predictions)], 0.7).unwrap(),
        0.5,
        "no DontCare: a FP first",
    );
}
