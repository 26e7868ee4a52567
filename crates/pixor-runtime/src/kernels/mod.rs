//! The runtime's own compute kernels, each written once over [`simd::Simd`] and run on
//! the kernel path chosen at load time.
//!
//! [`direct_conv`] (1×1 and 3×3 convolutions with their bias, residual and ReLU),
//! [`direct_deconv`] (the FPN's 3×3 stride-2 transposed convolutions) and
//! [`stem_accumulate`] (the sparse stem's multiply-accumulate); the voxelizer's
//! classification lives with the voxelizer. [`cpu`] says which instruction sets the CPU
//! has, [`simd`] instantiates a kernel for one of them. The tests check every path this
//! host runs against a scalar definition.

pub(crate) mod cpu;
pub(crate) mod direct_conv;
pub(crate) mod direct_deconv;
pub(crate) mod simd;
pub(crate) mod stem_accumulate;

/// The explicit kernel paths a test checks: every one this host runs, and each one it
/// cannot run recorded as skipped (named in the test command's summary, and a failure
/// where `PIXOR_REQUIRE_ISA` names it).
#[cfg(test)]
pub(crate) fn paths_under_test(check: &str) -> Vec<crate::options::Kernels> {
    use crate::options::Kernels;
    Kernels::PATHS
        .into_iter()
        .filter(|&k| {
            k == Kernels::Portable
                || pixor_testkit::isa_runs_or_skip(check, k.name(), k.runs_here())
        })
        .collect()
}
