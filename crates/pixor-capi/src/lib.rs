//! A C API for the PIXOR deploy runtime: what a C or C++ perception process links to
//! detect cars in LiDAR sweeps.
//!
//! The header `include/pixor.h` is generated from this crate by cbindgen (the crate's
//! `header` test fails when it is out of date). A program loads a detector once, from a
//! file or from bytes, then detects frame after frame into an array of boxes it owns:
//!
//! ```c
//! PixorOptions options = pixor_options_default();
//! options.threads = 2;
//! PixorDetector *detector = NULL;
//! if (pixor_detector_load("model.onnx", &options, &detector) != PIXOR_OK) {
//!     fprintf(stderr, "%s\n", pixor_last_error());
//!     return 1;
//! }
//! PixorBox boxes[64];
//! size_t found = 0;
//! PixorStatus status = pixor_detect(detector, points, n_points, boxes, 64, &found);
//! // PIXOR_ERROR_BUFFER_TOO_SMALL: `found` boxes were detected, the best 64 written;
//! // pixor_detector_copy_boxes fetches them all into a larger array.
//! pixor_detector_free(detector);
//! ```
//!
//! # Contract
//!
//! - Every function returns a `PixorStatus`; on anything but `PIXOR_OK` the reason is
//!   one line in `pixor_last_error`, kept per thread until that thread's next failure.
//! - No Rust panic crosses the boundary: one is caught and reported as `PIXOR_ERROR_PANIC`.
//! - The caller owns every buffer it passes and says how long it is; the library writes
//!   no further. It owns the detector, which `pixor_detector_free` releases.
//! - A detector may move between threads but is used by one at a time; each thread that
//!   detects concurrently needs its own.
//! - Options are plain values (`PixorOptions`); the library reads no environment
//!   variable.
//!
//! examples/c/detect.c is a whole program.

mod detector;
mod status;

pub use detector::{
    pixor_detect, pixor_detector_copy_boxes, pixor_detector_free, pixor_detector_from_bytes,
    pixor_detector_last_timings, pixor_detector_load, pixor_options_default, PixorBox,
    PixorDetector, PixorOptions, PixorTimings, PIXOR_KERNELS_AUTO, PIXOR_KERNELS_AVX2,
    PIXOR_KERNELS_AVX512, PIXOR_KERNELS_NEON, PIXOR_KERNELS_PORTABLE,
};
pub use status::{pixor_last_error, pixor_version, PixorStatus};
