//! `pixor render` on a real KITTI frame: the PNG's size, red detections and blue ground
//! truth where the labels put the cars, grey outside the camera's view, the ROI of a
//! model; and bad inputs refused in one line without writing the picture.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use image::{Rgb, RgbImage};
use pixor_kitti::{Calib, LidarBox};
use pixor_render::palette::{DETECTION, GROUND_TRUTH_CAR, OUT_OF_VIEW, POINT_DARKEST};

/// A frame with six cars between 4 and 34 m ahead, also cropped in velodyne_reduced.
const FRAME: &str = "000008";
/// The paper's ROI at 0.1 m: 80 m of y across, 70 m of x up.
const PAPER_SIZE: (u32, u32) = (800, 700);
/// Metres a drawn outline may stray outside the box: half a 4 px stroke plus a pixel.
const STROKE_MARGIN_M: f64 = 0.3;

/// `pixor render OPTION VALUE ... --out OUT`.
fn render(out: &Path, options: &[(&str, &OsStr)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_pixor"));
    command.arg("render");
    for (option, value) in options {
        command.arg(option).arg(value);
    }
    command.arg("--out").arg(out).output().unwrap()
}

/// The picture `pixor render` wrote, which must have succeeded.
fn rendered(out: &Path, options: &[(&str, &OsStr)]) -> RgbImage {
    let o = render(out, options);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    image::open(out).unwrap().to_rgb8()
}

struct Frame {
    points: PathBuf,
    labels: PathBuf,
    calib: PathBuf,
}

fn frame() -> Frame {
    let kitti = pixor_testkit::kitti_dir();
    Frame {
        points: kitti.join("velodyne").join(format!("{FRAME}.bin")),
        labels: kitti.join("label_2").join(format!("{FRAME}.txt")),
        calib: kitti.join("calib").join(format!("{FRAME}.txt")),
    }
}

/// The frame's cars in the LiDAR frame, by the conversion of the shared data's NOTICE.md.
fn cars(frame: &Frame) -> Vec<LidarBox> {
    let calib = Calib::read(&frame.calib).unwrap();
    let labels = pixor_kitti::read_labels(&frame.labels).unwrap();
    labels
        .iter()
        .filter(|l| l.kind == "Car")
        .map(|l| calib.label_to_lidar(l))
        .collect()
}

fn predictions_json(cars: &[LidarBox]) -> String {
    let items: Vec<String> = cars
        .iter()
        .map(|c| {
            format!(
                r#"{{"x": {}, "y": {}, "yaw": {}, "w": {}, "l": {}, "score": 0.9}}"#,
                c.x, c.y, c.yaw, c.w, c.l
            )
        })
        .collect();
    format!("[{}]", items.join(",\n"))
}

/// LiDAR ground coordinates of a pixel's centre in the paper's view, worked out from
/// the picture's convention (heading up, +y left, 0.1 m pixels from x = 0, y = -40).
fn pixel_centre_m(column: u32, row: u32) -> (f64, f64) {
    (
        70.0 - (f64::from(row) + 0.5) * 0.1,
        40.0 - (f64::from(column) + 0.5) * 0.1,
    )
}

/// Colours of the pixels whose centres lie within `margin` metres of the footprint.
fn colours_over(image: &RgbImage, car: &LidarBox, margin: f64) -> Vec<Rgb<u8>> {
    let (sin, cos) = car.yaw.sin_cos();
    let over = |column: u32, row: u32| {
        let (x, y) = pixel_centre_m(column, row);
        let (dx, dy) = (x - car.x, y - car.y);
        let (along, across) = (cos * dx + sin * dy, -sin * dx + cos * dy);
        along.abs() <= car.l / 2.0 + margin && across.abs() <= car.w / 2.0 + margin
    };
    image
        .enumerate_pixels()
        .filter(|(c, r, _)| over(*c, *r))
        .map(|(_, _, p)| *p)
        .collect()
}

fn fraction_of(image: &RgbImage, colour: Rgb<u8>, x: [f64; 2], y: [f64; 2]) -> f64 {
    let inside = |column: u32, row: u32| {
        let (px, py) = pixel_centre_m(column, row);
        (x[0]..x[1]).contains(&px) && (y[0]..y[1]).contains(&py)
    };
    let region: Vec<Rgb<u8>> = image
        .enumerate_pixels()
        .filter(|(c, r, _)| inside(*c, *r))
        .map(|(_, _, p)| *p)
        .collect();
    assert!(!region.is_empty());
    region.iter().filter(|p| **p == colour).count() as f64 / region.len() as f64
}

#[test]
fn frame_with_every_second_car_detected() {
    let frame = frame();
    let cars = cars(&frame);
    assert_eq!(cars.len(), 6, "frame {FRAME} has six cars");
    let detected: Vec<LidarBox> = cars.iter().copied().step_by(2).collect();
    let dir = tempfile::tempdir().unwrap();
    let pred = dir.path().join(format!("{FRAME}.json"));
    std::fs::write(&pred, predictions_json(&detected)).unwrap();
    let options = [
        ("--points", frame.points.as_os_str()),
        ("--pred", pred.as_os_str()),
        ("--gt", frame.labels.as_os_str()),
        ("--calib", frame.calib.as_os_str()),
        ("--image-size", OsStr::new("1242x375")),
    ];
    let image = rendered(&dir.path().join("bev.png"), &options);
    assert_eq!(image.dimensions(), PAPER_SIZE);
    for (index, car) in cars.iter().enumerate() {
        let colours = colours_over(&image, car, STROKE_MARGIN_M);
        let at = format!("car {index} at ({:.1}, {:.1})", car.x, car.y);
        assert!(
            colours.contains(&GROUND_TRUTH_CAR),
            "{at} has no blue outline"
        );
        assert_eq!(
            colours.contains(&DETECTION),
            index % 2 == 0,
            "{at}: red iff detected"
        );
    }
    // KITTI's camera sees about 40 degrees either side of straight ahead: the ground
    // 30-40 m to the side of the first 10 m is outside, the lane ahead inside.
    for y in [[30.0, 40.0], [-40.0, -30.0]] {
        let grey = fraction_of(&image, OUT_OF_VIEW, [0.0, 10.0], y);
        assert!(
            grey > 0.5,
            "only {grey:.2} of the side region at y {y:?} is grey"
        );
    }
    assert_eq!(
        fraction_of(&image, OUT_OF_VIEW, [20.0, 60.0], [-3.0, 3.0]),
        0.0
    );
    // Points are drawn: a real sweep fills thousands of ROI cells.
    let bright = image
        .pixels()
        .filter(|p| p[0] == p[1] && p[1] == p[2] && p[0] >= POINT_DARKEST)
        .count();
    assert!(bright > 5_000, "{bright} point pixels");
}

#[test]
fn kitti_result_predictions_and_intensity_shading() {
    let frame = frame();
    let dir = tempfile::tempdir().unwrap();
    // The ground truth with a score is a valid KITTI result file for the same cars.
    let labels = std::fs::read_to_string(&frame.labels).unwrap();
    let results: String = labels
        .lines()
        .filter(|l| l.starts_with("Car "))
        .map(|l| format!("{l} 0.8\n"))
        .collect();
    let pred = dir.path().join(format!("{FRAME}.txt"));
    std::fs::write(&pred, results).unwrap();
    let options = [
        ("--points", frame.points.as_os_str()),
        ("--pred", pred.as_os_str()),
        ("--calib", frame.calib.as_os_str()),
        ("--shade", OsStr::new("intensity")),
    ];
    let image = rendered(&dir.path().join("bev.png"), &options);
    for car in cars(&frame) {
        let colours = colours_over(&image, &car, STROKE_MARGIN_M);
        let at = format!("car at ({:.1}, {:.1})", car.x, car.y);
        assert!(
            colours.contains(&DETECTION) && !colours.contains(&GROUND_TRUTH_CAR),
            "{at}"
        );
    }
}

#[test]
fn camera_view_crop_lies_inside_the_drawn_field_of_view() {
    // velodyne_reduced holds the points the dataset's tools kept as projecting into
    // image 2: almost all must fall where the picture is not grey. Drawn from an empty
    // sweep without range circles, so every pixel is ground colour.
    let frame = frame();
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join(format!("{FRAME}.bin"));
    std::fs::write(&empty, b"").unwrap();
    let sizes = pixor_testkit::kitti_dir().join("image_2_sizes.csv");
    let options = [
        ("--points", empty.as_os_str()),
        ("--calib", frame.calib.as_os_str()),
        ("--image-sizes", sizes.as_os_str()),
        ("--rings", OsStr::new("0")),
    ];
    let image = rendered(&dir.path().join("fov.png"), &options);
    let reduced_file = pixor_testkit::kitti_dir()
        .join("velodyne_reduced")
        .join(format!("{FRAME}.bin"));
    let (mut inside, mut grey) = (0usize, 0usize);
    for p in &pixor_kitti::read_velodyne(&reduced_file).unwrap() {
        let (x, y) = (f64::from(p[0]), f64::from(p[1]));
        if !((0.0..70.0).contains(&x) && (-40.0..40.0).contains(&y)) {
            continue;
        }
        let (column, row) = (
            (799.0 - ((y + 40.0) / 0.1).floor()) as u32,
            (699.0 - (x / 0.1).floor()) as u32,
        );
        inside += 1;
        grey += usize::from(*image.get_pixel(column, row) == OUT_OF_VIEW);
    }
    assert!(inside > 10_000, "{inside} reduced points in the ROI");
    // Pixels at the field of view's edge are greyed by their centre: allow a sliver.
    assert!(
        (grey as f64) < 0.01 * inside as f64,
        "{grey} of {inside} camera-view points on grey"
    );
}

#[test]
fn model_config_sets_the_region() {
    // pixor-tor4d sees x -100..100 m, y -40..40 m at 0.2 m: 400 px wide, 1000 high, with
    // (x, y) at column (40 - y) / 0.2, row (100 - x) / 0.2.
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tor4d.onnx");
    let profile = pixor_testkit::workspace_root().join("models/pixor-tor4d.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_pixor"))
        .arg("export")
        .arg("--config")
        .arg(&profile)
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pred = dir.path().join("behind.json");
    std::fs::write(
        &pred,
        r#"[{"x": -50.0, "y": 10.0, "yaw": 0.0, "w": 2.0, "l": 4.0, "score": 0.9}]"#,
    )
    .unwrap();
    let options = [
        ("--points", frame().points.into_os_string()),
        ("--model", model.into_os_string()),
        ("--pred", pred.into_os_string()),
    ];
    let options: Vec<(&str, &OsStr)> = options.iter().map(|(k, v)| (*k, v.as_os_str())).collect();
    let image = rendered(&dir.path().join("bev.png"), &options);
    assert_eq!(image.dimensions(), (400, 1000));
    // The box's front edge, x = -48 m, is row 740; its left side, y = 11 m, column 145.
    for (column, row) in [(150, 740), (145, 750)] {
        assert_eq!(
            *image.get_pixel(column, row),
            DETECTION,
            "({column}, {row})"
        );
    }
    let red = image.pixels().filter(|p| **p == DETECTION).count();
    assert!(
        (50..=400).contains(&red),
        "{red} red pixels for a 10x20 px box"
    );
}

