//! Seeded non-trivial BatchNorm statistics, for verification models and tests.

use crate::ir::{Graph, Op};
use crate::params::uniform;

impl Graph {
    /// Gives every BatchNorm non-trivial statistics (β, μ in [−0.2, 0.2), σ² in
    /// [0.5, 1.5)), deterministic by seed: a freshly initialized BN is the identity,
    /// which would let a wrong folding or a swapped input order pass unnoticed. γ is
    /// in [0.5, 1.5), but in [0.1, 0.3) on a BN that ends a residual branch (feeds an
    /// Add), as zero-init-residual schemes do, so the untrained net's activations stay
    /// of order one instead of doubling in variance at each residual unit.
    ///
    /// Each BatchNorm scans every node for its readers.
    pub fn randomize_batch_norms(&mut self, seed: u64) {
        for id in 0..self.nodes.len() {
            if !matches!(self.nodes[id].op, Op::BatchNorm { .. }) {
                continue;
            }
            let ends_branch = self
                .consumers(id)
                .iter()
                .any(|&c| self.nodes[c].op == Op::Add);
            let gamma = if ends_branch { (0.1, 0.3) } else { (0.5, 1.5) };
            let prefix = self.nodes[id].name.clone();
            for (suffix, (lo, hi)) in [
                ("weight", gamma),
                ("bias", (-0.2, 0.2)),
                ("running_mean", (-0.2, 0.2)),
                ("running_var", (0.5, 1.5)),
            ] {
                let name = format!("{prefix}.{suffix}");
                if let Some(t) = self.params.get(&name) {
                    let fresh = uniform(t.shape.clone(), lo, hi, seed, &name);
                    self.params.insert(name, fresh);
                }
            }
        }
    }
}
