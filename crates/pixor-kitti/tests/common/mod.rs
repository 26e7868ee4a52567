//! Shared facts and loaders for the tests that read the shared KITTI frames.
#![allow(dead_code)] // each test binary uses a different part

use std::path::PathBuf;

use pixor_kitti::{read_image_sizes, read_labels, read_velodyne, Calib, Label, Point};

/// One row of the table in the shared data's NOTICE.md, typed in as the documented
/// reference (not derived from the files).
pub struct NoticeRow {
    pub frame: &'static str,
    pub full_points: Option<usize>,
    pub reduced_points: Option<usize>,
    pub cars: usize,
}

pub const NOTICE_TABLE: [NoticeRow; 10] = [
    NoticeRow {
        frame: "000000",
        full_points: Some(115_384),
        reduced_points: None,
        cars: 0,
    },
    NoticeRow {
        frame: "000001",
        full_points: Some(120_268),
        reduced_points: None,
        cars: 1,
    },
    NoticeRow {
        frame: "000002",
        full_points: Some(126_891),
        reduced_points: None,
        cars: 1,
    },
    NoticeRow {
        frame: "000003",
        full_points: Some(113_110),
        reduced_points: None,
        cars: 1,
    },
    NoticeRow {
        frame: "000004",
        full_points: Some(115_976),
        reduced_points: None,
        cars: 2,
    },
    NoticeRow {
        frame: "000005",
        full_points: Some(125_086),
        reduced_points: None,
        cars: 0,
    },
    NoticeRow {
        frame: "000008",
        full_points: Some(122_555),
        reduced_points: Some(17_238),
        cars: 6,
    },
    NoticeRow {
        frame: "000076",
        full_points: Some(114_380),
        reduced_points: None,
        cars: 0,
    },
    NoticeRow {
        frame: "000134",
        full_points: None,
        reduced_points: Some(19_097),
        cars: 3,
    },
    NoticeRow {
        frame: "001545",
        full_points: Some(125_604),
        reduced_points: None,
        cars: 6,
    },
];

/// Everything the tests need of one frame.
pub struct Frame {
    pub name: &'static str,
    pub calib: Calib,
    pub labels: Vec<Label>,
    /// The full sweep where there is one, else the camera-view crop.
    pub points: Vec<Point>,
    pub image_size: (u32, u32),
}

pub fn frame_file(sub: &str, frame: &str, ext: &str) -> PathBuf {
    pixor_testkit::kitti_dir()
        .join(sub)
        .join(format!("{frame}.{ext}"))
}

pub fn load_frames() -> Vec<Frame> {
    let sizes = read_image_sizes(&pixor_testkit::kitti_dir().join("image_2_sizes.csv")).unwrap();
    NOTICE_TABLE
        .iter()
        .map(|row| {
            let cloud = if row.full_points.is_some() {
                "velodyne"
            } else {
                "velodyne_reduced"
            };
            Frame {
                name: row.frame,
                calib: Calib::read(&frame_file("calib", row.frame, "txt")).unwrap(),
                labels: read_labels(&frame_file("label_2", row.frame, "txt")).unwrap(),
                points: read_velodyne(&frame_file(cloud, row.frame, "bin")).unwrap(),
                image_size: *sizes
                    .get(row.frame)
                    .unwrap_or_else(|| panic!("{} not in image_2_sizes.csv", row.frame)),
            }
        })
        .collect()
}
