//! Named parameter tensors and their deterministic seeded initialization.

use std::collections::BTreeMap;

/// A dense float32 tensor, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// The values; as many as the product of `shape`.
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor of `shape`, all zeros. Unchecked: the caller bounds the size (a built
    /// network is capped, [`crate::graph_builder::MAX_PARAMETER_VALUES`]).
    pub fn zeros(shape: Vec<usize>) -> Self {
        let n = shape.iter().product();
        Tensor {
            shape,
            data: vec![0.0; n],
        }
    }

    /// A tensor of `shape`, every value `value`; unchecked as [`Self::zeros`].
    pub fn filled(shape: Vec<usize>, value: f32) -> Self {
        let n = shape.iter().product();
        Tensor {
            shape,
            data: vec![value; n],
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the tensor has no values.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// Parameters by name, iterated in insertion order (the order ONNX initializers and
/// reports list them in).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params {
    order: Vec<String>,
    tensors: BTreeMap<String, Tensor>,
}

impl Params {
    /// The tensor named `name`, if any.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// The tensor named `name`, if any, to change in place.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut Tensor> {
        self.tensors.get_mut(name)
    }

    /// Inserts or replaces; a replaced tensor keeps its place in the order.
    pub fn insert(&mut self, name: String, tensor: Tensor) {
        if self.tensors.insert(name.clone(), tensor).is_none() {
            self.order.push(name);
        }
    }

    /// Removes and returns the tensor named `name`, if any; linear in the number of
    /// tensors, as the order is a list.
    pub fn remove(&mut self, name: &str) -> Option<Tensor> {
        let t = self.tensors.remove(name)?;
        self.order.retain(|n| n != name);
        Some(t)
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether there are no tensors.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// (name, tensor) pairs in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Tensor)> {
        self.order.iter().map(|n| (n.as_str(), &self.tensors[n]))
    }
}

/// BatchNorm running statistics are state, not trained parameters.
pub fn is_running_stat(name: &str) -> bool {
    name.ends_with(".running_mean") || name.ends_with(".running_var")
}

/// SplitMix64: tiny, fast and fixed forever, so a seed gives the same weights in
/// every build and on every platform (a library RNG may change its stream).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1], never 0, so its logarithm is finite.
    fn next_open01(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Standard normal by Box–Muller.
    fn next_normal(&mut self) -> f64 {
        let (u, v) = (self.next_open01(), self.next_open01());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The stream for one parameter depends on the seed and the parameter's name only,
/// so adding a layer elsewhere does not change the other layers' weights.
fn stream(seed: u64, name: &str) -> SplitMix64 {
    // FNV-1a of the name.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    SplitMix64(seed ^ h)
}

/// Kaiming-normal (He et al. 2015, fan-in, ReLU gain): std = sqrt(2 / fan_in), with
/// fan_in = `shape[1]` × kernel area, as PyTorch's `kaiming_normal_` computes it.
/// Deterministic by seed and name; panics on an empty `shape`.
pub fn kaiming_normal(shape: Vec<usize>, seed: u64, name: &str) -> Tensor {
    let fan_in: usize = shape[1..].iter().product();
    let std = (2.0 / fan_in.max(1) as f64).sqrt();
    let mut rng = stream(seed, name);
    let n = shape.iter().product();
    Tensor {
        shape,
        data: (0..n).map(|_| (rng.next_normal() * std) as f32).collect(),
    }
}

/// Values uniform in [lo, hi), deterministic by seed and name; used to give BatchNorm
/// layers non-trivial statistics in tests and verification bundles.
pub fn uniform(shape: Vec<usize>, lo: f32, hi: f32, seed: u64, name: &str) -> Tensor {
    let mut rng = stream(seed, name);
    let n = shape.iter().product();
    let span = (hi - lo) as f64;
    Tensor {
        shape,
        data: (0..n)
            .map(|_| (lo as f64 + span * (1.0 - rng.next_open01())) as f32)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kaiming_is_deterministic_and_scaled_by_fan_in() {
        let a = kaiming_normal(vec![64, 32, 3, 3], 7, "x.weight");
        assert_eq!(a, kaiming_normal(vec![64, 32, 3, 3], 7, "x.weight"));
        assert_ne!(a, kaiming_normal(vec![64, 32, 3, 3], 8, "x.weight"));
        assert_ne!(a, kaiming_normal(vec![64, 32, 3, 3], 7, "y.weight"));
        let n = a.len() as f64;
        let mean = a.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = a
            .data
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        let expected = 2.0 / (32.0 * 9.0);
        // 18,432 samples: the sample variance is within a few percent of the truth.
        assert!(
            (var / expected - 1.0).abs() < 0.05,
            "variance {var} vs {expected}"
        );
        assert!(mean.abs() < 0.01);
    }

    #[test]
    fn params_keep_insertion_order_on_replace() {
        let mut p = Params::default();
        p.insert("b".into(), Tensor::zeros(vec![1]));
        p.insert("a".into(), Tensor::zeros(vec![2]));
        p.insert("b".into(), Tensor::zeros(vec![3]));
        let names: Vec<&str> = p.iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["b", "a"]);
        assert_eq!(p.get("b").unwrap().shape, [3]);
    }
}
