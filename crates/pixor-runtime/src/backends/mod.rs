//! Which runtime computes the network: tract always, onnxruntime with the `ort` feature,
//! OpenVINO with the `openvino` feature.

#[cfg(feature = "ort")]
pub(crate) mod onnxruntime;
#[cfg(feature = "openvino")]
pub(crate) mod openvino;
pub(crate) mod tract;

use std::path::PathBuf;
use std::time::Instant;

use pixor_config::DetectorConfig;
use tract_linalg::multithread::Executor;
use tract_onnx::pb;
use tract_onnx::prelude::Tensor;

use crate::error::{ModelError, ModelErrorKind, NetworkError, RuntimeError};
use crate::graph::plan::{tract_plan, Replacements, Spliced};
use crate::graph::sparse_stem::SparseStem;
use crate::options::{GraphMode, Kernels};
use crate::pipeline::voxelize::VoxelColumns;
use crate::profile::{NetworkProfile, NodeTimes};
use tract::{write_f32, zero_tensor, Network};

/// The environment variable that names onnxruntime's library where
/// [`Backend::Onnxruntime`] names none.
pub const ORT_LIBRARY_VARIABLE: &str = "ORT_DYLIB_PATH";

/// The runtime a [`crate::Detector`] runs its network on.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Backend {
    /// tract, pure Rust, the deployment default.
    #[default]
    Tract,
    /// onnxruntime from a shared library: `library`, or `$ORT_DYLIB_PATH` when `None`.
    /// Needs the crate's `ort` feature (without it, loading is refused with
    /// [`crate::OptionsError::NoOnnxruntime`]); runs the graph as exported.
    Onnxruntime {
        /// The `libonnxruntime.so` to load (once per process).
        library: Option<PathBuf>,
    },
    /// OpenVINO's CPU plugin, in float32, from the C API library `library` (the
    /// `openvino` wheel's `libopenvino_c.so.*`). Needs the crate's `openvino` feature
    /// (without it, loading is refused with [`crate::OptionsError::NoOpenvino`]); runs
    /// the network as exported (a self-contained export's stages taken out).
    Openvino {
        /// The `libopenvino_c.so` to open (once per process).
        library: PathBuf,
    },
}

impl Backend {
    /// `tract`, `onnxruntime` or `openvino`.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Tract => "tract",
            Backend::Onnxruntime { .. } => "onnxruntime",
            Backend::Openvino { .. } => "openvino",
        }
    }
}

/// The network's two maps for one frame, NCHW float32, whichever backend computed them.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkOutput {
    cls: Vec<f32>,
    reg: Vec<f32>,
    output_hw: (usize, usize),
}

impl NetworkOutput {
    /// The maps of an output grid of `output_hw` cells; refused unless `cls` holds one
    /// value a cell and `reg` six.
    pub(crate) fn new(
        cls: Vec<f32>,
        reg: Vec<f32>,
        output_hw: (usize, usize),
    ) -> Result<Self, NetworkError> {
        let cells = output_hw.0 * output_hw.1;
        for (name, map, per_cell) in [("cls", &cls, 1), ("reg", &reg, pixor_config::REG_CHANNELS)] {
            if map.len() != cells * per_cell {
                return Err(NetworkError::OutputLength {
                    name,
                    actual: map.len(),
                    expected: cells * per_cell,
                });
            }
        }
        Ok(NetworkOutput {
            cls,
            reg,
            output_hw,
        })
    }

    /// Score probabilities, `(1, 1, H/4, W/4)`.
    pub fn cls(&self) -> &[f32] {
        &self.cls
    }

    /// Normalized geometry (cos θ, sin θ, dx, dy, log w, log l), `(1, 6, H/4, W/4)`.
    pub fn reg(&self) -> &[f32] {
        &self.reg
    }

    /// The output grid, `(H/4, W/4)`.
    pub fn output_hw(&self) -> (usize, usize) {
        self.output_hw
    }

    /// The two maps, `(cls, reg)`, given up.
    pub fn into_parts(self) -> (Vec<f32>, Vec<f32>) {
        (self.cls, self.reg)
    }
}

/// What a profiled network starts from: the voxelizer's columns (a network that reads
/// them), or a dense tensor.
#[derive(Clone, Copy)]
pub(crate) enum ProfileInput<'a> {
    Columns(&'a VoxelColumns<'a>),
    Dense(&'a [f32]),
}

/// How a network is built: the choices of [`crate::DetectorOptions`], resolved.
pub(crate) struct Setup<'a> {
    pub isa: Kernels,
    pub graph: GraphMode,
    pub threads: usize,
    /// tract's executor: the detector's pool, or single-threaded.
    pub executor: Executor,
    /// How errors name the model.
    pub name: &'a str,
}

