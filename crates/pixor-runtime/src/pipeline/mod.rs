//! The per-frame stages around the network: voxelize a sweep, decode the output maps.
//!
//! Both read their constants from the model's `pixor.config` once and then run frame
//! after frame without allocating more than a frame's growth. [`output_map`] holds the
//! one definition of the output cells' reference points and target normalization that
//! the decoder and the (training-side) encoder share.

pub mod decode;
pub mod encode;
pub(crate) mod output_map;
pub mod voxelize;
