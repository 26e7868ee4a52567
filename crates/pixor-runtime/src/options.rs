//! What a caller chooses when it loads a [`crate::Detector`]: threads, backend, kernels, graph.
//!
//! Every choice is an argument: the runtime reads no environment variable (but for the
//! onnxruntime library's path, behind the `ort` feature), so two detectors in one
//! process can differ and a test can force each kernel path in turn.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use crate::backends::Backend;
use crate::error::OptionsError;

/// How a [`crate::Detector`] is loaded and run. `Default` is one thread, tract, the best
/// kernels this CPU has, the optimized graph and the model's own thresholds.
///
/// The struct is `#[non_exhaustive]`: start from [`DetectorOptions::default`] and set
/// the fields you need (or chain the `with_*` setters), so that new options do not break
/// callers.
#[derive(Debug, Clone, Default)]
#[non_exhaustive]
pub struct DetectorOptions {
    /// Where the voxelizer, the sparse stem and the network run their parallel work.
    pub threads: Threads,
    /// The runtime that computes the network.
    pub backend: Backend,
    /// Which of the runtime's own kernel paths run (tract backend and voxelizer).
    pub kernels: Kernels,
    /// Whether the runtime replaces parts of the graph with its own computations.
    pub graph: GraphMode,
    /// Overrides the model's score threshold, in `[0, 1]`.
    pub score_threshold: Option<f32>,
    /// Overrides the model's NMS IoU threshold, in `[0, 1]`.
    pub nms_iou: Option<f32>,
}

impl DetectorOptions {
    /// These options on `threads` threads of a pool of the detector's own.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = Threads::Count(threads);
        self
    }

    /// These options on the caller's rayon `pool`, shared with whatever else runs there.
    pub fn with_pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.threads = Threads::Pool(pool);
        self
    }

    /// These options with `backend` computing the network.
    pub fn with_backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self
    }

    /// These options with the kernel paths `kernels`.
    pub fn with_kernels(mut self, kernels: Kernels) -> Self {
        self.kernels = kernels;
        self
    }

    /// These options with the graph run as `graph` says.
    pub fn with_graph(mut self, graph: GraphMode) -> Self {
        self.graph = graph;
        self
    }

    /// These options with the model's score threshold replaced.
    pub fn with_score_threshold(mut self, threshold: f32) -> Self {
        self.score_threshold = Some(threshold);
        self
    }

    /// These options with the model's NMS IoU threshold replaced.
    pub fn with_nms_iou(mut self, iou: f32) -> Self {
        self.nms_iou = Some(iou);
        self
    }
}

/// Where a detector's parallel work runs: one pool in all, for every stage.
#[derive(Clone)]
pub enum Threads {
    /// A pool of this many worker threads that the detector starts and owns (at least
    /// one; `Count(1)` runs everything on the calling thread's single worker).
    Count(usize),
    /// The caller's rayon pool, shared with whatever else the caller runs on it; the
    /// detector's stages split their work over its threads.
    Pool(Arc<rayon::ThreadPool>),
}

impl Default for Threads {
    fn default() -> Self {
        Threads::Count(1)
    }
}

impl fmt::Debug for Threads {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Threads::Count(n) => f.debug_tuple("Count").field(n).finish(),
            Threads::Pool(pool) => f
                .debug_struct("Pool")
                .field("threads", &pool.current_num_threads())
                .finish(),
        }
    }
}

/// Whether the runtime derives faster computations from the graph at load time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum GraphMode {
    /// The sparse first convolutions, the fused convolution units and the transposed
    /// convolutions on the runtime's kernels, wherever the graph has their patterns
    /// (tract backend; onnxruntime always runs the file as it is).
    #[default]
    Optimized,
    /// The exported graph exactly as it is, on tract's own kernels.
    AsExported,
}

