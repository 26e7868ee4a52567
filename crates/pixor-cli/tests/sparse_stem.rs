//! The derived graph (sparse first convolutions, convolution units and transposed
//! convolutions on the runtime's kernels) against tract running the whole exported
//! graph, frame after frame on one Detector: clouds touching every border, shrinking,
//! empty; on every kernel path this host runs.

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

use pixor_runtime::{Detector, DetectorOptions, GraphMode, Kernels};
use pixor_verify::compare_map;

/// A small deterministic generator, so the clouds need no dependency.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// `n` points over the golden model's ROI (x 0..12.8, y −6.4..6.4, z −2.5..1), plus
/// points on its four edges and corners, some above and below the height range.
fn cloud(seed: u64, n: usize) -> Vec<[f32; 4]> {
    let mut rng = SplitMix(seed);
    let mut points: Vec<[f32; 4]> = (0..n)
        .map(|_| {
            [
                rng.next() * 12.8,
                rng.next() * 12.8 - 6.4,
                rng.next() * 4.0 - 2.8,
                rng.next(),
            ]
        })
        .collect();
    for &(x, y) in &[
        (0.0, -6.4),
        (12.79, 6.39),
        (0.0, 6.39),
        (12.79, -6.4),
        (6.4, -6.4),
        (6.4, 6.39),
        (0.0, 0.0),
        (12.79, 0.0),
    ] {
        points.push([x, y, -1.0, 0.5]);
    }
    points
}

fn detector(model: &Path, graph: GraphMode, threads: usize, kernels: Kernels) -> Detector {
    let options = DetectorOptions::default()
        .with_graph(graph)
        .with_score_threshold(0.0)
        .with_threads(threads)
        .with_kernels(kernels);
    Detector::load(model, &options).unwrap()
}

/// Every kernel path this host runs; the others recorded as skipped.
fn kernel_paths(check: &str) -> Vec<Kernels> {
    Kernels::PATHS
        .into_iter()
        .filter(|&k| {
            k == Kernels::Portable
                || pixor_testkit::isa_runs_or_skip(check, k.name(), k.runs_here())
        })
        .collect()
}

fn check_sequence(model: &Path) {
    check_sequence_on(model, 1);
}

/// As [`check_sequence`], the derived graph on `threads` threads (the stem's writes then
/// split the grid into ranges of unequal length), on every kernel path.
fn check_sequence_on(model: &Path, threads: usize) {
    let mut plain = detector(model, GraphMode::AsExported, 1, Kernels::Portable);
    assert_eq!(plain.graph_summary(), Default::default(), "nothing derived");
    let mut fused = Vec::new();
    for kernels in kernel_paths("derived graph against the whole graph") {
        let mut derived = detector(model, GraphMode::Optimized, threads, kernels);
        let summary = derived.graph_summary();
        assert_eq!(
            summary.sparse_stem_layers, 2,
            "the golden model starts with two Conv-BN-ReLU units"
        );
        assert!(
            summary.fused_convs > 0,
            "the bottleneck blocks' 1×1 units, {kernels}"
        );
        assert_eq!(
            summary.fused_deconvs, 2,
            "the FPN's two upsamplings, {kernels}"
        );
        fused.push((kernels, summary.fused_convs));
        // Dense, then sparser, then nothing, then dense again: every frame must put back
        // exactly what the one before changed.
        for (frame, points) in [
            cloud(1, 3000),
            cloud(2, 40),
            Vec::new(),
            cloud(3, 800),
            cloud(3, 800),
        ]
        .iter()
        .enumerate()
        {
            let (_, ours) = derived.detect_with_maps(points).unwrap();
            let (_, reference) = plain.detect_with_maps(points).unwrap();
            for (name, a, b) in [
                ("cls", ours.cls(), reference.cls()),
                ("reg", ours.reg(), reference.reg()),
            ] {
                let r = compare_map(name, a, b);
                assert!(r.ok, "{}: {kernels}, frame {frame}: {r:?}", model.display());
            }
        }
    }
    // Every path runs every unit on the runtime's kernels: the same units everywhere.
    assert!(fused.iter().all(|&(_, n)| n == fused[0].1), "{fused:?}");
}

#[test]
fn the_sparse_stem_computes_what_the_whole_graph_computes() {
    check_sequence(&golden_model());
}

#[test]
fn the_sparse_stem_computes_the_same_on_three_threads() {
    // 128 × 128 cells in 12 ranges: none of them a whole number of rows.
    check_sequence_on(&golden_model(), 3);
}

fn golden_model() -> std::path::PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

#[test]
fn the_sparse_stem_also_reads_folded_batch_norms() {
    let dir = tempfile::tempdir().unwrap();
    check_sequence(&export_folded(dir.path()));
}

/// The golden profile exported with BatchNorms folded into the convolutions, in `dir`.
fn export_folded(dir: &Path) -> std::path::PathBuf {
    let (profile, out) = (
        pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.toml"),
        dir.join("folded.onnx"),
    );
    let o = Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args([
            OsStr::new("export"),
            "--config".as_ref(),
            profile.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ])
        .args(["--seed", "5", "--random-bn-stats", "6", "--fold-bn"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}
