//! Pictures of hand-placed scenes, their pixels checked against positions worked out
//! by hand from [`BevView::PAPER`]: column = 800 - (y + 40) / 0.1, row = 700 - x / 0.1.

use std::f64::consts::FRAC_PI_2;

use image::{Rgb, RgbImage};
use pixor_geometry::BevBox;
use pixor_kitti::Calib;

use crate::palette::{BACKGROUND, DETECTION, GROUND_TRUTH_CAR, OUT_OF_VIEW, RANGE_RING};
use crate::*;

/// Pixels a stroke may reach beyond its line: half its width plus a rasterizer's pixel.
const STROKE_REACH: i64 = 3;

/// Height shading without range circles, so that untouched pixels keep the background.
const PLAIN: RenderOptions = RenderOptions {
    shade: Shade::Height,
    ring_spacing: None,
};

fn detections_only(boxes: &[BevBox]) -> RgbImage {
    render_bev(
        &Scene {
            detections: boxes,
            ..Default::default()
        },
        &BevView::PAPER,
        &PLAIN,
    )
}

fn pixels_of(image: &RgbImage, colour: Rgb<u8>) -> Vec<(i64, i64)> {
    image
        .enumerate_pixels()
        .filter(|(_, _, p)| **p == colour)
        .map(|(c, r, _)| (i64::from(c), i64::from(r)))
        .collect()
}

#[test]
fn axis_aligned_box_is_red_on_its_outline_only() {
    // Centre (35, 0), heading +x, 2 m wide, 4 m long: corners at columns 390 and 410,
    // rows 330 (front, x = 37) and 370 (rear, x = 33); centre pixel (400, 350).
    let image = detections_only(&[BevBox::new(35.0, 0.0, 0.0, 2.0, 4.0)]);
    for (column, row, side) in [
        (400, 330, "front"),
        (400, 370, "rear"),
        (390, 350, "left"),
        (410, 350, "right"),
        (400, 340, "heading mark"),
    ] {
        assert_eq!(
            *image.get_pixel(column, row),
            DETECTION,
            "{side} edge at ({column}, {row})"
        );
    }
    for (column, row) in [
        (395, 345),
        (405, 360),
        (385, 350),
        (400, 325),
        (400, 376),
        (416, 350),
    ] {
        assert_eq!(
            *image.get_pixel(column, row),
            BACKGROUND,
            "({column}, {row}) should be untouched"
        );
    }
    let red = pixels_of(&image, DETECTION);
    let outside: Vec<_> = red
        .iter()
        .filter(|(c, r)| {
            !((390 - STROKE_REACH..=410 + STROKE_REACH).contains(c)
                && (330 - STROKE_REACH..=370 + STROKE_REACH).contains(r))
        })
        .collect();
    assert!(
        outside.is_empty(),
        "red pixels away from the box: {:?}",
        &outside[..outside.len().min(10)]
    );
    // The perimeter is 120 px long and the stroke about 3 px wide.
    assert!((300..=600).contains(&red.len()), "{} red pixels", red.len());
}

#[test]
fn heading_mark_points_to_the_front() {
    // Heading +y (left in the picture): the front edge is at y = 2, column 380; the rear at
    // column 420. The mark runs from the centre (400, 350) to (380, 350) only.
    let image = detections_only(&[BevBox::new(35.0, 0.0, FRAC_PI_2, 2.0, 4.0)]);
    for (column, row) in [(380, 350), (420, 350), (400, 340), (400, 360), (390, 350)] {
        assert_eq!(
            *image.get_pixel(column, row),
            DETECTION,
            "({column}, {row})"
        );
    }
    assert_eq!(
        *image.get_pixel(410, 350),
        BACKGROUND,
        "the mark reaches behind the centre"
    );
}

#[test]
fn detection_over_identical_ground_truth_leaves_a_blue_rim() {
    let bev = BevBox::new(35.0, 0.0, 0.0, 2.0, 4.0);
    let truth = [GroundTruth { bev, is_car: true }];
    let detections = [bev];
    let scene = Scene {
        detections: &detections,
        ground_truth: &truth,
        ..Default::default()
    };
    let image = render_bev(&scene, &BevView::PAPER, &PLAIN);
    assert_eq!(*image.get_pixel(400, 330), DETECTION);
    let rim = |column: u32, rows: std::ops::RangeInclusive<u32>| {
        rows.filter(|r| *image.get_pixel(column, *r) == GROUND_TRUTH_CAR)
            .count()
    };
    // Column 395 is clear of the heading mark (column 400).
    assert!(
        rim(395, 320..=329) > 0 && rim(395, 331..=340) > 0,
        "no blue on both sides of the front edge"
    );
}

