//! The kernel paths a whole-frame test runs: every one this host has, forced in turn.

use pixor_runtime::Kernels;

/// Every explicit path this host runs; each it lacks is recorded as skipped
/// (`pixor_testkit::skip`: named in the test command's summary, a failure where
/// `PIXOR_REQUIRE_ISA` names it).
pub fn kernel_paths(check: &str) -> Vec<Kernels> {
    Kernels::PATHS
        .into_iter()
        .filter(|&k| {
            k == Kernels::Portable
                || pixor_testkit::isa_runs_or_skip(check, k.name(), k.runs_here())
        })
        .collect()
}
