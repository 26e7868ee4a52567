//! The C API called as C calls it: the boxes are the Rust detector's, short arrays and bad
//! arguments are statuses with a reason, never a crash.

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr;

use pixor_capi::*;
use pixor_runtime::{Detector, DetectorOptions};

fn repo(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(relative)
}

fn last_error() -> String {
    let text = pixor_last_error();
    assert!(!text.is_null(), "a failed call leaves a reason");
    unsafe { CStr::from_ptr(text) }
        .to_string_lossy()
        .into_owned()
}

fn load(path: &Path, options: &PixorOptions) -> Result<*mut PixorDetector, (PixorStatus, String)> {
    let path = CString::new(path.to_str().unwrap()).unwrap();
    let mut detector = ptr::null_mut();
    match unsafe { pixor_detector_load(path.as_ptr(), options, &mut detector) } {
        PixorStatus::PixorOk => Ok(detector),
        status => {
            assert!(detector.is_null(), "out is left untouched on failure");
            Err((status, last_error()))
        }
    }
}

fn sample() -> Vec<[f32; 4]> {
    pixor_kitti::read_velodyne(&repo("tests/data/sample.bin")).unwrap()
}

/// A real sweep with several cars for the default model.
fn real_frame() -> Vec<[f32; 4]> {
    pixor_kitti::read_velodyne(&pixor_testkit::kitti_dir().join("velodyne/000008.bin")).unwrap()
}

fn detect(
    detector: *mut PixorDetector,
    points: &[[f32; 4]],
    capacity: usize,
) -> (PixorStatus, Vec<PixorBox>, usize) {
    let mut boxes = vec![
        PixorBox {
            x: -1.0,
            y: -1.0,
            yaw: -1.0,
            w: -1.0,
            l: -1.0,
            score: -1.0
        };
        capacity + 1
    ];
    let mut found = usize::MAX;
    let status = unsafe {
        pixor_detect(
            detector,
            points.as_ptr().cast(),
            points.len(),
            boxes.as_mut_ptr(),
            capacity,
            &mut found,
        )
    };
    assert_eq!(
        boxes[capacity].score, -1.0,
        "nothing is written past the capacity"
    );
    boxes.truncate(found.min(capacity));
    (status, boxes, found)
}

#[test]
fn boxes_are_the_rust_detectors_and_a_short_array_is_reported() {
    let model = repo("models/pixor-sim.onnx");
    let mut options = pixor_options_default();
    options.threads = 2;
    let detector = load(&model, &options).unwrap();
    let points = real_frame();
    let mut reference =
        Detector::load(&model, &DetectorOptions::default().with_threads(2)).unwrap();
    let expected: Vec<PixorBox> = reference
        .detect(&points)
        .unwrap()
        .detections
        .iter()
        .map(|d| PixorBox {
            x: d.x,
            y: d.y,
            yaw: d.yaw,
            w: d.w,
            l: d.l,
            score: d.score,
        })
        .collect();
    assert!(
        expected.len() >= 2,
        "the sample frame has cars: {}",
        expected.len()
    );

    let (status, boxes, found) = detect(detector, &points, expected.len());
    assert_eq!(status, PixorStatus::PixorOk);
    assert_eq!(
        (found, boxes.as_slice()),
        (expected.len(), expected.as_slice())
    );

    let short = expected.len() - 1;
    let (status, boxes, found) = detect(detector, &points, short);
    assert_eq!(status, PixorStatus::PixorErrorBufferTooSmall);
    assert_eq!(found, expected.len());
    assert_eq!(
        boxes.as_slice(),
        &expected[..short],
        "the best that fit, best first"
    );
    assert!(last_error().contains(&format!("{} boxes were detected", expected.len())));

    let mut all = vec![boxes[0]; found];
    let mut copied = 0;
    let status =
        unsafe { pixor_detector_copy_boxes(detector, all.as_mut_ptr(), found, &mut copied) };
    assert_eq!((status, copied), (PixorStatus::PixorOk, expected.len()));
    assert_eq!(all, expected);

    let mut timings = PixorTimings::default();
    assert_eq!(
        unsafe { pixor_detector_last_timings(detector, &mut timings) },
        PixorStatus::PixorOk
    );
    assert!(
        timings.network > 0.0 && timings.total >= timings.network,
        "{timings:?}"
    );

    let (status, boxes, found) = detect(detector, &[], 4);
    assert_eq!(
        (status, boxes.len(), found),
        (PixorStatus::PixorOk, 0, 0),
        "an empty sweep has no cars"
    );
    unsafe { pixor_detector_free(detector) };
}

