//! The runtime's own compute kernels, chosen at load time from what the CPU has.
//!
//! Each kernel has a portable definition its vector paths are tested against:
//! [`direct_conv`] (1×1 and 3×3 convolutions with their bias, residual and ReLU),
//! [`direct_deconv`] (the FPN's 3×3 stride-2 transposed convolutions) and
//! [`stem_accumulate`] (the sparse stem's multiply-accumulate).

pub(crate) mod direct_conv;
pub(crate) mod direct_deconv;
pub(crate) mod stem_accumulate;
