//! Checks a model on tract against onnxruntime from Rust: the same sweep through both
//! backends, the output maps and the kept boxes compared as `pixor verify` compares them
//! (`pixor_verify`'s checks and tolerances).
//!
//! ```text
//! cargo run --release -p pixor-runtime --features ort --example cross_runtime -- \
//!     models/pixor-sim.onnx tests/data/sample.bin .venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.32.0
//! ```
//!
//! Exits with status 0 when both stages pass, 1 otherwise.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pixor_runtime::{Backend, Candidate, Detection, Detector, DetectorOptions};
use pixor_verify::{compare_detections, compare_map, BoxSets, Decisions, ScoredBox};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, sweep, library] = args.as_slice() else {
        eprintln!("usage: cross_runtime MODEL.onnx SWEEP.bin LIBONNXRUNTIME.so");
        return ExitCode::from(2);
    };
    match run(Path::new(model), Path::new(sweep), PathBuf::from(library)) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("cross_runtime: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(model: &Path, sweep: &Path, library: PathBuf) -> Result<bool, Box<dyn std::error::Error>> {
    let points = pixor_kitti::read_velodyne(sweep)?;
    let tract_options = DetectorOptions::default();
    let ort_options = DetectorOptions::default().with_backend(Backend::Onnxruntime {
        library: Some(library),
    });
    let mut tract = Detector::load(model, &tract_options)?;
    let mut ort = Detector::load(model, &ort_options)?;
    let (ours, our_maps) = tract.detect_with_maps(&points)?;
    let (theirs, their_maps) = ort.detect_with_maps(&points)?;
    let mut agree = true;
    for (name, a, b) in [
        ("cls", our_maps.cls(), their_maps.cls()),
        ("reg", our_maps.reg(), their_maps.reg()),
    ] {
        // |tract − onnxruntime| ≤ 1e-5 + 1e-4 × max|onnxruntime|, as `pixor verify` checks.
        let report = compare_map(name, a, b);
        let verdict = if report.ok { "ok" } else { "FAIL" };
        println!(
            "{name}: max |tract - onnxruntime| {:.2e}: {verdict}",
            report.max_abs_diff
        );
        agree &= report.ok;
    }
    // Boxes one to one; a box on one side only passes where a near-tie explains it.
    let kept = |d: &[Detection]| -> Vec<ScoredBox> {
        d.iter()
            .map(|d| ScoredBox::new(d.bev_box(), d.score as f64))
            .collect()
    };
    let candidates = |c: &[Candidate]| -> Vec<ScoredBox> {
        c.iter()
            .map(|c| ScoredBox::new(c.bbox, c.score as f64))
            .collect()
    };
    let (ours_kept, theirs_kept) = (kept(&ours.detections), kept(&theirs.detections));
    let (ours_candidates, theirs_candidates) = (
        candidates(tract.last_candidates()),
        candidates(ort.last_candidates()),
    );
    let decisions = Decisions {
        score_threshold: tract.score_threshold() as f64,
        nms_iou: tract.nms_iou(),
        pre_nms_top_k: tract.config().pre_nms_top_k,
    };
    let boxes = compare_detections(
        BoxSets {
            kept: &ours_kept,
            candidates: &ours_candidates,
        },
        BoxSets {
            kept: &theirs_kept,
            candidates: &theirs_candidates,
        },
        &decisions,
    );
    println!(
        "boxes: tract {}, onnxruntime {}, {} matched ({} ambiguous): {} ({} kernels on tract)",
        boxes.ours,
        boxes.reference,
        boxes.matched,
        boxes.ambiguous_ours + boxes.ambiguous_reference,
        if boxes.ok { "ok" } else { "FAIL" },
        tract.kernels()
    );
    Ok(agree && boxes.ok)
}
