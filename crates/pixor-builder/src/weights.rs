//! Weights in and out as safetensors, named as the PyTorch state dict names them.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;

use crate::ir::{Graph, Op};
use crate::BuildError;

/// Metadata key the training tool may set in a safetensors header: the means of the
/// regression targets over its training set, as a JSON array of six numbers.
pub const META_TARGET_MEAN: &str = "pixor.target_mean";
/// Metadata key for the targets' standard deviations, as [`META_TARGET_MEAN`].
pub const META_TARGET_STD: &str = "pixor.target_std";

/// A mismatch between a weights file and the graph.
#[derive(Debug, Clone, PartialEq)]
pub enum WeightMismatch {
    /// The graph has a parameter the file lacks.
    Missing {
        /// The parameter's name.
        name: String,
        /// The shape the graph needs.
        expected: Vec<usize>,
    },
    /// The file has a tensor the graph has no parameter for (a BatchNorm's
    /// `num_batches_tracked` excepted).
    Unexpected {
        /// The tensor's name.
        name: String,
        /// Its shape in the file.
        shape: Vec<usize>,
    },
    /// The tensor's shape is not the parameter's.
    Shape {
        /// The tensor's name.
        name: String,
        /// The shape the graph needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// The tensor is neither F32 nor F64.
    Dtype {
        /// The tensor's name.
        name: String,
        /// Its dtype, as safetensors names it.
        dtype: String,
    },
}

impl std::fmt::Display for WeightMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WeightMismatch::Missing { name, expected } => {
                write!(f, "missing {name} (the graph needs {expected:?})")
            }
            WeightMismatch::Unexpected { name, shape } => write!(
                f,
                "unexpected {name} {shape:?} (no such parameter in the graph)"
            ),
            WeightMismatch::Shape {
                name,
                expected,
                found,
            } => write!(
                f,
                "{name}: file has {found:?}, the graph needs {expected:?}"
            ),
            WeightMismatch::Dtype { name, dtype } => {
                write!(f, "{name}: dtype {dtype} is not supported (F32 or F64)")
            }
        }
    }
}

/// The names of the graph's BatchNorm nodes: `<bn>.num_batches_tracked` is PyTorch
/// training state, accepted and ignored.
fn batch_norm_names(graph: &Graph) -> HashSet<&str> {
    graph
        .nodes
        .iter()
        .filter(|n| matches!(n.op, Op::BatchNorm { .. }))
        .map(|n| n.name.as_str())
        .collect()
}

fn to_f32(view: &TensorView) -> Option<Vec<f32>> {
    let bytes = view.data();
    match view.dtype() {
        Dtype::F32 => Some(
            bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        Dtype::F64 => Some(
            bytes
                .chunks_exact(8)
                .map(|c| {
                    f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
                })
                .collect(),
        ),
        _ => None,
    }
}

/// Statistics recorded in a weights file's metadata, if any.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WeightsMetadata {
    /// The value under [`META_TARGET_MEAN`], if the file has one.
    pub target_mean: Option<[f32; 6]>,
    /// The value under [`META_TARGET_STD`], if the file has one.
    pub target_std: Option<[f32; 6]>,
}

/// Replaces every parameter of `graph` by the tensor of the same name in the
/// safetensors file at `path`. All mismatches are collected and reported together;
/// on error the graph is left unchanged.
///
/// Reads the whole file; refuses ([`BuildError::File`]) one that cannot be read, and
/// what [`import_bytes`] refuses.
pub fn import(graph: &mut Graph, path: &Path) -> Result<WeightsMetadata, BuildError> {
    let bytes = std::fs::read(path).map_err(|e| BuildError::file(path, e))?;
    import_bytes(graph, &bytes, path)
}

