//! KITTI's BEV AP against KITTI's own C++ evaluator: [`evaluate_kitti`] on the fixture
//! sets of `tests/devkit/` must give the numbers the devkit printed for them
//! (`expected.tsv`, made by `tools/kitti_devkit/make_fixtures.sh`; the devkit itself is
//! neither committed nor built here).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use pixor_eval::{evaluate_kitti, load_dataset, DatasetPaths, KittiOptions};

/// In percent, as the devkit prints them (six decimals): the numbers must agree to four.
const DEVKIT_TOLERANCE_PERCENT: f64 = 1e-4;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/devkit")
}

/// `SET/PRED` and the six devkit numbers (R11 then R40, easy to hard), per row.
fn expected() -> Vec<(String, [f64; 6])> {
    let path = fixtures().join("expected.tsv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| {
            let fields: Vec<&str> = line.split('\t').collect();
            assert_eq!(fields.len(), 7, "{}: {line:?}", path.display());
            let numbers: Vec<f64> = fields[1..]
                .iter()
                .map(|v| v.parse().unwrap_or_else(|e| panic!("{line:?}: {v:?}: {e}")))
                .collect();
            (fields[0].to_string(), numbers.try_into().unwrap())
        })
        .collect()
}

#[test]
fn every_fixture_set_gives_the_devkits_numbers() {
    let rows = expected();
    let mut failures = Vec::new();
    for (name, devkit) in &rows {
        let (set, pred) = name.split_once('/').expect("SET/PRED");
        let root = fixtures().join(set);
        let dataset = load_dataset(
            &DatasetPaths {
                predictions: root.join(pred),
                ground_truth: root.join("label_2"),
                calib: root.join("calib"),
            },
            &HashMap::new(),
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(dataset.frames_without_predictions.is_empty(), "{name}");
        let result = evaluate_kitti(&dataset.frames, &KittiOptions::default()).unwrap();
        for (k, difficulty) in ["easy", "moderate", "hard"].iter().enumerate() {
            for (table, ours, theirs) in [
                ("R11", result.r11[k], devkit[k]),
                ("R40", result.r40[k], devkit[3 + k]),
            ] {
                let agrees = match ours {
                    Some(ap) => (100.0 * ap - theirs).abs() < DEVKIT_TOLERANCE_PERCENT,
                    // No counted ground truth: the devkit prints 0, pixor eval none.
                    None => result.ground_truth[k] == 0 && theirs == 0.0,
                };
                if !agrees {
                    failures.push(format!(
                        "{name} {table} {difficulty}: pixor {:?}, devkit {theirs:.6}",
                        ours.map(|ap| 100.0 * ap)
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_prediction_folder_has_devkit_numbers() {
    let listed: Vec<String> = expected().into_iter().map(|(name, _)| name).collect();
    let mut found = Vec::new();
    for set in std::fs::read_dir(fixtures()).unwrap() {
        let set = set.unwrap().path();
        if !set.is_dir() {
            continue;
        }
        for sub in std::fs::read_dir(&set).unwrap() {
            let sub = sub.unwrap().file_name().into_string().unwrap();
            if sub.starts_with("pred") {
                found.push(format!(
                    "{}/{sub}",
                    set.file_name().unwrap().to_str().unwrap()
                ));
            }
        }
    }
    found.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    assert_eq!(
        found, sorted,
        "expected.tsv and the prediction folders differ"
    );
    assert!(listed.len() >= 6);
}
