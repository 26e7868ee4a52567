//! Where the network's time goes, node by node: what [`crate::Detector::profile_network`] returns.

use std::time::Duration;

/// The times of one node over the profiled runs.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeTimes {
    /// The node's name in the plan (the ONNX node's, or the runtime's node that replaced
    /// it, suffixed `.fused`; `sparse_stem` for the stem ahead of the plan).
    pub name: String,
    /// Its operator (tract's name, or the runtime's `FusedConv`, `FusedDeconv`, `SparseStem`).
    pub op: String,
    /// What the operator says of itself: shapes, kernel, attributes.
    pub info: String,
    /// One time per profiled run, in order.
    pub times: Vec<Duration>,
}

impl NodeTimes {
    /// The median of [`Self::times`] (zero if there are none).
    pub fn median(&self) -> Duration {
        median(&self.times)
    }
}

/// The nodes of one profile, in the order they run, and each run's whole network time.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkProfile {
    /// Every node that ran, in plan order.
    pub nodes: Vec<NodeTimes>,
    /// The sum of the nodes' times in each run (timing every node adds a little to each).
    pub totals: Vec<Duration>,
}

impl NetworkProfile {
    /// The median of [`Self::totals`].
    pub fn median_total(&self) -> Duration {
        median(&self.totals)
    }
}

fn median(times: &[Duration]) -> Duration {
    let mut sorted = times.to_vec();
    sorted.sort();
    sorted.get(sorted.len() / 2).copied().unwrap_or_default()
}
