//! Shared by the builder's integration tests: profiles, inputs, and running tract.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use pixor_builder::{Network, Profile};
use tract_onnx::prelude::*;

pub fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

pub fn profile(name: &str) -> Profile {
    Profile::load(&models().join(format!("{name}.toml"))).unwrap()
}

/// The paper profile on a 12.8 m × 12.8 m ROI (128 × 128 cells): the full
/// architecture at a size a debug test runs in well under a second.
pub fn small_paper_profile() -> Profile {
    let mut p = profile("pixor-kitti");
    p.detector.roi.x = [0.0, 12.8];
    p.detector.roi.y = [-6.4, 6.4];
    p
}

/// A BEV-like input: ~3% of occupancy cells set, reflectance where a column is occupied.
pub fn sparse_input(shape: [usize; 4], seed: u64) -> Tensor {
    let [_, c, h, w] = shape;
    let mut state = seed;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut data = vec![0f32; c * h * w];
    for ch in 0..c - 1 {
        for v in &mut data[ch * h * w..(ch + 1) * h * w] {
            *v = if next() < 0.03 { 1.0 } else { 0.0 };
        }
    }
    for i in 0..h * w {
        if (0..c - 1).any(|ch| data[ch * h * w + i] > 0.0) {
            data[(c - 1) * h * w + i] = next();
        }
    }
    tract_ndarray::Array4::from_shape_vec((1, c, h, w), data)
        .unwrap()
        .into_tensor()
}

/// (cls, reg) from tract on `input`, with the model's concrete input shape.
pub fn run_tract(model: &Path, input: &Tensor) -> (Tensor, Tensor) {
    let plan = tract_onnx::onnx()
        .model_for_path(model)
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let mut out = plan.run(tvec![input.clone().into_tvalue()]).unwrap();
    let reg = out.pop().unwrap().into_tensor();
    let cls = out.pop().unwrap().into_tensor();
    (cls, reg)
}

pub fn write_npy(path: &Path, t: &Tensor) {
    ndarray_npy::write_npy(path, &t.to_plain_array_view::<f32>().unwrap()).unwrap();
}

/// max |a − b| and max |b|.
pub fn max_diff(a: &Tensor, b: &Tensor) -> (f32, f32) {
    let (a, b) = (
        a.to_plain_array_view::<f32>().unwrap(),
        b.to_plain_array_view::<f32>().unwrap(),
    );
    let (a, b) = (a.as_slice().unwrap(), b.as_slice().unwrap());
    assert_eq!(a.len(), b.len());
    let diff = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    (diff, b.iter().map(|v| v.abs()).fold(0f32, f32::max))
}

pub fn export(net: &Network, dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(format!("{name}.onnx"));
    net.write_onnx(&path).unwrap();
    path
}

/// Runs tools/onnx_check.py: onnx's full checker, then onnxruntime against tract's outputs.
pub fn check_against_onnxruntime(
    model: &Path,
    input: &Tensor,
    cls: &Tensor,
    reg: &Tensor,
) -> Option<serde_json::Value> {
    let python = pixor_testkit::python()?;
    let dir = model.parent().unwrap();
    let stem = model.file_stem().unwrap().to_string_lossy();
    let files = [("bev", input), ("cls", cls), ("reg", reg)].map(|(n, t)| {
        let p = dir.join(format!("{stem}.tract.{n}.npy"));
        write_npy(&p, t);
        p
    });
    let compare_cls = format!("cls={}", files[1].display());
    let compare_reg = format!("reg={}", files[2].display());
    let args: Vec<&std::ffi::OsStr> = vec![
        model.as_os_str(),
        "--input".as_ref(),
        files[0].as_os_str(),
        "--compare".as_ref(),
        compare_cls.as_ref(),
        "--compare".as_ref(),
        compare_reg.as_ref(),
    ];
    let out = pixor_testkit::run_tool(&python, "onnx_check.py", &args);
    Some(serde_json::from_str(&out).unwrap())
}
