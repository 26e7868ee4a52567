//! `pixor eval` on the shared KITTI labels: predictions made here from the labels
//! themselves (perfect, every second car, none), expected APs counted here from the
//! labels, independently of the evaluator.
mod eval_support;

use std::ffi::OsStr;
use std::path::Path;

use eval_support::{eval, frames, one_line_error, pixor, write_predictions, Format};
use serde_json::Value;

/// APs are ratios of small counts.
const AP_TOLERANCE: f64 = 1e-9;
/// The paper configuration's ROI and range bins.
const ROI_X: [f64; 2] = [0.0, 70.0];
const ROI_Y: [f64; 2] = [-40.0, 40.0];
const BINS: [(&str, f64, f64); 4] = [
    ("0-30", 0.0, 30.0),
    ("30-50", 30.0, 50.0),
    ("50-70", 50.0, 70.0),
    ("0-70", 0.0, 70.0),
];
/// KITTI difficulties: name, min 2D height, max occlusion, max truncation.
const DIFFICULTIES: [(&str, f64, i32, f64); 3] = [
    ("easy", 40.0, 0, 0.15),
    ("moderate", 25.0, 1, 0.3),
    ("hard", 25.0, 2, 0.5),
];

/// Expected paper APs (per bin) and KITTI R40/R11 (per difficulty) when the Cars
/// `found` accepts are detected with precision 1, counted straight from the labels.
struct Expected {
    paper: Vec<Option<f64>>,
    r40: Vec<f64>,
    r11: Vec<f64>,
}

fn expected(found: impl Fn(usize) -> bool) -> Expected {
    let mut bins = [(0usize, 0usize); 4];
    let mut difficulties = [(0usize, 0usize); 3];
    let mut index = 0;
    for frame in frames() {
        for label in frame.labels.iter().filter(|l| l.kind == "Car") {
            let is_found = found(index);
            index += 1;
            let b = frame.calib.label_to_lidar(label);
            let in_roi =
                (ROI_X[0]..=ROI_X[1]).contains(&b.x) && (ROI_Y[0]..=ROI_Y[1]).contains(&b.y);
            let in_image = frame
                .calib
                .project_rect(frame.calib.velo_to_rect([b.x, b.y, b.z]))
                .is_some_and(|[u, v]| {
                    (0.0..frame.size.0 as f64).contains(&u)
                        && (0.0..frame.size.1 as f64).contains(&v)
                });
            for (k, (_, min, max)) in BINS.iter().enumerate() {
                if in_roi && in_image && (*min..*max).contains(&b.x.hypot(b.y)) {
                    bins[k].0 += 1;
                    bins[k].1 += usize::from(is_found);
                }
            }
            for (k, (_, min_height, max_occlusion, max_truncation)) in
                DIFFICULTIES.iter().enumerate()
            {
                let height = label.bbox[3] - label.bbox[1];
                if label.occluded <= *max_occlusion
                    && label.truncated <= *max_truncation
                    && height >= *min_height
                {
                    difficulties[k].0 += 1;
                    difficulties[k].1 += usize::from(is_found);
                }
            }
        }
    }
    for (n, _) in difficulties {
        assert!(
            (1..41).contains(&n),
            "the shared frames give {n} ground truths; R11 and R40 below assume 1..=40"
        );
    }
    Expected {
        paper: bins
            .iter()
            .map(|&(n, f)| (n > 0).then(|| f as f64 / n as f64))
            .collect(),
        // The devkit's getThresholds with fewer than 41 ground truths: each of the f true
        // positives takes one of the 41 recall samples, in order (nearest-recall steps of
        // 1/n exceed the samples' 1/40), and precision is 1 there, 0 after. R40 counts
        // samples 1..=40, R11 samples 0, 4, ..., 40.
        r40: difficulties
            .iter()
            .map(|&(_, f)| f.saturating_sub(1) as f64 / 40.0)
            .collect(),
        r11: difficulties
            .iter()
            .map(|&(_, f)| f.div_ceil(4) as f64 / 11.0)
            .collect(),
    }
}

