//! Whole-sweep properties of the simulator: point counts, occlusion, determinism, and
//! labels that read back (through the written calib) as boxes around their points.

use std::path::Path;

use pixor_kitti::{Calib, Label, LidarBox};
use pixor_sim::car::{car, CarSpec, CarStyle, CAR_HEIGHT, CAR_LENGTH, CAR_WIDTH};
use pixor_sim::terrain::{Road, Terrain};
use pixor_sim::{cast_sweep, label_sweep, simulate_frame, ObjectClass, Scene, Sensor};

/// KITTI HDL-64E sweeps hold about 120k points; the spec asks for 100k–130k.
const POINTS_PER_SWEEP: std::ops::RangeInclusive<usize> = 100_000..=130_000;
/// Points of an object may lie outside its label box by the range noise (3σ) plus the
/// labels' two-decimal rounding.
const BOX_MARGIN: f64 = 3.0 * 0.02 + 0.01;
/// The fraction of an object's points its label box must hold.
const MIN_INSIDE_FRACTION: f64 = 0.97;

fn flat_street() -> Terrain {
    Terrain {
        slope: [0.0, 0.0],
        ripples: Vec::new(),
        road: Road {
            heading: 0.0,
            sensor_lateral: 0.0,
            lane_width: 3.5,
            lanes_per_direction: 2,
            parking_width: 2.2,
            curb_height: 0.12,
            sidewalk_width: 3.0,
        },
    }
}

fn sedan() -> CarSpec {
    CarSpec {
        length: 4.2,
        width: 1.7,
        height: 1.5,
        style: CarStyle {
            bonnet: 0.26,
            boot: 0.15,
            belt: 0.6,
            paint_albedo: 0.4,
        },
    }
}

#[test]
fn a_car_behind_another_is_occluded() {
    let ground = -pixor_sim::MOUNT_HEIGHT;
    let far_car = car(&sedan(), [20.0, 0.0, ground], 0.0);
    let near_car = car(&sedan(), [11.0, 0.3, ground], 0.0);
    let alone = Scene {
        terrain: flat_street(),
        objects: vec![far_car.clone()],
    };
    let behind = Scene {
        terrain: flat_street(),
        objects: vec![far_car, near_car],
    };
    let sensor = Sensor::default();
    let alone_sweep = cast_sweep(&alone, &sensor, 1, 0);
    let behind_sweep = cast_sweep(&behind, &sensor, 1, 0);
    let (seen, hidden) = (alone_sweep.object_rays[0], behind_sweep.object_rays[0]);
    assert!(
        seen.points > 200,
        "a car alone at 20 m gives {} points",
        seen.points
    );
    assert!(
        hidden.points * 3 < seen.points,
        "behind: {} points, alone: {}",
        hidden.points,
        seen.points
    );
    // The same rays meet the far car either way; only who stops them changes.
    assert_eq!(seen.meeting, hidden.meeting);
    let calib = pixor_sim::kitti_files::calib();
    let size = pixor_sim::kitti_files::IMAGE_SIZE;
    let occlusion = |scene: &Scene, sweep| {
        let labels = label_sweep(scene, sweep, &calib, size);
        labels
            .iter()
            .find(|(i, _)| *i == 0)
            .map(|(_, l)| l.occluded)
            .unwrap()
    };
    assert_eq!(occlusion(&alone, &alone_sweep), 0);
    assert_eq!(occlusion(&behind, &behind_sweep), 2);
    assert_eq!(behind_sweep.object_rays[1].blocked_fraction(), Some(0.0));
}

#[test]
fn sweeps_have_kitti_point_counts() {
    for frame in 0..3 {
        let sim = simulate_frame(11, frame);
        let n = sim.sweep.points.len();
        assert!(POINTS_PER_SWEEP.contains(&n), "frame {frame}: {n} points");
        let on_objects = sim
            .sweep
            .point_objects
            .iter()
            .filter(|o| o.is_some())
            .count();
        assert!(
            on_objects > n / 20,
            "frame {frame}: only {on_objects} points on objects"
        );
        let reflectance_ok = sim.sweep.points.iter().all(|p| (0.0..1.0).contains(&p[3]));
        assert!(reflectance_ok);
    }
}

