//! Running the network with tract on a reused input tensor, on a chosen number of threads.

use std::sync::Arc;

use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::prelude::*;

use crate::graph::model::Plan;
use crate::RuntimeError;

/// The network's two maps for one frame, NCHW float32, whichever runtime computed them.
#[derive(Debug, Clone)]
pub struct NetworkOutput {
    /// Score probabilities, (1, 1, H/4, W/4).
    pub cls: Vec<f32>,
    /// Normalized geometry, (1, 6, H/4, W/4).
    pub reg: Vec<f32>,
}

impl NetworkOutput {
    pub fn cls(&self) -> &[f32] {
        &self.cls
    }

    pub fn reg(&self) -> &[f32] {
        &self.reg
    }
}

/// The data of a float32 tensor that lives in ordinary memory; tract's CPU tensors always do.
pub(crate) fn plain_f32(t: &Tensor) -> &[f32] {
    t.try_as_plain_ram()
        .ok()
        .and_then(|v| v.as_slice::<f32>().ok())
        .unwrap_or(&[])
}

/// tract's optimized plan of the network.
pub struct Network {
    plan: Plan,
    executor: Executor,
}

impl Network {
    /// `threads` above 1 uses tract-linalg's multithreaded matrix products.
    pub fn new(plan: Plan, threads: usize) -> Self {
        let executor = if threads > 1 {
            Executor::multithread(threads)
        } else {
            Executor::SingleThread
        };
        Network { plan, executor }
    }

    /// Runs on `input` and hands the tensor back unchanged with the outputs, so the
    /// caller can keep writing into the same 85 MB buffer frame after frame.
    pub fn run(&self, input: Tensor) -> Result<(Tensor, NetworkOutput), RuntimeError> {
        let shared = Arc::new(input);
        let result = multithread_tract_scope(self.executor.clone(), || {
            self.plan.run(tvec![TValue::from_const(shared.clone())])
        });
        let mut outputs = result.map_err(|e| RuntimeError::Network(format!("tract: {e:#}")))?;
        // The plan dropped its references when the run ended; if it kept one, copy.
        let input = Arc::try_unwrap(shared).unwrap_or_else(|arc| (*arc).clone());
        let (Some(reg), Some(cls)) = (outputs.pop(), outputs.pop()) else {
            return Err(RuntimeError::Network(
                "tract: the network returned fewer than two outputs".into(),
            ));
        };
        Ok((
            input,
            NetworkOutput {
                cls: plain_f32(&cls).to_vec(),
                reg: plain_f32(&reg).to_vec(),
            },
        ))
    }
}
