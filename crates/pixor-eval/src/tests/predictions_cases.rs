//! Reading predictions: both formats, and errors that name the file and the reason.

use std::path::Path;

use super::camera;
use crate::read_predictions;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn json_and_kitti_files_give_the_same_lidar_box() {
    let dir = tempfile::tempdir().unwrap();
    let json = write(
        dir.path(),
        "a.json",
        r#"[{"x": 12.0, "y": -3.0, "yaw": 0.4, "w": 1.7, "l": 4.1, "score": 0.8}]"#,
    );
    let from_json = read_predictions(&json, None).unwrap();
    assert_eq!(from_json.len(), 1);
    let p = &from_json[0];
    assert_eq!(
        (p.bev.x, p.bev.y, p.bev.yaw, p.bev.w, p.bev.l, p.score),
        (12.0, -3.0, 0.4, 1.7, 4.1, 0.8)
    );
    assert_eq!(p.kind, "Car");
    let label = camera()
        .lidar_to_label(&p.lidar, "Car", Some(0.8), (2000, 600))
        .unwrap();
    let txt = write(dir.path(), "a.txt", &(label.to_line() + "\n"));
    let from_txt = read_predictions(&txt, Some(&camera())).unwrap();
    // The label file rounds to 2 decimals (angles, sizes) and the score to 6.
    let q = &from_txt[0];
    for (got, want) in [
        (q.bev.x, 12.0),
        (q.bev.y, -3.0),
        (q.bev.yaw, 0.4),
        (q.bev.w, 1.7),
        (q.bev.l, 4.1),
    ] {
        assert!((got - want).abs() < 0.01, "{got} vs {want}");
    }
    assert!((q.score - 0.8).abs() < 1e-6 && q.label.is_some());
}

#[test]
fn bad_files_name_the_file_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("broken.json", "[{\"x\": 1.0}]", "missing field"),
        (
            "nan.json",
            r#"[{"x": 1.0, "y": 0, "yaw": 0, "w": -1, "l": 4, "score": 0.5}]"#,
            "non-negative",
        ),
        (
            "short.txt",
            "Car 0 0 0 1 2 3 4 1.5 1.6 3.9 1 1.5 10 0\n",
            "no score",
        ),
        ("words.txt", "Car zero\n", "fields"),
        ("a.png", "", "unknown extension"),
    ];
    for (name, text, reason) in cases {
        let path = write(dir.path(), name, text);
        let err = read_predictions(&path, Some(&camera()))
            .unwrap_err()
            .to_string();
        assert!(err.contains(name) && err.contains(reason), "{name}: {err}");
        assert!(!err.contains('\n'), "one line: {err}");
    }
    let txt = write(dir.path(), "needs_calib.txt", "");
    let err = read_predictions(&txt, None).unwrap_err().to_string();
    assert!(
        err.contains("needs_calib.txt") && err.contains("calib"),
        "{err}"
    );
    let err = read_predictions(&dir.path().join("missing.json"), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("missing.json") && err.contains("cannot read"),
        "{err}"
    );
}