/// Which instruction set the runtime's own kernels use: the direct convolutions, the
/// transposed convolutions, the sparse stem's multiply-accumulate and the voxelizer's
/// point classification, each written once and instantiated for every path.
///
/// [`Kernels::Auto`] takes the best the CPU has; naming one forces it, so that a machine
/// can run, test and measure what other CPUs run. Forcing one the CPU (or the build's
/// architecture) lacks is refused when the detector loads ([`OptionsError::Kernels`]).
/// Every path computes the same results within float rounding (`pixor verify`'s
/// tolerances), and the voxelizer's bit for bit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Kernels {
    /// The best path this CPU runs: AVX-512, else AVX2 + FMA on x86-64; NEON on aarch64.
    #[default]
    Auto,
    /// x86-64 with AVX-512F.
    Avx512,
    /// x86-64 with AVX2 and FMA.
    Avx2,
    /// aarch64 with NEON.
    Neon,
    /// No explicit SIMD: the same kernels over plain Rust arrays, whatever the compiler
    /// makes of them. Runs everywhere; the slowest.
    Portable,
}

impl Kernels {
    /// Every explicit path, fastest first.
    pub const PATHS: [Kernels; 4] = [
        Kernels::Avx512,
        Kernels::Avx2,
        Kernels::Neon,
        Kernels::Portable,
    ];

    /// The name the CLI and reports use: `auto`, `avx512`, `avx2`, `neon`, `portable`.
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Auto => "auto",
            Kernels::Avx512 => "avx512",
            Kernels::Avx2 => "avx2",
            Kernels::Neon => "neon",
            Kernels::Portable => "portable",
        }
    }

    /// Whether this CPU runs the path (`Auto` and `Portable` always do). Checks the CPU
    /// features each time (std caches them).
    pub fn runs_here(self) -> bool {
        match self {
            Kernels::Auto | Kernels::Portable => true,
            Kernels::Avx512 => crate::kernels::cpu::has_avx512(),
            Kernels::Avx2 => crate::kernels::cpu::has_avx2_fma(),
            Kernels::Neon => crate::kernels::cpu::has_neon(),
        }
    }

    /// The explicit paths this CPU runs, fastest first (`Portable` always last).
    pub fn available() -> Vec<Kernels> {
        Self::PATHS.into_iter().filter(|k| k.runs_here()).collect()
    }

    /// The explicit path this choice runs here: `Auto` becomes the fastest available.
    pub fn resolve(self) -> Result<Kernels, OptionsError> {
        match self {
            Kernels::Auto => Ok(Self::available()[0]),
            k if k.runs_here() => Ok(k),
            k => Err(OptionsError::Kernels {
                requested: k,
                available: Self::available(),
            }),
        }
    }
}

impl fmt::Display for Kernels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name [`Kernels::from_str`] does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown kernel path {given:?} (auto, avx512, avx2, neon or portable)")]
pub struct UnknownKernels {
    /// The name as given.
    pub given: String,
}

impl FromStr for Kernels {
    type Err = UnknownKernels;

    /// Parses [`Kernels::name`]'s names, exactly.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        std::iter::once(Kernels::Auto)
            .chain(Self::PATHS)
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownKernels {
                given: s.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_anything_else_is_refused() {
        for k in std::iter::once(Kernels::Auto).chain(Kernels::PATHS) {
            assert_eq!(k.name().parse::<Kernels>(), Ok(k));
        }
        for typo in ["AVX512", "avx-512", "sse4.1", "", " auto", "none"] {
            let e = typo.parse::<Kernels>().unwrap_err();
            assert_eq!(e.given, typo);
            assert!(
                e.to_string().contains("avx512, avx2, neon or portable"),
                "{e}"
            );
        }
    }

    #[test]
    fn auto_resolves_to_the_first_available_path_and_portable_always_runs() {
        let available = Kernels::available();
        assert_eq!(available.last(), Some(&Kernels::Portable));
        assert_eq!(Kernels::Auto.resolve(), Ok(available[0]));
        for k in Kernels::PATHS {
            match k.resolve() {
                Ok(resolved) => assert!(resolved == k && available.contains(&k)),
                Err(OptionsError::Kernels { requested, .. }) => {
                    assert!(requested == k && !available.contains(&k))
                }
                Err(other) => panic!("{k}: {other}"),
            }
        }
    }
}