fn check(report: &Value, want: &Expected, with_kitti: bool, what: &str) {
    for ((bin, _, _), expected) in BINS.iter().zip(&want.paper) {
        let got = report["ap_0.7"][bin].as_f64();
        match (got, expected) {
            (Some(g), Some(e)) => assert!(
                (g - e).abs() < AP_TOLERANCE,
                "{what}: AP 0.7 {bin} = {g}, expected {e}"
            ),
            (None, None) => {}
            _ => panic!("{what}: AP 0.7 {bin} = {got:?}, expected {expected:?}"),
        }
    }
    if !with_kitti {
        return;
    }
    for (k, (difficulty, ..)) in DIFFICULTIES.iter().enumerate() {
        let r40 = report["kitti_bev"]["r40"][difficulty].as_f64().unwrap();
        assert!(
            (r40 - want.r40[k]).abs() < AP_TOLERANCE,
            "{what}: R40 {difficulty} = {r40}, expected {}",
            want.r40[k]
        );
        let r11 = report["kitti_bev"]["r11"][difficulty].as_f64().unwrap();
        assert!(
            (r11 - want.r11[k]).abs() < AP_TOLERANCE,
            "{what}: R11 {difficulty} = {r11}, expected {}",
            want.r11[k]
        );
    }
}

#[test]
fn perfect_predictions_score_one_on_the_papers_metric() {
    let dir = tempfile::tempdir().unwrap();
    for (format, sub) in [(Format::Kitti, "kitti"), (Format::Json, "json")] {
        let pred = dir.path().join(sub);
        write_predictions(&pred, format, |_| true);
        let (_, report) = eval(&pred, &[]);
        let want = expected(|_| true);
        assert!(want.paper.iter().flatten().all(|&ap| ap == 1.0));
        // KITTI's figures of a perfect set this small are below 1 (the devkit's rule).
        assert!(want.r40.iter().all(|&ap| ap < 1.0));
        check(&report, &want, format == Format::Kitti, sub);
        for (bin, ..) in BINS {
            if let Some(avg) = report["ap_avg"][bin].as_f64() {
                assert!(
                    (avg - 1.0).abs() < AP_TOLERANCE,
                    "{sub}: AP_avg {bin} = {avg}"
                );
            }
        }
    }
}

#[test]
fn every_second_car_scores_the_found_fraction() {
    let dir = tempfile::tempdir().unwrap();
    for (format, sub) in [(Format::Kitti, "kitti"), (Format::Json, "json")] {
        let pred = dir.path().join(sub);
        write_predictions(&pred, format, |i| i % 2 == 0);
        let (_, report) = eval(&pred, &[]);
        let want = expected(|i| i % 2 == 0);
        assert!(
            want.paper.iter().flatten().any(|&ap| ap > 0.0 && ap < 1.0),
            "a real partial case"
        );
        check(&report, &want, format == Format::Kitti, sub);
    }
}

#[test]
fn no_predictions_score_zero() {
    let dir = tempfile::tempdir().unwrap();
    // An empty folder (every frame said to have no prediction file) and empty files.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let (table, report) = eval(&empty, &[]);
    assert!(
        table.contains("had no prediction file and count as no detections"),
        "{table}"
    );
    assert_eq!(
        report["frames_without_predictions"]
            .as_array()
            .unwrap()
            .len(),
        frames().len()
    );
    let files = dir.path().join("files");
    write_predictions(&files, Format::Json, |_| false);
    let (_, from_files) = eval(&files, &[]);
    assert!(from_files["frames_without_predictions"]
        .as_array()
        .unwrap()
        .is_empty());
    for report in [&report, &from_files] {
        check(report, &expected(|_| false), true, "none");
        for table in ["r11", "r40"] {
            for difficulty in ["easy", "moderate", "hard"] {
                assert_eq!(report["kitti_bev"][table][difficulty].as_f64(), Some(0.0));
            }
        }
    }
}

