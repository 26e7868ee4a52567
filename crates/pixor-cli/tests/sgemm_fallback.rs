//! What a CPU without AVX-512 runs: the derived graph with `PIXOR_DIRECT_CONV=0` (3×3 units
//! left to tract, 1×1 units on the sgemm path) against the whole exported graph, with the
//! checks of `sparse_stem.rs`. Its own process without a test harness: the variable is
//! written while no other thread runs.

#[path = "sparse_stem.rs"]
mod sparse_stem;

use pixor_runtime::{Detector, DetectorOptions};

fn fused_units(model: &std::path::Path) -> usize {
    Detector::load(model, &DetectorOptions::default())
        .unwrap()
        .fused_conv_units()
}

fn cpu_has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    for model in [
        sparse_stem::golden_model(),
        sparse_stem::export_folded(dir.path()),
    ] {
        let with_direct = fused_units(&model);
        // SAFETY (of the environment writes): this process runs no other thread here.
        std::env::set_var("PIXOR_DIRECT_CONV", "0");
        let without = fused_units(&model);
        let avx512 = cpu_has_avx512();
        assert!(
            !avx512 || without < with_direct,
            "{}: PIXOR_DIRECT_CONV=0 kept the 3×3 units ({without} units, {with_direct} with)",
            model.display()
        );
        sparse_stem::check_sequence(&model);
        std::env::remove_var("PIXOR_DIRECT_CONV");
        println!("sgemm fallback: {} computes what the whole graph computes ({without} units, {with_direct} with AVX-512)", model.display());
    }
}
