//! Golden bundle: the runtime against onnxruntime's recorded outputs, no Python needed.
//!
//! `tests/golden/pixor-tiny.npz` holds a fixed input and onnxruntime's outputs on
//! `tests/golden/pixor-tiny.onnx` (both written by `tools/make_golden.sh`). A runtime
//! upgrade that changes what tract computes fails the first test; a change of the
//! runtime's own kernels or of what it derives from the graph (the sparse stem, the
//! fused units) fails the second, on whichever kernel path it touches; an export change
//! that changes what the network computes fails the third.

use std::fs::File;
use std::path::PathBuf;

use ndarray_npy::NpzReader;
use pixor_builder::{Network, Profile};
use pixor_runtime::{Detector, DetectorOptions, GraphMode, Kernels};

/// |tract − onnxruntime| ≤ ATOL + RTOL × max|onnxruntime|, as in tools/onnx_check.py.
const RTOL: f32 = 1e-4;
const ATOL: f32 = 1e-5;
/// The seeds tools/make_golden.sh exports with.
const WEIGHT_SEED: u64 = 7;
const BN_SEED: u64 = 8;

fn golden(name: &str) -> PathBuf {
    pixor_testkit::workspace_root()
        .join("tests/golden")
        .join(name)
}

struct Bundle {
    bev: ndarray::ArrayD<f32>,
    cls: ndarray::ArrayD<f32>,
    reg: ndarray::ArrayD<f32>,
}

fn bundle() -> Bundle {
    let mut npz = NpzReader::new(File::open(golden("pixor-tiny.npz")).unwrap()).unwrap();
    Bundle {
        bev: npz.by_name("bev").unwrap(),
        cls: npz.by_name("cls").unwrap(),
        reg: npz.by_name("reg").unwrap(),
    }
}

/// The runtime's (cls, reg) on the bundle's input, on tract with `graph` and `kernels`.
fn run_runtime(
    model_bytes: &[u8],
    bev: &ndarray::ArrayD<f32>,
    graph: GraphMode,
    kernels: Kernels,
) -> (Vec<f32>, Vec<f32>) {
    let options = DetectorOptions::default()
        .with_graph(graph)
        .with_kernels(kernels);
    let mut detector = Detector::from_bytes_named(model_bytes, "golden.onnx", &options).unwrap();
    let out = detector.run_network(bev.as_slice().unwrap()).unwrap();
    (out.cls().to_vec(), out.reg().to_vec())
}

fn run_tract(model_bytes: &[u8], bev: &ndarray::ArrayD<f32>) -> (Vec<f32>, Vec<f32>) {
    run_runtime(model_bytes, bev, GraphMode::AsExported, Kernels::Portable)
}

fn assert_close(name: &str, ours: &[f32], reference: &ndarray::ArrayD<f32>) {
    let reference = reference.as_slice().unwrap();
    assert_eq!(ours.len(), reference.len(), "{name}");
    let scale = reference.iter().map(|v| v.abs()).fold(0f32, f32::max);
    let diff = ours
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        diff <= ATOL + RTOL * scale,
        "{name}: max |tract - onnxruntime| {diff} at scale {scale}"
    );
}

#[test]
fn tract_reproduces_onnxruntime_on_the_committed_model() {
    let b = bundle();
    let (cls, reg) = run_tract(&std::fs::read(golden("pixor-tiny.onnx")).unwrap(), &b.bev);
    assert_close("cls", &cls, &b.cls);
    assert_close("reg", &reg, &b.reg);
}

/// The sparse stem, the fused convolution units and the transposed convolutions on each
/// kernel path this host runs, against onnxruntime's outputs of the whole graph.
#[test]
fn the_optimized_path_reproduces_onnxruntime_on_every_kernel_path() {
    let b = bundle();
    let model = std::fs::read(golden("pixor-tiny.onnx")).unwrap();
    for kernels in Kernels::PATHS {
        let check = "golden bundle on the optimized path";
        if kernels != Kernels::Portable
            && !pixor_testkit::isa_runs_or_skip(check, kernels.name(), kernels.runs_here())
        {
            continue;
        }
        let (cls, reg) = run_runtime(&model, &b.bev, GraphMode::Optimized, kernels);
        assert_close(&format!("cls ({kernels})"), &cls, &b.cls);
        assert_close(&format!("reg ({kernels})"), &reg, &b.reg);
    }
}

#[test]
fn a_fresh_export_still_computes_the_golden_outputs() {
    let b = bundle();
    let profile = Profile::load(&golden("pixor-tiny.toml")).unwrap();
    let mut net = Network::from_profile(&profile, WEIGHT_SEED).unwrap();
    net.graph.randomize_batch_norms(BN_SEED);
    let (cls, reg) = run_tract(&net.onnx_bytes(), &b.bev);
    assert_close("cls", &cls, &b.cls);
    assert_close("reg", &reg, &b.reg);
}
