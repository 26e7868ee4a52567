//! The derived graph (sparse first convolutions, convolution units on the runtime's
//! kernels) against tract running the whole exported graph, frame after frame on one
//! Detector: clouds touching every border, shrinking, empty. `sgemm_fallback.rs` runs the
//! same checks with the AVX-512 kernels turned off.

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

use pixor_runtime::{Detector, DetectorOptions};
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

fn detector(model: &Path, plain_graph: bool, threads: usize) -> Detector {
    Detector::load(
        model,
        &DetectorOptions {
            plain_graph,
            score_threshold: Some(0.0),
            threads,
            ..Default::default()
        },
    )
    .unwrap()
}

pub fn check_sequence(model: &Path) {
    check_sequence_on(model, 1);
}

/// As [`check_sequence`], the derived graph on `threads` threads (the stem's writes then
/// split the grid into ranges of unequal length).
pub fn check_sequence_on(model: &Path, threads: usize) {
    let (mut sparse, mut plain) = (detector(model, false, threads), detector(model, true, 1));
    assert_eq!(
        sparse.sparse_stem_layers(),
        2,
        "the golden model starts with two Conv-BN-ReLU units"
    );
    assert_eq!(plain.sparse_stem_layers(), 0);
    assert!(
        sparse.fused_conv_units() > 0,
        "the golden model's bottleneck blocks have 1×1 units"
    );
    assert_eq!(plain.fused_conv_units(), 0);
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
        let (_, ours) = sparse.detect_with_maps(points).unwrap();
        let (_, reference) = plain.detect_with_maps(points).unwrap();
        for (name, a, b) in [
            ("cls", ours.cls(), reference.cls()),
            ("reg", ours.reg(), reference.reg()),
        ] {
            let r = compare_map(name, a, b);
            assert!(r.ok, "{}: frame {frame}: {r:?}", model.display());
        }
    }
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

pub fn golden_model() -> std::path::PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

#[test]
fn the_sparse_stem_also_reads_folded_batch_norms() {
    let dir = tempfile::tempdir().unwrap();
    check_sequence(&export_folded(dir.path()));
}

/// The golden profile exported with BatchNorms folded into the convolutions, in `dir`.
pub fn export_folded(dir: &Path) -> std::path::PathBuf {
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