/// What the runtime replaced in the graph (tract only).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Derived {
    pub stem_layers: usize,
    pub spliced: Spliced,
}

/// A loaded network on one of the backends.
pub(crate) enum Runner {
    /// tract, with the first convolutions computed sparsely ahead of it when the graph
    /// allows ([`SparseStem`]); the stem's output tensor is reused frame after frame.
    Tract {
        network: Network,
        stem: Option<Box<(SparseStem, Option<Tensor>)>>,
        spliced: Spliced,
    },
    #[cfg(feature = "ort")]
    Onnxruntime(onnxruntime::OrtNetwork),
    #[cfg(feature = "openvino")]
    Openvino(openvino::OpenvinoNetwork),
}

impl Runner {
    pub(crate) fn new(
        backend: &Backend,
        (proto, bytes): (&pb::ModelProto, &[u8]),
        config: &DetectorConfig,
        setup: Setup<'_>,
    ) -> Result<Self, RuntimeError> {
        let model_error = |kind| ModelError::new(setup.name, kind);
        match backend {
            Backend::Tract => {
                let optimized = setup.graph == GraphMode::Optimized;
                let stem = optimized
                    .then(|| SparseStem::from_model(proto, config, setup.isa))
                    .flatten();
                let start = stem.as_ref().map(|s| (s.output_name(), s.output_shape()));
                let replaced = if optimized {
                    Replacements::find(proto, setup.isa)
                } else {
                    Replacements::default()
                };
                let (plan, spliced) =
                    tract_plan(proto, config, start, &replaced).map_err(model_error)?;
                let network = Network::new(plan, setup.executor, config.output_hw());
                let stem = match stem {
                    Some(mut stem) => {
                        let shape = stem.output_shape();
                        stem.allocate().map_err(|_| {
                            model_error(ModelErrorKind::Allocation {
                                what: "the sparse first convolutions' buffers",
                                shape: shape.to_vec(),
                                mib: (shape.iter().product::<usize>() * 4) >> 20,
                            })
                        })?;
                        Some(Box::new((stem, None)))
                    }
                    None => None,
                };
                Ok(Runner::Tract {
                    network,
                    stem,
                    spliced,
                })
            }
            #[cfg(feature = "ort")]
            Backend::Onnxruntime { library } => {
                let library = onnxruntime::library_path(library.as_deref())?;
                let network = onnxruntime::OrtNetwork::new(
                    bytes,
                    config,
                    setup.threads,
                    &library,
                    setup.name,
                )?;
                Ok(Runner::Onnxruntime(network))
            }
            #[cfg(not(feature = "ort"))]
            Backend::Onnxruntime { .. } => {
                let _ = (bytes, setup.threads);
                Err(crate::error::OptionsError::NoOnnxruntime.into())
            }
            #[cfg(feature = "openvino")]
            Backend::Openvino { library } => {
                let input = crate::graph::model::input_name(proto).map_err(model_error)?;
                let network = openvino::OpenvinoNetwork::new(
                    bytes,
                    &input,
                    config,
                    setup.threads,
                    library,
                    setup.name,
                )?;
                Ok(Runner::Openvino(network))
            }
            #[cfg(not(feature = "openvino"))]
            Backend::Openvino { .. } => {
                let _ = (bytes, setup.threads);
                Err(crate::error::OptionsError::NoOpenvino.into())
            }
        }
    }

    /// What the runtime replaced in the graph.
    pub(crate) fn derived(&self) -> Derived {
        match self {
            Runner::Tract { stem, spliced, .. } => Derived {
                stem_layers: stem.as_ref().map_or(0, |s| s.0.layers()),
                spliced: *spliced,
            },
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(_) => Derived::default(),
            #[cfg(feature = "openvino")]
            Runner::Openvino(_) => Derived::default(),
        }
    }

    /// Whether this network reads the voxelizer's columns ([`Self::run_columns`]) rather
    /// than a dense input tensor ([`Self::run_dense`]): tract with a sparse stem.
    pub(crate) fn reads_columns(&self) -> bool {
        matches!(self, Runner::Tract { stem: Some(_), .. })
    }

    /// Runs on the dense `input` (not for a network that reads columns), handing it back.
    pub(crate) fn run_dense(
        &mut self,
        input: Tensor,
    ) -> Result<(Tensor, NetworkOutput), NetworkError> {
        match self {
            Runner::Tract { network, .. } => network.run(input),
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(network) => {
                let output = network.run(tract::plain_f32(&input))?;
                Ok((input, output))
            }
            #[cfg(feature = "openvino")]
            Runner::Openvino(network) => {
                let output = network.run(tract::plain_f32(&input))?;
                Ok((input, output))
            }
        }
    }

