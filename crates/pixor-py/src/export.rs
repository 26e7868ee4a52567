//! `pixor.export`: an architecture profile (+ trained weights) to an ONNX model with its
//! `pixor.config`, as `pixor export --config --out [--weights] [--seed] [--fold-bn]
//! [--with-preprocess] [--with-decode]` does,
//! through the same `pixor_builder` calls in the same order.

use std::path::PathBuf;

use pixor_builder::{Network, Profile, Stages};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;

/// What an export wrote, for its report.
struct Exported {
    summary: pixor_builder::inspect::ModelSummary,
    folded: usize,
}

fn run(
    profile_path: &std::path::Path,
    out: &std::path::Path,
    weights: Option<&std::path::Path>,
    seed: u64,
    fold_bn: bool,
    stages: Stages,
) -> PyResult<Exported> {
    let profile = Profile::load(profile_path).map_err(|e| errors::build(e, None))?;
    // A layer that does not fit names no file: the profile's, as `pixor export` adds it.
    let context = profile_path.display().to_string();
    let mut network =
        Network::from_profile(&profile, seed).map_err(|e| errors::build(e, Some(&context)))?;
    if let Some(weights) = weights {
        network
            .import_weights(weights)
            .map_err(|e| errors::build(e, None))?;
    }
    let folded = if fold_bn {
        network
            .fold_batch_norms()
            .map_err(|e| errors::build(e, None))?
    } else {
        0
    };
    // Written to a temporary file and renamed: never a half-written model.
    network
        .write_onnx_with(out, stages)
        .map_err(|e| errors::build(e, None))?;
    Ok(Exported {
        summary: network.summary(),
        folded,
    })
}

/// Builds the network of the architecture profile ``profile_toml`` (a TOML file such as
/// ``models/pixor-kitti.toml``) and writes it to ``out`` as a standard ONNX model carrying
/// its ``pixor.config``, as ``pixor export`` does: seeded random weights (``seed``), or
/// the trained ones of ``weights`` (safetensors with PyTorch state-dict names; regression
/// statistics in its metadata replace the profile's); ``fold_bn`` folds each BatchNorm
/// into the convolution before it; ``with_preprocess`` and ``with_decode`` put the
/// voxelizer (input ``points``) and the decoder (outputs ``scores``, ``boxes``) inside the
/// graph, a self-contained model any ONNX runtime runs. The file is written through a
/// temporary one and renamed, never half-written.
///
/// Returns a summary: ``path``, ``profile``, ``input_shape``, ``parameters``, ``macs``
/// (multiply-accumulates of one forward pass) and ``batch_norms_folded``. Raises OSError
/// for a file that cannot be read or written, ExportError for a profile, weights file or
/// network the builder refuses (every mismatched tensor named with both shapes).
#[pyfunction]
#[pyo3(signature = (profile_toml, out, weights=None, seed=0, fold_bn=false, with_preprocess=false, with_decode=false))]
#[allow(clippy::too_many_arguments)]
pub fn export<'py>(
    py: Python<'py>,
    profile_toml: PathBuf,
    out: PathBuf,
    weights: Option<PathBuf>,
    seed: u64,
    fold_bn: bool,
    with_preprocess: bool,
    with_decode: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let stages = Stages {
        preprocess: with_preprocess,
        decode: with_decode,
    };
    let exported = py.detach(|| {
        errors::guarded(|| {
            run(
                &profile_toml,
                &out,
                weights.as_deref(),
                seed,
                fold_bn,
                stages,
            )
        })?
    })?;
    let s = &exported.summary;
    let report = PyDict::new(py);
    report.set_item("path", out.display().to_string())?;
    report.set_item("profile", &s.profile)?;
    report.set_item("input_shape", s.input.1.to_vec())?;
    report.set_item("parameters", s.parameters)?;
    report.set_item("macs", s.macs)?;
    report.set_item("batch_norms_folded", exported.folded)?;
    Ok(report)
}
