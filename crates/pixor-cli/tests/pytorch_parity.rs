//! PyTorch parity of the philip-huang profile: torch's weights through `pixor export`,
//! run by tract, against torch's own outputs. No Python needed.
//!
//! `tests/golden/pixor-ph-torch.safetensors` is the state dict of a PyTorch statement of
//! philip-huang/PIXOR (`tools/torch_pixor_ph.py`) with random weights and BatchNorm
//! statistics, written by `safetensors.torch.save_file`; `pixor-ph-torch.npz` holds its
//! input and torch's `cls` and `reg`. Matching them shows that a checkpoint trained with
//! that code deploys unchanged: same parameter names, layouts and layer semantics.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ndarray_npy::NpzReader;
use pixor_runtime::{Detector, DetectorOptions, GraphMode};

/// |tract − torch| ≤ ATOL + RTOL × max|torch|, per output.
///
/// Both sides compute in float32 with different summation orders, through 64 BatchNorms
/// and 18 residual units. torch's float32 outputs differ from the same network in float64
/// by 6.5e-6 (cls, scale 0.98) and 3.9e-5 (reg, scale 5.1), i.e. ~7e-6 of the scale
/// (printed by tools/torch_pixor_ph.py); two float32 evaluations may differ by about
/// twice that, and tract measured 7.6e-6 (cls) and 5.0e-5 (reg; 4.5e-5 folded), about
/// 1e-5 of the scale. RTOL leaves a factor of 5 over that; an architectural difference
/// (a ReLU more or less, the stride on the other conv, BN epsilon 1e-3) moves outputs
/// by 0.03 to 1 of the scale. ATOL only guards outputs that are exactly zero.
const RTOL: f32 = 5e-5;
const ATOL: f32 = 1e-6;

/// The one line of the real profile that the small-ROI copy changes.
const REAL_ROI: &str = "roi = { x = [0.0, 70.0], y = [-40.0, 40.0], z = [-2.5, 1.0] }";
const SMALL_ROI: &str = "roi = { x = [0.0, 6.0], y = [-3.2, 3.2], z = [-2.5, 1.0] }";

fn golden(name: &str) -> PathBuf {
    pixor_testkit::workspace_root()
        .join("tests/golden")
        .join(name)
}

fn pixor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .output()
        .unwrap()
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

struct TorchRun {
    bev: ndarray::ArrayD<f32>,
    cls: ndarray::ArrayD<f32>,
    reg: ndarray::ArrayD<f32>,
}

fn torch_run() -> TorchRun {
    let mut npz = NpzReader::new(File::open(golden("pixor-ph-torch.npz")).unwrap()).unwrap();
    TorchRun {
        bev: npz.by_name("bev").unwrap(),
        cls: npz.by_name("cls").unwrap(),
        reg: npz.by_name("reg").unwrap(),
    }
}

/// `pixor export --config <small PH profile> --weights <torch's file>` plus `extra`.
fn export_torch_weights(config: &Path, weights: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "export",
        "--config",
        path_str(config),
        "--weights",
        path_str(weights),
        "--out",
        path_str(out),
    ];
    args.extend_from_slice(extra);
    pixor(&args)
}

fn export_ok(config: &Path, out: &Path, extra: &[&str]) {
    let o = export_torch_weights(config, &golden("pixor-ph-torch.safetensors"), out, extra);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
}

/// The runtime's (cls, reg) on `bev` on tract, the graph run as `graph` says.
fn run_runtime(model: &Path, bev: &ndarray::ArrayD<f32>, graph: GraphMode) -> (Vec<f32>, Vec<f32>) {
    let options = DetectorOptions::default().with_graph(graph);
    let mut detector = Detector::load(model, &options).unwrap();
    assert_eq!(
        detector.config().input_shape.as_slice(),
        bev.shape(),
        "the profile's input is not the bundle's input"
    );
    let out = detector.run_network(bev.as_slice().unwrap()).unwrap();
    (out.cls().to_vec(), out.reg().to_vec())
}

/// tract's (cls, reg) on `bev`, the exported graph as it is.
fn run_tract(model: &Path, bev: &ndarray::ArrayD<f32>) -> (Vec<f32>, Vec<f32>) {
    run_runtime(model, bev, GraphMode::AsExported)
}

/// (max |ours − torch|, max |torch|).
fn max_difference(ours: &[f32], torch: &ndarray::ArrayD<f32>) -> (f32, f32) {
    let torch = torch.as_slice().unwrap();
    assert_eq!(ours.len(), torch.len());
    let scale = torch.iter().map(|v| v.abs()).fold(0f32, f32::max);
    let diff = ours
        .iter()
        .zip(torch)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    (diff, scale)
}

/// Both the exported graph on tract and the runtime's optimized path (its own
/// kernels, the best this CPU has) match PyTorch.
fn assert_matches_torch(what: &str, model: &Path) {
    let t = torch_run();
    for graph in [GraphMode::AsExported, GraphMode::Optimized] {
        let (cls, reg) = run_runtime(model, &t.bev, graph);
        for (name, ours, reference) in [("cls", &cls, &t.cls), ("reg", &reg, &t.reg)] {
            let (diff, scale) = max_difference(ours, reference);
            eprintln!(
                "{what} {name} ({graph:?}): max |ours - torch| {diff:.3e} at scale {scale:.3}"
            );
            assert!(
                diff <= ATOL + RTOL * scale,
                "{what} {name} ({graph:?}): max |ours - torch| {diff} at scale {scale}"
            );
        }
    }
}

