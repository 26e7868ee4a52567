//! Running the network with tract on a reused input tensor, on the detector's thread pool.

use std::sync::Arc;
use std::time::{Duration, Instant};

use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::{eval, SimpleState};

use crate::backends::NetworkOutput;
use crate::error::NetworkError;
use crate::graph::plan::Plan;
use crate::profile::NodeTimes;

/// The data of a float32 tensor that lives in ordinary memory; tract's CPU tensors always do.
pub(crate) fn plain_f32(t: &Tensor) -> &[f32] {
    t.try_as_plain_ram()
        .ok()
        .and_then(|v| v.as_slice::<f32>().ok())
        .unwrap_or(&[])
}

/// Calls `write` with the data of a float32 tensor in ordinary memory.
pub(crate) fn write_f32<R>(
    t: &mut Tensor,
    write: impl FnOnce(&mut [f32]) -> R,
) -> Result<R, NetworkError> {
    let mut view = t.try_as_plain_ram_mut().map_err(tract_error)?;
    let data = view.as_slice_mut::<f32>().map_err(tract_error)?;
    Ok(write(data))
}

/// A zeroed float32 tensor of `shape`.
pub(crate) fn zero_tensor(shape: &[usize], what: &'static str) -> Result<Tensor, NetworkError> {
    Tensor::zero::<f32>(shape).map_err(|_| NetworkError::Allocation {
        what,
        shape: shape.to_vec(),
    })
}

fn tract_error(e: TractError) -> NetworkError {
    NetworkError::Tract {
        message: format!("{e:#}"),
    }
}

/// tract's optimized plan of the network and the executor its matrix products use.
pub(crate) struct Network {
    plan: Plan,
    executor: Executor,
    output_hw: (usize, usize),
}

impl Network {
    /// The plan, run with `executor` (the detector's pool, or single-threaded).
    pub fn new(plan: Plan, executor: Executor, output_hw: (usize, usize)) -> Self {
        Network {
            plan,
            executor,
            output_hw,
        }
    }

    /// Runs on `input` and hands the tensor back unchanged with the outputs, so the
    /// caller can keep writing into the same buffer frame after frame.
    pub fn run(&self, input: Tensor) -> Result<(Tensor, NetworkOutput), NetworkError> {
        let shared = Arc::new(input);
        let result = multithread_tract_scope(self.executor.clone(), || {
            self.plan.run(tvec![TValue::from_const(shared.clone())])
        });
        let outputs = result.map_err(tract_error)?;
        // The plan dropped its references when the run ended; if it kept one, copy.
        let input = Arc::try_unwrap(shared).unwrap_or_else(|arc| (*arc).clone());
        Ok((input, self.maps(outputs)?))
    }

    fn maps(&self, mut outputs: TVec<TValue>) -> Result<NetworkOutput, NetworkError> {
        let (Some(reg), Some(cls)) = (outputs.pop(), outputs.pop()) else {
            return Err(NetworkError::OutputLength {
                name: "cls",
                actual: 0,
                expected: self.output_hw.0 * self.output_hw.1,
            });
        };
        NetworkOutput::new(
            plain_f32(&cls).to_vec(),
            plain_f32(&reg).to_vec(),
            self.output_hw,
        )
    }

    /// Runs on `input` `runs` times, timing every node; the first run's times are kept
    /// too (the caller may drop them as a warm-up).
    pub fn profile(&self, input: &Tensor, runs: usize) -> Result<Vec<NodeTimes>, NetworkError> {
        let model = self.plan.model();
        let mut nodes: Vec<NodeTimes> = (0..model.nodes().len())
            .map(|id| {
                let node = model.node(id);
                NodeTimes {
                    name: node.name.clone(),
                    op: node.op.name().to_string(),
                    info: node.op.info().map(|i| i.join("; ")).unwrap_or_default(),
                    times: Vec::with_capacity(runs),
                }
            })
            .collect();
        let value = TValue::from_const(Arc::new(input.clone()));
        for _ in 0..runs {
            let mut state = SimpleState::new(&self.plan).map_err(tract_error)?;
            let mut times: Vec<(usize, Duration)> = Vec::new();
            multithread_tract_scope(self.executor.clone(), || {
                state.run_plan_with_eval(tvec![value.clone()], |session, op_state, node, inputs| {
                    let started = Instant::now();
                    let out = eval(session, op_state, node, inputs);
                    times.push((node.id, started.elapsed()));
                    out
                })
            })
            .map_err(tract_error)?;
            for (id, time) in times {
                nodes[id].times.push(time);
            }
        }
        nodes.retain(|n| !n.times.is_empty());
        Ok(nodes)
    }
}
