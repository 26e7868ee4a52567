//! Which stages of the detector an exported graph holds, and the names that join them.
//!
//! The plain export holds the network alone: a BEV tensor in, the `cls` and `reg` maps
//! out. A self-contained export also holds the voxelizer ahead of it (input
//! [`POINTS_INPUT`]) and/or the decoder after it (outputs [`SCORES_OUTPUT`] and
//! [`BOXES_OUTPUT`]), in standard ONNX operators. Every node and initializer a stage adds
//! carries the stage's name prefix, so that a runtime can take the network back out.

use std::fmt;

use crate::ConfigError;

/// The ONNX `metadata_props` key naming the stages a graph holds (absent: the network only).
pub const STAGES_KEY: &str = "pixor.stages";
/// The input of a graph holding the voxelizer: `(N, 4)` float32 points, N symbolic.
pub const POINTS_INPUT: &str = "points";
/// The decoder's first output: the `K` best cells' scores, descending.
pub const SCORES_OUTPUT: &str = "scores";
/// The decoder's second output: `(K, 5)` boxes `x, y, yaw, w, l` in the LiDAR frame.
pub const BOXES_OUTPUT: &str = "boxes";
/// The voxelizer stage's last node, which writes the network's input tensor.
pub const BEV_NODE: &str = "pixor_preprocess/bev";
/// Name prefix of every node and initializer of the voxelizer stage.
pub const PREPROCESS_PREFIX: &str = "pixor_preprocess/";
/// Name prefix of every node and initializer of the decoder stage.
pub const DECODE_PREFIX: &str = "pixor_decode/";

/// The stages of the detector a graph holds besides the network.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stages {
    /// The voxelizer: points in, the BEV tensor built inside the graph.
    pub preprocess: bool,
    /// The decoder: the top `pre_nms_top_k` cells as scores and boxes out.
    pub decode: bool,
}

impl Stages {
    /// The plain export: the network alone.
    pub const NETWORK: Stages = Stages {
        preprocess: false,
        decode: false,
    };

    /// Whether the graph holds the network alone.
    pub fn is_network_only(self) -> bool {
        self == Self::NETWORK
    }

    /// Reads the value of [`STAGES_KEY`]: a comma-separated list of `preprocess`,
    /// `network` and `decode`, in that order, `network` always present.
    pub fn parse(value: &str) -> Result<Self, ConfigError> {
        let names: Vec<&str> = value.split(',').map(str::trim).collect();
        let stages = Stages {
            preprocess: names.contains(&"preprocess"),
            decode: names.contains(&"decode"),
        };
        if stages.to_string() != names.join(",") {
            return Err(ConfigError::Invalid(format!(
                "{STAGES_KEY} = {value:?}: expected \"{stages}\" (stages preprocess, network, decode, in that order)"
            )));
        }
        Ok(stages)
    }

    /// Finds [`STAGES_KEY`] among a model's metadata entries; [`Stages::NETWORK`] when absent.
    pub fn from_metadata<'a>(
        entries: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Self, ConfigError> {
        match entries.into_iter().find(|(k, _)| *k == STAGES_KEY) {
            Some((_, value)) => Self::parse(value),
            None => Ok(Self::NETWORK),
        }
    }
}

impl fmt::Display for Stages {
    /// The value written under [`STAGES_KEY`], e.g. `preprocess,network,decode`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pre = if self.preprocess { "preprocess," } else { "" };
        let post = if self.decode { ",decode" } else { "" };
        write!(f, "{pre}network{post}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_combination_round_trips_and_disorder_is_refused() {
        for preprocess in [false, true] {
            for decode in [false, true] {
                let s = Stages { preprocess, decode };
                assert_eq!(Stages::parse(&s.to_string()).unwrap(), s);
            }
        }
        for bad in [
            "",
            "decode,network",
            "preprocess",
            "network,network",
            "network,nms",
        ] {
            let e = Stages::parse(bad).unwrap_err().to_string();
            assert!(e.contains(STAGES_KEY), "{bad:?}: {e}");
        }
        assert_eq!(
            Stages::from_metadata([("other", "x")]).unwrap(),
            Stages::NETWORK
        );
    }
}