fn batch_norm_count(model: &Path) -> u64 {
    let o = pixor(&["inspect", path_str(model), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    report["op_counts"]["BatchNormalization"]
        .as_u64()
        .unwrap_or(0)
}

/// The safetensors header as JSON and the bytes after it.
fn split_safetensors(bytes: &[u8]) -> (serde_json::Map<String, serde_json::Value>, &[u8]) {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    (header, &bytes[8 + n..])
}

fn join_safetensors(header: &serde_json::Map<String, serde_json::Value>, data: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(header).unwrap();
    // The format pads the header with spaces to keep the data 8-byte aligned.
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut out = (json.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&json);
    out.extend_from_slice(data);
    out
}

#[test]
fn the_small_profile_is_the_real_ph_profile_but_for_its_roi() {
    let settings = |text: &str| -> Vec<String> {
        text.lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(String::from)
            .collect()
    };
    let real =
        std::fs::read_to_string(pixor_testkit::workspace_root().join("models/pixor-ph-kitti.toml"))
            .unwrap();
    assert!(
        real.contains(REAL_ROI),
        "models/pixor-ph-kitti.toml no longer has the ROI {REAL_ROI}"
    );
    let small = std::fs::read_to_string(golden("pixor-ph-torch.toml")).unwrap();
    assert_eq!(
        settings(&small),
        settings(&real.replace(REAL_ROI, SMALL_ROI)),
        "tests/golden/pixor-ph-torch.toml drifted from models/pixor-ph-kitti.toml; \
         copy it again and regenerate the bundle with tools/torch_pixor_ph.py"
    );
}

#[test]
fn torch_weights_export_unchanged_and_compute_what_torch_computes() {
    let weights = std::fs::read(golden("pixor-ph-torch.safetensors")).unwrap();
    let (header, _) = split_safetensors(&weights);
    // The file is torch's own, int64 BatchNorm counters included.
    let dtypes: std::collections::BTreeSet<_> = header
        .values()
        .filter_map(|v| v["dtype"].as_str())
        .collect();
    assert_eq!(dtypes, ["F32", "I64"].into(), "dtypes torch wrote");
    let counters = header
        .iter()
        .filter(|(k, v)| k.ends_with(".num_batches_tracked") && v["dtype"] == "I64")
        .count();
    assert_eq!(
        counters, 64,
        "I64 num_batches_tracked entries, one per BatchNorm2d"
    );

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ph.onnx");
    export_ok(&golden("pixor-ph-torch.toml"), &out, &[]);
    assert_eq!(
        batch_norm_count(&out) as usize,
        counters,
        "one BatchNormalization per torch BatchNorm2d"
    );
    assert_matches_torch("unfolded", &out);
}

#[test]
fn folded_batch_norms_still_compute_what_torch_computes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ph-folded.onnx");
    export_ok(&golden("pixor-ph-torch.toml"), &out, &["--fold-bn"]);
    assert_eq!(
        batch_norm_count(&out),
        0,
        "--fold-bn left BatchNormalization nodes"
    );
    assert_matches_torch("folded", &out);
}

/// The comparison separates architectures that share every parameter name and shape:
/// the paper's header (a ReLU after each BN) on the same weights is far outside it.
#[test]
fn a_header_with_relus_is_told_apart_from_torchs() {
    let dir = tempfile::tempdir().unwrap();
    let small = std::fs::read_to_string(golden("pixor-ph-torch.toml")).unwrap();
    assert!(small.contains("relu = false"));
    let config = dir.path().join("ph-relu.toml");
    std::fs::write(&config, small.replace("relu = false", "relu = true")).unwrap();
    let out = dir.path().join("ph-relu.onnx");
    export_ok(&config, &out, &[]);
    let t = torch_run();
    let (_, reg) = run_tract(&out, &t.bev);
    let (diff, scale) = max_difference(&reg, &t.reg);
    assert!(
        diff > 100.0 * (ATOL + RTOL * scale),
        "header ReLUs moved reg by only {diff} at scale {scale}"
    );
}

#[test]
fn a_tensor_of_the_wrong_shape_is_refused_by_name() {
    let bytes = std::fs::read(golden("pixor-ph-torch.safetensors")).unwrap();
    let (mut header, data) = split_safetensors(&bytes);
    // Same element count, so the file stays a valid safetensors file: only the shape lies.
    assert_eq!(
        header["header.reghead.weight"]["shape"],
        serde_json::json!([6, 96, 3, 3])
    );
    header["header.reghead.weight"]["shape"] = serde_json::json!([6, 96, 9, 1]);
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.safetensors");
    std::fs::write(&corrupt, join_safetensors(&header, data)).unwrap();
    let out = dir.path().join("never.onnx");

    let o = export_torch_weights(&golden("pixor-ph-torch.toml"), &corrupt, &out, &[]);
    let err = stderr(&o);
    assert!(!o.status.success(), "a corrupted tensor was accepted");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for needle in [
        "corrupt.safetensors",
        "header.reghead.weight",
        "[6, 96, 9, 1]",
        "[6, 96, 3, 3]",
    ] {
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    assert!(!out.exists(), "a refused export wrote {}", out.display());
}