#[test]
fn table_json_and_plot_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let pred = dir.path().join("pred");
    write_predictions(&pred, Format::Json, |i| i % 3 != 1);
    let plot = dir.path().join("pr.png");
    let (table, report) = eval(
        &pred,
        &[
            "--plot".as_ref(),
            plot.as_os_str(),
            "--plot-size".as_ref(),
            "800x600".as_ref(),
        ],
    );
    for needle in [
        "AP @ IoU 0.7",
        "AP_avg 0.5:0.95",
        "0-30",
        "50-70",
        "KITTI official BEV AP",
        "Moderate",
        "AP R40",
    ] {
        assert!(table.contains(needle), "{needle:?} not in\n{table}");
    }
    assert_eq!(report["frames"].as_u64(), Some(frames().len() as u64));
    for key in ["ap_0.7", "ap_avg"] {
        for (bin, ..) in BINS {
            assert!(report[key].get(bin).is_some(), "{key}.{bin} missing");
        }
    }
    let image = image::open(&plot).unwrap();
    assert_eq!((image.width(), image.height()), (800, 600));
}

#[test]
fn bad_inputs_are_one_line_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let kitti = pixor_testkit::kitti_dir();
    let run = |pred: &Path, gt: &Path| {
        pixor(&[
            OsStr::new("eval"),
            "--pred".as_ref(),
            pred.as_os_str(),
            "--gt".as_ref(),
            gt.as_os_str(),
            "--calib".as_ref(),
            kitti.join("calib").as_os_str(),
        ])
    };
    let broken = dir.path().join("broken");
    write_predictions(&broken, Format::Json, |_| true);
    std::fs::write(broken.join("000001.json"), "[{\"x\": 1.0,").unwrap();
    one_line_error(
        &run(&broken, &kitti.join("label_2")),
        &["000001.json", "not a JSON array"],
    );

    let orphan = dir.path().join("orphan");
    write_predictions(&orphan, Format::Json, |_| true);
    std::fs::write(orphan.join("999999.json"), "[]").unwrap();
    one_line_error(
        &run(&orphan, &kitti.join("label_2")),
        &["no ground truth", "999999"],
    );

    let bad_gt = dir.path().join("label_2");
    std::fs::create_dir(&bad_gt).unwrap();
    std::fs::write(bad_gt.join("000001.txt"), "Car 0.0 0 x\n").unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    one_line_error(&run(&empty, &bad_gt), &["label_2/000001.txt", "fields"]);

    one_line_error(
        &run(&dir.path().join("nowhere"), &kitti.join("label_2")),
        &["nowhere", "--pred"],
    );
}

/// KITTI's devkit on `kitti-extra/devkit-check/pred` (that folder's README.md: its C++
/// evaluator built with Boost, run on these files), in percent: R11 then R40, easy to hard.
const DEVKIT_CHECK: [f64; 6] = [
    20.247934, 37.365431, 44.787755, 14.715909, 35.139957, 42.890045,
];
/// The devkit prints six decimals; `pixor eval` must agree to four.
const DEVKIT_TOLERANCE_PERCENT: f64 = 1e-4;

#[test]
fn the_devkit_check_set_gives_the_devkits_numbers() {
    let extra = pixor_testkit::kitti_extra_dir();
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let mut args: Vec<std::ffi::OsString> = vec!["eval".into()];
    for (flag, path) in [
        ("--pred", "devkit-check/pred"),
        ("--gt", "label_2"),
        ("--calib", "calib"),
        ("--image-sizes", "image_2_sizes.csv"),
    ] {
        args.push(flag.into());
        args.push(extra.join(path).into());
    }
    args.push("--json".into());
    args.push(json.clone().into());
    let out = pixor(&args);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for (t, (key, row)) in [("r11", "AP R11"), ("r40", "AP R40")].iter().enumerate() {
        let printed: Vec<&str> = table
            .lines()
            .find_map(|l| l.strip_prefix(row))
            .unwrap_or_else(|| panic!("no {row} row in\n{table}"))
            .split_whitespace()
            .collect();
        for (k, (difficulty, ..)) in DIFFICULTIES.iter().enumerate() {
            let devkit = DEVKIT_CHECK[3 * t + k];
            let ours = 100.0 * report["kitti_bev"][key][difficulty].as_f64().unwrap();
            assert!(
                (ours - devkit).abs() < DEVKIT_TOLERANCE_PERCENT,
                "{row} {difficulty}: pixor {ours}, devkit {devkit}"
            );
            assert_eq!(printed[k], format!("{devkit:.2}"), "{row} {difficulty}");
        }
    }
}
