//! What the runtime derives from an exported graph at load time.
//!
//! [`model`] reads the ONNX file and checks it against its own `pixor.config`, after
//! [`stages`] took the network out of a self-contained export. The rest
//! find patterns in the graph ([`onnx`] reads its structure) and replace them with the
//! runtime's own computations: the sparse first convolutions ahead of tract's plan
//! ([`sparse_stem`]), the convolution units ([`fused_conv`]) and the FPN's transposed
//! convolutions ([`fused_deconv`]) as nodes inside it, spliced in where [`plan`] builds
//! tract's plan. The ONNX file itself is never changed: a graph that does not match a
//! pattern runs on tract as exported.

pub(crate) mod fused_conv;
pub(crate) mod fused_deconv;
pub(crate) mod model;
pub(crate) mod onnx;
pub(crate) mod plan;
pub(crate) mod sparse_stem;
pub(crate) mod stages;