#[test]
fn a_model_from_bytes_detects_as_the_file_does() {
    let model = repo("models/pixor-sim.onnx");
    let bytes = std::fs::read(&model).unwrap();
    let name = CString::new("sim model").unwrap();
    let mut from_bytes = ptr::null_mut();
    let status = unsafe {
        pixor_detector_from_bytes(
            bytes.as_ptr(),
            bytes.len(),
            name.as_ptr(),
            ptr::null(),
            &mut from_bytes,
        )
    };
    assert_eq!(status, PixorStatus::PixorOk);
    let from_file = load(&model, &pixor_options_default()).unwrap();
    let points = sample();
    assert_eq!(
        detect(from_bytes, &points, 64).1,
        detect(from_file, &points, 64).1
    );
    unsafe {
        pixor_detector_free(from_bytes);
        pixor_detector_free(from_file);
    }

    let garbage = b"not an onnx file";
    let mut detector = ptr::null_mut();
    let status = unsafe {
        pixor_detector_from_bytes(
            garbage.as_ptr(),
            garbage.len(),
            name.as_ptr(),
            ptr::null(),
            &mut detector,
        )
    };
    assert_eq!(status, PixorStatus::PixorErrorModel);
    assert!(last_error().starts_with("sim model: "), "{}", last_error());
}

#[test]
fn bad_models_options_and_pointers_are_statuses_with_a_reason() {
    let missing = repo("tests/data/no-such-model.onnx");
    let (status, message) = load(&missing, &pixor_options_default()).unwrap_err();
    assert_eq!(status, PixorStatus::PixorErrorModel);
    assert!(message.contains("no-such-model.onnx"), "{message}");
    assert!(!message.contains('\n'));

    let model = repo("models/pixor-sim.onnx");
    let mut options = pixor_options_default();
    options.threads = 0;
    let (status, message) = load(&model, &options).unwrap_err();
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    assert!(message.contains("options.threads is 0"), "{message}");

    options = pixor_options_default();
    options.kernels = 9;
    let (status, message) = load(&model, &options).unwrap_err();
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    assert!(message.contains("options.kernels is 9"), "{message}");

    // A path this CPU lacks: NEON on x86, AVX-512 elsewhere.
    options.kernels = if cfg!(target_arch = "x86_64") {
        PIXOR_KERNELS_NEON
    } else {
        PIXOR_KERNELS_AVX512
    };
    let (status, message) = load(&model, &options).unwrap_err();
    assert_eq!(status, PixorStatus::PixorErrorOptions, "{message}");

    let mut detector = ptr::null_mut();
    let status = unsafe { pixor_detector_load(ptr::null(), ptr::null(), &mut detector) };
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    assert!(last_error().contains("must not be NULL"));

    let detector = load(&model, &pixor_options_default()).unwrap();
    let mut found = 0;
    let status = unsafe { pixor_detect(detector, ptr::null(), 10, ptr::null_mut(), 0, &mut found) };
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    let status = unsafe {
        pixor_detect(
            ptr::null_mut(),
            ptr::null(),
            0,
            ptr::null_mut(),
            0,
            &mut found,
        )
    };
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    let one_point = [0f32; 4];
    let status = unsafe {
        pixor_detect(
            detector,
            one_point.as_ptr(),
            usize::MAX / 2,
            ptr::null_mut(),
            0,
            &mut found,
        )
    };
    assert_eq!(status, PixorStatus::PixorErrorInvalidArgument);
    assert!(
        last_error().contains("do not fit in memory"),
        "{}",
        last_error()
    );
    unsafe {
        pixor_detector_free(detector);
        pixor_detector_free(ptr::null_mut());
    }
}
