//! The readers and the box conversion against facts about the ten shared KITTI frames:
//! NOTICE.md's point and Car counts, LiDAR points inside the Car boxes, and the
//! annotated 2D boxes and observation angles.

mod common;

use std::collections::BTreeMap;
use std::f64::consts::TAU;

use common::{load_frames, NOTICE_TABLE};
use pixor_kitti::{read_velodyne, Label, LidarBox, Point};

/// Round trips are exact up to floating-point rounding of a few metres' worth of values.
const ROUND_TRIP_TOLERANCE: f64 = 1e-9;

/// Largest allowed difference, per side, between the annotated 2D box of an untruncated,
/// unoccluded Car and the projection of its annotated 3D box.
///
/// Measured on the ten such Cars of the shared frames: at most 1.74 px (000003), mean
/// 0.7 px. That is far closer than boxes drawn independently would be, so the 2D boxes
/// are evidently tied to the 3D boxes; the residue is mostly the two-decimal rounding of
/// location, dimensions and rotation_y, which alone moves a side by up to 1.2 px for
/// these cars (bounded with numpy by perturbing each value by ±0.005), plus up to 1.4
/// times that from unknown sources. 2.5 px covers that with some margin. Projecting with
/// P0 instead of P2 (6 cm baseline) moves some side by 3.3 px; a yaw off by 90 degrees or
/// swapped w and l by 66 px.
const BBOX_TOLERANCE_PX: f64 = 2.5;

#[test]
fn point_counts_match_the_notice_table() {
    let mut expected = BTreeMap::new();
    for row in &NOTICE_TABLE {
        if let Some(n) = row.full_points {
            expected.insert(format!("velodyne/{}.bin", row.frame), n);
        }
        if let Some(n) = row.reduced_points {
            expected.insert(format!("velodyne_reduced/{}.bin", row.frame), n);
        }
    }
    let files = pixor_testkit::kitti_velodyne_files();
    let mut found = BTreeMap::new();
    for path in &files {
        let parent = path
            .parent()
            .and_then(|p| p.file_name())
            .unwrap()
            .to_string_lossy();
        let name = format!("{parent}/{}", path.file_name().unwrap().to_string_lossy());
        found.insert(name, read_velodyne(path).unwrap().len());
    }
    assert_eq!(found, expected);
}

#[test]
fn car_counts_match_the_notice_table() {
    for (frame, row) in load_frames().iter().zip(&NOTICE_TABLE) {
        let cars = frame.labels.iter().filter(|l| l.kind == "Car").count();
        assert_eq!(cars, row.cars, "frame {}", frame.name);
    }
}

/// Point-in-box written here, independently of the crate: rotate into the box frame.
fn inside(b: &LidarBox, p: &Point) -> bool {
    let (dx, dy, dz) = (
        f64::from(p[0]) - b.x,
        f64::from(p[1]) - b.y,
        f64::from(p[2]) - b.z,
    );
    let (sin, cos) = b.yaw.sin_cos();
    let along = dx * cos + dy * sin;
    let across = -dx * sin + dy * cos;
    along.abs() <= b.l / 2.0 && across.abs() <= b.w / 2.0 && dz.abs() <= b.h / 2.0
}

#[test]
fn every_car_box_contains_lidar_points() {
    let mut cars = 0;
    for frame in load_frames() {
        for label in frame.labels.iter().filter(|l| l.kind == "Car") {
            let lidar_box = frame.calib.label_to_lidar(label);
            let count = frame
                .points
                .iter()
                .filter(|p| inside(&lidar_box, p))
                .count();
            println!("{} Car at {:?}: {count} points", frame.name, label.location);
            assert!(
                count > 0,
                "frame {}: no LiDAR point in {lidar_box:?} from {}",
                frame.name,
                label.to_line()
            );
            cars += 1;
        }
    }
    assert_eq!(cars, NOTICE_TABLE.iter().map(|row| row.cars).sum::<usize>());
}

fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn lidar_to_label_inverts_label_to_lidar() {
    let mut checked = 0;
    for frame in load_frames() {
        for label in frame.labels.iter().filter(|l| l.kind != "DontCare") {
            let lidar_box = frame.calib.label_to_lidar(label);
            let back = frame
                .calib
                .lidar_to_label(&lidar_box, &label.kind, None, frame.image_size)
                .unwrap_or_else(|| {
                    panic!("frame {}: {} left the image", frame.name, label.to_line())
                });
            let context = format!(
                "frame {}: {} vs {}",
                frame.name,
                label.to_line(),
                back.to_line()
            );
            assert!(
                max_abs_difference(&back.location, &label.location) < ROUND_TRIP_TOLERANCE,
                "{context}"
            );
            assert!(
                max_abs_difference(&[back.h, back.w, back.l], &[label.h, label.w, label.l])
                    < ROUND_TRIP_TOLERANCE
            );
            assert!(
                angle_difference(back.rotation_y, label.rotation_y) < ROUND_TRIP_TOLERANCE,
                "{context}"
            );
            assert_eq!(
                (back.kind.as_str(), back.occluded, back.score),
                (label.kind.as_str(), 3, None)
            );
            checked += 1;
        }
    }
    assert!(checked >= 40, "only {checked} labels checked");
}

#[test]
fn rect_to_velo_inverts_velo_to_rect_on_real_points() {
    for frame in load_frames() {
        for point in frame.points.iter().step_by(97) {
            let p = [
                f64::from(point[0]),
                f64::from(point[1]),
                f64::from(point[2]),
            ];
            let back = frame.calib.rect_to_velo(frame.calib.velo_to_rect(p));
            assert!(
                max_abs_difference(&back, &p) < ROUND_TRIP_TOLERANCE,
                "frame {}: {p:?} -> {back:?}",
                frame.name
            );
        }
    }
}

#[test]
fn projected_3d_boxes_match_the_annotated_2d_boxes() {
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for frame in load_frames() {
        let clear_cars = frame
            .labels
            .iter()
            .filter(|l| l.kind == "Car" && l.truncated < 0.05 && l.occluded == 0);
        for label in clear_cars {
            let lidar_box = frame.calib.label_to_lidar(label);
            let projected = frame
                .calib
                .lidar_to_label(&lidar_box, "Car", None, frame.image_size)
                .unwrap();
            let error = max_abs_difference(&projected.bbox, &label.bbox);
            println!(
                "{} {:?} vs annotated {:?}: {error:.2} px",
                frame.name, projected.bbox, label.bbox
            );
            assert!(
                error <= BBOX_TOLERANCE_PX,
                "frame {}: projected {:?}, annotated {:?}",
                frame.name,
                projected.bbox,
                label.bbox
            );
            worst = worst.max(error);
            checked += 1;
        }
    }
    println!("worst side difference {worst:.2} px over {checked} cars");
    assert!(checked >= 8, "only {checked} clear cars checked");
}

/// Largest allowed difference between `rotation_y - atan2(x, z)` and the annotated alpha.
///
/// The annotations do not follow that formula exactly: over the 48 labelled objects of
/// the shared frames the difference is mostly within the two-decimal rounding (~0.01 rad)
/// but reaches 0.033 rad for the closest objects (000008's Car 4.6 m away), so KITTI
/// presumably measured alpha from a slightly different reference point. 0.04 rad covers
/// that; a flipped sign or swapped arguments in the atan2 is off by tenths of a radian
/// for every object off the optical axis.
const ALPHA_TOLERANCE: f64 = 0.04;

#[test]
fn alpha_matches_the_annotated_alpha() {
    for frame in load_frames() {
        for label in frame.labels.iter().filter(|l| l.kind != "DontCare") {
            let lidar_box = frame.calib.label_to_lidar(label);
            let back = frame
                .calib
                .lidar_to_label(&lidar_box, &label.kind, None, frame.image_size)
                .unwrap();
            let error = angle_difference(back.alpha, label.alpha);
            assert!(
                error <= ALPHA_TOLERANCE,
                "frame {}: alpha {} vs annotated {}",
                frame.name,
                back.alpha,
                label.alpha
            );
        }
    }
}

#[test]
fn label_lines_round_trip() {
    for frame in load_frames() {
        for (index, label) in frame.labels.iter().enumerate() {
            // The files carry at most two decimals, so to_line loses nothing.
            let again =
                Label::parse_line(&label.to_line(), "round-trip".as_ref(), index + 1).unwrap();
            assert_eq!(&again, label, "frame {}", frame.name);
        }
    }
}