/// As [`import`], on a file's bytes; `path` only names the file in errors.
///
/// Refuses ([`BuildError::WeightMismatch`]) every tensor that is missing, unexpected,
/// of another shape, or of another dtype than F32 or F64 (F64 is rounded to f32), and
/// ([`BuildError::Weights`]) bytes that are not safetensors or metadata under
/// [`META_TARGET_MEAN`] or [`META_TARGET_STD`] that is not six numbers. Holds an f32 copy
/// of every tensor until all are checked; on error the graph is left unchanged.
pub fn import_bytes(
    graph: &mut Graph,
    bytes: &[u8],
    path: &Path,
) -> Result<WeightsMetadata, BuildError> {
    let file_err = |reason: String| BuildError::Weights {
        path: path.display().to_string(),
        reason,
    };
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| file_err(format!("not a safetensors file: {e}")))?;
    let mut mismatches = Vec::new();
    let mut loaded: BTreeMap<String, Vec<f32>> = BTreeMap::new();
    let batch_norms = batch_norm_names(graph);
    let is_batch_counter = |name: &str| {
        name.strip_suffix(".num_batches_tracked")
            .is_some_and(|node| batch_norms.contains(node))
    };
    // Present in the file but refused: not reported missing as well.
    let mut refused: HashSet<String> = HashSet::new();
    for (name, view) in st.tensors() {
        let Some(expected) = graph.params.get(&name).map(|t| t.shape.clone()) else {
            if !is_batch_counter(&name) {
                mismatches.push(WeightMismatch::Unexpected {
                    name,
                    shape: view.shape().to_vec(),
                });
            }
            continue;
        };
        if view.shape() != expected.as_slice() {
            refused.insert(name.clone());
            mismatches.push(WeightMismatch::Shape {
                name,
                expected,
                found: view.shape().to_vec(),
            });
            continue;
        }
        match to_f32(&view) {
            Some(data) => {
                loaded.insert(name, data);
            }
            None => {
                refused.insert(name.clone());
                mismatches.push(WeightMismatch::Dtype {
                    name,
                    dtype: format!("{:?}", view.dtype()),
                });
            }
        }
    }
    for (name, t) in graph.params.iter() {
        if !loaded.contains_key(name) && !refused.contains(name) {
            mismatches.push(WeightMismatch::Missing {
                name: name.to_string(),
                expected: t.shape.clone(),
            });
        }
    }
    if !mismatches.is_empty() {
        return Err(BuildError::WeightMismatch {
            path: path.display().to_string(),
            mismatches,
        });
    }
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| file_err(e.to_string()))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let read6 = |key: &str| -> Result<Option<[f32; 6]>, BuildError> {
        meta.get(key)
            .map(|v| {
                serde_json::from_str::<[f32; 6]>(v)
                    .map_err(|e| file_err(format!("metadata {key}: {e}")))
            })
            .transpose()
    };
    let metadata = WeightsMetadata {
        target_mean: read6(META_TARGET_MEAN)?,
        target_std: read6(META_TARGET_STD)?,
    };
    for (name, data) in loaded {
        if let Some(t) = graph.params.get_mut(&name) {
            t.data = data;
        }
    }
    Ok(metadata)
}

/// Writes every parameter as F32, plus an I64 zero `num_batches_tracked` for each
/// BatchNorm so that PyTorch's `load_state_dict(strict=True)` accepts the file.
///
/// Refuses ([`BuildError::Weights`]) tensors safetensors cannot serialize, and what
/// [`crate::write_atomically`] refuses, which leaves no partial file. Builds the whole
/// file in memory first: two copies of the parameters besides the graph's.
pub fn export(graph: &Graph, path: &Path) -> Result<(), BuildError> {
    let mut blobs: Vec<(String, Vec<usize>, Dtype, Vec<u8>)> = graph
        .params
        .iter()
        .map(|(name, t)| {
            (
                name.to_string(),
                t.shape.clone(),
                Dtype::F32,
                t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        })
        .collect();
    for node in &graph.nodes {
        if matches!(node.op, Op::BatchNorm { .. }) {
            blobs.push((
                format!("{}.num_batches_tracked", node.name),
                vec![],
                Dtype::I64,
                0i64.to_le_bytes().to_vec(),
            ));
        }
    }
    let views = blobs
        .iter()
        .map(|(name, shape, dtype, data)| {
            TensorView::new(*dtype, shape.clone(), data).map(|v| (name.clone(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| BuildError::Weights {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
    let bytes = safetensors::serialize(views, None).map_err(|e| BuildError::Weights {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    crate::write_atomically(path, &bytes)
}
