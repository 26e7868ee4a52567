//! Bad files give one-line errors that name the file and the reason.

mod common;

use std::path::{Path, PathBuf};

use common::frame_file;
use pixor_kitti::{read_labels, read_velodyne, Calib, KittiError};

/// A fresh directory under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("pixor-kitti-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn write(&self, file: &str, contents: impl AsRef<[u8]>) -> PathBuf {
        let path = self.0.join(file);
        std::fs::write(&path, contents).unwrap();
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn assert_names(err: &KittiError, path: &Path, reasons: &[&str]) {
    let text = err.to_string();
    assert!(!text.contains('\n'), "not one line: {text}");
    assert!(
        text.contains(&path.display().to_string()),
        "no path in: {text}"
    );
    for reason in reasons {
        assert!(text.contains(reason), "no `{reason}` in: {text}");
    }
}

const GOOD_LABEL: &str =
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57";

#[test]
fn label_with_wrong_field_count() {
    let dir = TempDir::new("label-count");
    let short: Vec<&str> = GOOD_LABEL.split(' ').take(14).collect();
    let path = dir.write(
        "short.txt",
        format!("{GOOD_LABEL}\n\n{}\n", short.join(" ")),
    );
    let err = read_labels(&path).unwrap_err();
    assert_names(&err, &path, &[":3:", "14 fields", "expected 15"]);
}

#[test]
fn label_with_a_non_number() {
    let dir = TempDir::new("label-number");
    let path = dir.write("bad.txt", GOOD_LABEL.replace("58.49", "5B.49"));
    let err = read_labels(&path).unwrap_err();
    assert_names(
        &err,
        &path,
        &[":1:", "location.z", "`5B.49`", "not a number"],
    );
}

#[test]
fn label_round_trip_keeps_two_decimals_and_the_score() {
    let label = pixor_kitti::Label {
        kind: "Car".into(),
        truncated: 0.1234,
        occluded: 3,
        alpha: -3.1234,
        bbox: [0.0, 181.549, 1241.0, 374.0],
        h: 1.56,
        w: 1.6049,
        l: 3.9,
        location: [-16.531, 2.3949, 58.4951],
        rotation_y: 1.4567,
        score: Some(0.123_456_789),
    };
    let line = label.to_line();
    let back = pixor_kitti::Label::parse_line(&line, Path::new("mem"), 1).unwrap();
    // Written with 2 decimals (score 6), so read back within half a unit of the last.
    let fields = |l: &pixor_kitti::Label| {
        let mut v = vec![l.truncated, l.alpha, l.h, l.w, l.l, l.rotation_y];
        v.extend(l.bbox);
        v.extend(l.location);
        v
    };
    for (got, want) in fields(&back).iter().zip(fields(&label)) {
        assert!(
            (got - want).abs() <= 0.005 + 1e-12,
            "{line}: {got} vs {want}"
        );
    }
    assert!(
        (back.score.unwrap() - 0.123_456_789).abs() <= 5e-7 + 1e-12,
        "{line}"
    );
    assert_eq!((back.kind.as_str(), back.occluded), ("Car", 3));
    assert_eq!(line.split_whitespace().count(), 16);
}

fn real_calib_text() -> String {
    std::fs::read_to_string(frame_file("calib", "000001", "txt")).unwrap()
}

#[test]
fn calib_without_tr_velo_to_cam() {
    let dir = TempDir::new("calib-missing");
    let original = real_calib_text();
    let text: Vec<&str> = original
        .lines()
        .filter(|l| !l.starts_with("Tr_velo_to_cam"))
        .collect();
    let path = dir.write("calib.txt", text.join("\n"));
    let err = Calib::read(&path).unwrap_err();
    assert_names(&err, &path, &["Tr_velo_to_cam", "missing"]);
}

#[test]
fn calib_row_with_eleven_numbers() {
    let dir = TempDir::new("calib-count");
    let text: Vec<String> = real_calib_text()
        .lines()
        .map(|l| match l.strip_prefix("P2:") {
            Some(values) => format!(
                "P2:{}",
                values
                    .split_whitespace()
                    .take(11)
                    .map(|v| format!(" {v}"))
                    .collect::<String>()
            ),
            None => l.to_string(),
        })
        .collect();
    let path = dir.write("calib.txt", text.join("\n"));
    let err = Calib::read(&path).unwrap_err();
    assert_names(&err, &path, &["`P2`", "expected 12 values, found 11"]);
}

#[test]
fn calib_with_a_non_number() {
    let dir = TempDir::new("calib-number");
    let path = dir.write("calib.txt", real_calib_text().replacen("9.999", "9.9q9", 1));
    let err = Calib::read(&path).unwrap_err();
    assert_names(
        &err,
        &path,
        &["`R0_rect`", "value 1 of 9", "`9.9q9", "not a number"],
    );
}

#[test]
fn velodyne_of_seventeen_bytes() {
    let dir = TempDir::new("velodyne-size");
    let path = dir.write("cut.bin", [0u8; 17]);
    let err = read_velodyne(&path).unwrap_err();
    assert_names(&err, &path, &["17 bytes", "not a multiple of 16"]);
}

#[test]
fn missing_files_name_the_os_reason() {
    let dir = TempDir::new("missing");
    let path = dir.0.join("absent.bin");
    let os_reason = std::fs::read(&path).unwrap_err().to_string();
    assert_names(&read_velodyne(&path).unwrap_err(), &path, &[&os_reason]);
    assert_names(&Calib::read(&path).unwrap_err(), &path, &[&os_reason]);
    assert_names(&read_labels(&path).unwrap_err(), &path, &[&os_reason]);
    assert_names(
        &pixor_kitti::read_image_sizes(&path).unwrap_err(),
        &path,
        &[&os_reason],
    );
}