    /// Runs on the voxelized `columns` (only when [`Self::reads_columns`]).
    pub(crate) fn run_columns(
        &mut self,
        columns: &VoxelColumns,
    ) -> Result<NetworkOutput, NetworkError> {
        self.run_stem(|stem, out, fresh| stem.run(columns, out, fresh))
    }

    /// Runs on a dense input the caller made: the whole graph, the stem included.
    pub(crate) fn run_given(
        &mut self,
        input: &[f32],
        shape: [usize; 4],
    ) -> Result<NetworkOutput, NetworkError> {
        if self.reads_columns() {
            return self.run_stem(|stem, out, fresh| stem.run_dense(input, out, fresh));
        }
        #[cfg(feature = "ort")]
        if let Runner::Onnxruntime(network) = self {
            return network.run(input);
        }
        #[cfg(feature = "openvino")]
        if let Runner::Openvino(network) = self {
            return network.run(input);
        }
        let tensor = Tensor::from_shape(&shape, input).map_err(|_| NetworkError::Allocation {
            what: "the input tensor",
            shape: shape.to_vec(),
        })?;
        self.run_dense(tensor).map(|(_, output)| output)
    }

    /// The stem writes its output tensor (reused from the last frame), then the plan runs.
    fn run_stem(
        &mut self,
        stem_writes: impl FnOnce(&mut SparseStem, &mut [f32], bool),
    ) -> Result<NetworkOutput, NetworkError> {
        let Runner::Tract {
            network,
            stem: Some(stem),
            ..
        } = self
        else {
            unreachable!("run_stem is for networks that read columns");
        };
        let (stem, buffer) = &mut **stem;
        let fresh = buffer.is_none();
        let mut out = match buffer.take() {
            Some(t) => t,
            None => zero_tensor(&stem.output_shape(), "the sparse stem's output")?,
        };
        write_f32(&mut out, |slice| stem_writes(stem, slice, fresh))?;
        let (out, output) = network.run(out)?;
        *buffer = Some(out);
        Ok(output)
    }

    /// Times every node of the plan on `input`, `runs` times; the stem, where there is
    /// one, as one node ahead of them (reading the columns, as frames run it).
    pub(crate) fn profile(
        &mut self,
        input: ProfileInput<'_>,
        shape: [usize; 4],
        runs: usize,
    ) -> Result<NetworkProfile, NetworkError> {
        let (network, stem) = match self {
            Runner::Tract { network, stem, .. } => (network, stem),
            #[cfg(feature = "ort")]
            Runner::Onnxruntime(_) => {
                return Err(NetworkError::Unsupported {
                    backend: "onnxruntime",
                    what: "profile its nodes",
                })
            }
            #[cfg(feature = "openvino")]
            Runner::Openvino(_) => {
                return Err(NetworkError::Unsupported {
                    backend: "openvino",
                    what: "profile its nodes",
                })
            }
        };
        let mut stem_times = Vec::new();
        let plan_input = match stem {
            Some(stem) => {
                let (stem, buffer) = &mut **stem;
                let first_fresh = buffer.is_none();
                let mut out = match buffer.take() {
                    Some(t) => t,
                    None => zero_tensor(&stem.output_shape(), "the sparse stem's output")?,
                };
                for run in 0..runs.max(1) {
                    let started = Instant::now();
                    let fresh = run == 0 && first_fresh;
                    write_f32(&mut out, |slice| match input {
                        ProfileInput::Columns(columns) => stem.run(columns, slice, fresh),
                        ProfileInput::Dense(bev) => stem.run_dense(bev, slice, fresh),
                    })?;
                    stem_times.push(started.elapsed());
                }
                out
            }
            None => {
                let ProfileInput::Dense(bev) = input else {
                    unreachable!("a network without a stem reads a dense tensor");
                };
                Tensor::from_shape(&shape, bev).map_err(|_| NetworkError::Allocation {
                    what: "the input tensor",
                    shape: shape.to_vec(),
                })?
            }
        };
        let mut nodes = Vec::new();
        let mut totals = vec![std::time::Duration::ZERO; runs];
        if !stem_times.is_empty() {
            nodes.push(NodeTimes {
                name: "sparse_stem".into(),
                op: "SparseStem".into(),
                info: String::new(),
                times: stem_times[..runs].to_vec(),
            });
        }
        nodes.extend(network.profile(&plan_input, runs)?);
        for node in &nodes {
            for (total, time) in totals.iter_mut().zip(&node.times) {
                *total += *time;
            }
        }
        if let Some(stem) = stem {
            stem.1 = Some(plan_input);
        }
        Ok(NetworkProfile { nodes, totals })
    }
}
