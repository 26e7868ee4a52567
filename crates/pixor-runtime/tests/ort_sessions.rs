//! onnxruntime sessions within one process: `ort` allows one environment per process,
//! ever, so a second detector (or one built after the first was dropped) must share it.

use pixor_runtime::{Backend, Detector, DetectorOptions};
use pixor_testkit::{ort_library, workspace_root};

#[test]
fn several_onnxruntime_detectors_live_side_by_side_and_after_each_other() {
    let Some(library) = ort_library() else { return };
    let path = workspace_root().join("tests/golden/pixor-tiny.onnx");
    let options = DetectorOptions::default()
        .with_backend(Backend::Onnxruntime {
            library: Some(library.clone()),
        })
        .with_score_threshold(0.0);
    let cloud: Vec<[f32; 4]> = (0..500)
        .map(|i| {
            [
                1.0 + (i % 50) as f32 * 0.1,
                -2.0 + (i / 50) as f32 * 0.3,
                -1.0,
                0.5,
            ]
        })
        .collect();

    let mut first = Detector::load(&path, &options).expect("first onnxruntime detector");
    let mut second = Detector::load(&path, &options).expect("a second one beside the first");
    let a = first.detect(&cloud).expect("first runs");
    let b = second.detect(&cloud).expect("second runs");
    assert_eq!(a.detections.len(), b.detections.len());
    assert!(!a.detections.is_empty(), "threshold 0 keeps boxes");
    drop((first, second));

    let mut third = Detector::load(&path, &options).expect("a third after both were dropped");
    assert_eq!(
        third.detect(&cloud).expect("third runs").detections.len(),
        a.detections.len()
    );

    // The library stays loaded: naming another one in the same process is a clear error.
    let other = tempfile::NamedTempFile::new().unwrap();
    let options = options.with_backend(Backend::Onnxruntime {
        library: Some(other.path().to_path_buf()),
    });
    let message = Detector::load(&path, &options)
        .err()
        .expect("a second library is refused")
        .to_string();
    assert!(message.contains("already loaded from"), "{message}");
}
