//! Golden bundle: tract against onnxruntime's recorded outputs, no Python needed.
//!
//! `tests/golden/pixor-tiny.npz` holds a fixed input and onnxruntime's outputs on
//! `tests/golden/pixor-tiny.onnx` (both written by `tools/make_golden.sh`). A runtime
//! upgrade that changes what tract computes fails the first test; an export change that
//! changes what the network computes fails the second.

use std::fs::File;
use std::path::PathBuf;

use ndarray_npy::NpzReader;
use pixor_builder::{Network, Profile};
use pixor_runtime::network::Network as TractNetwork;
use tract_onnx::prelude::*;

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
    bev: tract_ndarray::ArrayD<f32>,
    cls: tract_ndarray::ArrayD<f32>,
    reg: tract_ndarray::ArrayD<f32>,
}

fn bundle() -> Bundle {
    let mut npz = NpzReader::new(File::open(golden("pixor-tiny.npz")).unwrap()).unwrap();
    Bundle {
        bev: npz.by_name("bev").unwrap(),
        cls: npz.by_name("cls").unwrap(),
        reg: npz.by_name("reg").unwrap(),
    }
}

fn run_tract(model_bytes: &[u8], bev: &tract_ndarray::ArrayD<f32>) -> (Vec<f32>, Vec<f32>) {
    let (_, plan) = pixor_runtime::model::load_bytes(model_bytes, "golden.onnx".as_ref()).unwrap();
    let network = TractNetwork::new(plan, 1);
    let (_, out) = network.run(bev.clone().into_tensor()).unwrap();
    (out.cls().to_vec(), out.reg().to_vec())
}

fn assert_close(name: &str, ours: &[f32], reference: &tract_ndarray::ArrayD<f32>) {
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