#[test]
fn same_seed_same_bytes_whatever_the_threads() {
    let on_threads = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| simulate_frame(seed, 3).files())
    };
    let one = on_threads(1, 5);
    let two = on_threads(2, 5);
    assert!(one == two, "thread count changed the output");
    let other_seed = on_threads(2, 6);
    assert_ne!(one.velodyne, other_seed.velodyne);
    assert_ne!(one.label, other_seed.label);
    let other_frame = simulate_frame(5, 4).files();
    assert_ne!(one.velodyne, other_frame.velodyne);
}

fn inside(b: &LidarBox, p: [f64; 3], margin: f64) -> bool {
    let (sin, cos) = b.yaw.sin_cos();
    let (dx, dy) = (p[0] - b.x, p[1] - b.y);
    let along = cos * dx + sin * dy;
    let across = -sin * dx + cos * dy;
    along.abs() <= b.l / 2.0 + margin
        && across.abs() <= b.w / 2.0 + margin
        && (p[2] - b.z).abs() <= b.h / 2.0 + margin
}

#[test]
fn labels_read_back_as_boxes_around_their_points() {
    let mut cars = 0;
    for frame in 0..3 {
        let sim = simulate_frame(21, frame);
        let files = sim.files();
        let calib = Calib::parse(&files.calib, Path::new("calib.txt")).unwrap();
        let lines: Vec<&str> = files.label.lines().collect();
        assert_eq!(lines.len(), sim.labels.len());
        for ((object, _), line) in sim.labels.iter().zip(lines) {
            let label = Label::parse_line(line, Path::new("label.txt"), 1).unwrap();
            if label.kind == "DontCare" {
                continue;
            }
            let expected_kind = sim.scene.objects[*object].class.kitti_type().unwrap();
            assert_eq!(label.kind, expected_kind);
            let b = calib.label_to_lidar(&label);
            let points: Vec<[f64; 3]> = sim
                .sweep
                .points
                .iter()
                .zip(&sim.sweep.point_objects)
                .filter(|(_, o)| **o == Some(*object as u32))
                .map(|(p, _)| [p[0] as f64, p[1] as f64, p[2] as f64])
                .collect();
            assert!(points.len() >= pixor_sim::MIN_LABEL_POINTS as usize);
            let held = points
                .iter()
                .filter(|p| inside(&b, **p, BOX_MARGIN))
                .count();
            let fraction = held as f64 / points.len() as f64;
            assert!(
                fraction >= MIN_INSIDE_FRACTION,
                "frame {frame} {line}: {held} of {} points inside",
                points.len()
            );
            if label.kind == "Car" {
                cars += 1;
                let rounding = 0.005 + 1e-9;
                assert!(
                    (CAR_LENGTH.0 - rounding..=CAR_LENGTH.1 + rounding).contains(&label.l),
                    "{line}"
                );
                assert!(
                    (CAR_WIDTH.0 - rounding..=CAR_WIDTH.1 + rounding).contains(&label.w),
                    "{line}"
                );
                assert!(
                    (CAR_HEIGHT.0 - rounding..=CAR_HEIGHT.1 + rounding).contains(&label.h),
                    "{line}"
                );
                assert!((0..=2).contains(&label.occluded), "{line}");
            }
        }
    }
    assert!(cars >= 5, "only {cars} labelled cars in three frames");
}

#[test]
fn scenes_have_parked_and_moving_cars_and_people() {
    let mut classes = std::collections::HashMap::new();
    for frame in 0..4 {
        let scene = Scene::generate(&mut pixor_sim::frame_rng(2, frame));
        for object in &scene.objects {
            *classes.entry(object.class).or_insert(0) += 1;
        }
    }
    for class in [
        ObjectClass::Car,
        ObjectClass::Pedestrian,
        ObjectClass::Cyclist,
        ObjectClass::Building,
        ObjectClass::Vegetation,
        ObjectClass::Pole,
    ] {
        assert!(
            classes.get(&class).copied().unwrap_or(0) > 0,
            "no {class:?} in four scenes: {classes:?}"
        );
    }
}