#[test]
fn boxes_outside_the_view_or_invalid_draw_nothing() {
    let image = detections_only(&[
        BevBox::new(-50.0, 0.0, 0.0, 2.0, 4.0),
        BevBox::new(1e12, -1e12, 0.3, 2.0, 4.0),
        BevBox::new(35.0, 0.0, f64::NAN, 2.0, 4.0),
    ]);
    assert!(pixels_of(&image, DETECTION).is_empty());
    // A box straddling the edge is clipped, not refused.
    let image = detections_only(&[BevBox::new(0.5, 0.0, 0.0, 2.0, 4.0)]);
    assert!(!pixels_of(&image, DETECTION).is_empty());
}

#[test]
fn points_are_shaded_by_height_and_the_highest_wins() {
    // Pixel (399, 349) holds x in [35.0, 35.1), y in [0.0, 0.1).
    // Shade of z = -0.75: (-0.75 + 2.5) / 3.5 = 0.5, grey 110 + 0.5 * 145 = 182.5 -> 183.
    let points = [
        [35.05, 0.05, -0.75, 0.2],
        [35.02, 0.08, -2.4, 0.9],
        [10.05, 0.05, 1.5, 0.5],
        [f32::NAN, 0.0, 0.0, 0.0],
    ];
    let scene = Scene {
        points: &points,
        ..Default::default()
    };
    let image = render_bev(&scene, &BevView::PAPER, &PLAIN);
    assert_eq!(*image.get_pixel(399, 349), Rgb([183, 183, 183]));
    // z = 1.5 is above the view's z range: not drawn.
    assert_eq!(*image.get_pixel(399, 599), BACKGROUND);
    assert_eq!(image.pixels().filter(|p| **p != BACKGROUND).count(), 1);
    // By intensity the same pixel shows the highest point's reflectance, 0.2:
    // 110 + 0.2 * 145 = 139.
    let image = render_bev(
        &scene,
        &BevView::PAPER,
        &RenderOptions {
            shade: Shade::Intensity,
            ..PLAIN
        },
    );
    assert_eq!(*image.get_pixel(399, 349), Rgb([139, 139, 139]));
}

/// A pinhole looking along LiDAR +x, focal length 100 px, principal point (50, 50),
/// 100x100 image: u = 50 - 100 y / x, so it sees |y| / x up to 0.5.
fn synthetic_camera() -> CameraView {
    let calib = Calib {
        p2: [
            [100.0, 0.0, 50.0, 0.0],
            [0.0, 100.0, 50.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        // LiDAR (forward, left, up) -> camera (right, down, forward).
        tr_velo_to_cam: [
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
    };
    CameraView::new(calib, (100, 100))
}

#[test]
fn ground_behind_or_beside_the_camera_is_grey() {
    let view = BevView::new([-10.0, 10.0], [-10.0, 10.0], [-2.5, 1.0], 0.1).unwrap();
    let camera = synthetic_camera();
    let scene = Scene {
        camera: Some(&camera),
        ..Default::default()
    };
    let image = render_bev(&scene, &view, &PLAIN);
    assert_eq!(image.dimensions(), (200, 200));
    // (x, y) -> u: (5, 0) -> 50, (5, 2) -> 10, (5, -2) -> 90 are seen; (5, 3) -> -10,
    // (5, -3) -> 110 miss the image; (-5, 0) is behind the camera.
    let cases = [
        ((5.0, 0.0), false),
        ((5.0, 2.0), false),
        ((5.0, -2.0), false),
        ((5.0, 3.0), true),
        ((5.0, -3.0), true),
        ((-5.0, 0.0), true),
        ((-0.5, 0.0), true),
    ];
    for ((x, y), grey) in cases {
        let (column, row) = view.pixel_of(x + 0.05, y + 0.05).unwrap();
        let expected = if grey { OUT_OF_VIEW } else { BACKGROUND };
        assert_eq!(
            *image.get_pixel(column, row),
            expected,
            "ground point ({x}, {y})"
        );
    }
    // Without a camera nothing is grey.
    let image = render_bev(&Scene::default(), &view, &PLAIN);
    assert!(pixels_of(&image, OUT_OF_VIEW).is_empty());
}

#[test]
fn range_rings_circle_the_sensor() {
    // The sensor is at the bottom edge's middle, (400, 700); 10 m is 100 px.
    let image = render_bev(
        &Scene::default(),
        &BevView::PAPER,
        &RenderOptions::default(),
    );
    for (column, row, ring) in [
        (400, 600, true),
        (400, 500, true),
        (400, 100, true),
        (400, 550, false),
        (400, 650, false),
    ] {
        let expected = if ring { RANGE_RING } else { BACKGROUND };
        assert_eq!(*image.get_pixel(column, row), expected, "({column}, {row})");
    }
    // At 45 degrees the 10 m circle passes (470.7, 629.3): 100 px / sqrt(2) across and up.
    let near_diagonal = (470..=472)
        .flat_map(|c| (628..=630).map(move |r| (c, r)))
        .filter(|(c, r)| *image.get_pixel(*c, *r) == RANGE_RING)
        .count();
    assert!(near_diagonal > 0, "no ring pixel around (471, 629)");
    let plain = render_bev(&Scene::default(), &BevView::PAPER, &PLAIN);
    assert!(pixels_of(&plain, RANGE_RING).is_empty());
}
