//! Greedy NMS against the shapely reference (tools/nms_reference.py): the kept
//! index lists must be identical, order included.

mod common;

use std::ffi::OsStr;

use common::{clustered_scene, scattered_cars, write_candidates_csv, Rng};
use pixor_geometry::{iou, nms, BevBox};

struct Scene {
    name: &'static str,
    boxes: Vec<BevBox>,
    scores: Vec<f32>,
    thresholds: &'static [f64],
}

fn scenes() -> Vec<Scene> {
    let mut rng = Rng::new(0x0a15_2018);
    let mut scenes = Vec::new();

    let cars = scattered_cars(&mut rng, 30);
    let (boxes, mut scores) = clustered_scene(&mut rng, &cars, 400, 0.5);
    // The score edge cases the order must agree on.
    scores[7] = f32::NAN;
    scores[90] = f32::NAN;
    scores[20] = 0.0;
    scores[21] = -0.0;
    scores[22] = f32::INFINITY;
    scenes.push(Scene {
        name: "random scene",
        boxes,
        scores,
        thresholds: &[0.0, 0.1, 0.3, 0.5, 0.7],
    });

    let car = [BevBox::new(22.0, 4.0, 0.6, 1.7, 4.1)];
    let (boxes, scores) = clustered_scene(&mut rng, &car, 2000, 0.4);
    scenes.push(Scene {
        name: "dense cluster, one car",
        boxes,
        scores,
        thresholds: &[0.0, 0.1, 0.3, 0.5, 0.7],
    });

    // A parking row: three cars side by side, their candidates overlapping each other.
    let row: Vec<BevBox> = (0..3)
        .map(|k| BevBox::new(15.0, -6.0 + 2.0 * k as f64, 1.5, 1.7, 4.3))
        .collect();
    let (boxes, scores) = clustered_scene(&mut rng, &row, 2000, 0.3);
    scenes.push(Scene {
        name: "dense cluster, parking row",
        boxes,
        scores,
        thresholds: &[0.0, 0.1, 0.5],
    });
    scenes
}

#[test]
fn nms_keeps_the_same_indices_as_shapely() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    for (s, scene) in scenes().iter().enumerate() {
        let input =
            write_candidates_csv(&format!("nms-scene-{s}.csv"), &scene.boxes, &scene.scores);
        let mut args: Vec<std::ffi::OsString> = vec![input.clone().into_os_string()];
        for t in scene.thresholds {
            args.push("--threshold".into());
            args.push(format!("{t:?}").into());
        }
        let arg_refs: Vec<&OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let stdout = pixor_testkit::run_tool(&python, "nms_reference.py", &arg_refs);
        let lines: Vec<&str> = stdout.lines().collect();
        assert_eq!(
            lines.len(),
            scene.thresholds.len(),
            "{}: one line per threshold",
            scene.name
        );

        for (&threshold, line) in scene.thresholds.iter().zip(lines) {
            let want: Vec<usize> = line
                .split_whitespace()
                .map(|v| v.parse().unwrap_or_else(|e| panic!("{line:?}: {e}")))
                .collect();
            let got = nms(&scene.boxes, &scene.scores, threshold).unwrap_or_else(|e| panic!("{e}"));
            if let Some(at) = (0..got.len().max(want.len())).find(|&k| got.get(k) != want.get(k)) {
                let describe = |k: Option<&usize>| {
                    k.map(|&i| format!("{i} (score {:?}, {:?})", scene.scores[i], scene.boxes[i]))
                };
                panic!(
                    "{} at threshold {threshold}: kept lists differ at position {at}: rust {:?} shapely {:?}\n  \
                     rust kept {}, shapely kept {}; IoU of the two: {:?}",
                    scene.name,
                    describe(got.get(at)),
                    describe(want.get(at)),
                    got.len(),
                    want.len(),
                    got.get(at).zip(want.get(at)).map(|(&a, &b)| iou(&scene.boxes[a], &scene.boxes[b])),
                );
            }
            eprintln!(
                "{} at threshold {threshold}: {} of {} kept, same as shapely",
                scene.name,
                got.len(),
                scene.boxes.len()
            );
        }
        let _ = std::fs::remove_file(&input);
    }
}