/// Runs `pixor render` expecting a one-line error that mentions every needle, and no PNG.
fn refused(out: &Path, options: &[(&str, &OsStr)], needles: &[&str]) {
    let o = render(out, options);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "succeeded: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    for needle in needles {
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    assert!(!out.exists(), "{} was written", out.display());
}

#[test]
fn bad_inputs_are_refused_in_one_line_without_output() {
    let frame = frame();
    let points = ("--points", frame.points.as_os_str());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bev.png");
    let missing = dir.path().join("nowhere.bin");
    refused(
        &out,
        &[("--points", missing.as_os_str())],
        &["nowhere.bin", "cannot read"],
    );

    let truncated = dir.path().join("cut.bin");
    std::fs::write(
        &truncated,
        &std::fs::read(&frame.points).unwrap()[..16 * 10 + 7],
    )
    .unwrap();
    refused(
        &out,
        &[("--points", truncated.as_os_str())],
        &["cut.bin", "167 bytes", "not a multiple of 16"],
    );

    refused(
        &out,
        &[points, ("--gt", frame.labels.as_os_str())],
        &[&format!("{FRAME}.txt"), "--calib"],
    );

    let bad_pred = dir.path().join("bad.json");
    std::fs::write(&bad_pred, r#"[{"x": 1.0}]"#).unwrap();
    refused(
        &out,
        &[points, ("--pred", bad_pred.as_os_str())],
        &["bad.json"],
    );

    let not_onnx = dir.path().join("fake.onnx");
    std::fs::write(&not_onnx, b"not a model").unwrap();
    refused(
        &out,
        &[points, ("--model", not_onnx.as_os_str())],
        &["fake.onnx"],
    );

    let nested = dir.path().join("no/such/dir/bev.png");
    refused(&nested, &[points], &["no/such/dir"]);
}
