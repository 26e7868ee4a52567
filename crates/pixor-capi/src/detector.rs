//! The detector's entry points: options, loading, detecting into the caller's boxes, freeing.

use std::ffi::{c_char, CStr};
use std::time::Duration;

use pixor_runtime::{Detection, Detector, DetectorOptions, Kernels, RuntimeError, StageTimings};

use crate::status::{guard, Failure, PixorStatus};

/// `PixorOptions::kernels`: the best path this CPU has.
pub const PIXOR_KERNELS_AUTO: u32 = 0;
/// `PixorOptions::kernels`: x86-64 AVX-512 (refused where the CPU lacks it).
pub const PIXOR_KERNELS_AVX512: u32 = 1;
/// `PixorOptions::kernels`: x86-64 AVX2 + FMA.
pub const PIXOR_KERNELS_AVX2: u32 = 2;
/// `PixorOptions::kernels`: aarch64 NEON.
pub const PIXOR_KERNELS_NEON: u32 = 3;
/// `PixorOptions::kernels`: no explicit SIMD; runs everywhere, the slowest.
pub const PIXOR_KERNELS_PORTABLE: u32 = 4;

/// How a detector runs. Start from `pixor_options_default` and change fields, so that
/// a field added later keeps its default.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PixorOptions {
    /// Worker threads of the detector's own pool, 1 to 256: every stage runs on it.
    pub threads: u32,
    /// One of the `PIXOR_KERNELS_*` values.
    pub kernels: u32,
    /// The score a box needs, in [0, 1]; NaN keeps the model's.
    pub score_threshold: f32,
    /// The IoU above which NMS drops the lower-scored box, in [0, 1]; NaN keeps the model's.
    pub nms_iou: f32,
}

/// One detected car in the LiDAR frame, as `pixor detect` writes it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixorBox {
    /// Centre along x, metres.
    pub x: f64,
    /// Centre along y, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from +x, along the length `l`.
    pub yaw: f64,
    /// Width, metres.
    pub w: f64,
    /// Length, metres.
    pub l: f64,
    /// The network's score, in [0, 1].
    pub score: f32,
}

/// Wall time of each stage of the last frame, in seconds.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PixorTimings {
    /// Points to the network's input.
    pub voxelize: f64,
    /// The network.
    pub network: f64,
    /// Decoding the maps and oriented NMS.
    pub decode_nms: f64,
    /// The three together.
    pub total: f64,
}

/// A loaded model and what its last frame gave; opaque to C.
pub struct PixorDetector {
    detector: Detector,
    boxes: Vec<PixorBox>,
    timings: PixorTimings,
}

impl From<&Detection> for PixorBox {
    fn from(d: &Detection) -> Self {
        PixorBox {
            x: d.x,
            y: d.y,
            yaw: d.yaw,
            w: d.w,
            l: d.l,
            score: d.score,
        }
    }
}

impl From<StageTimings> for PixorTimings {
    fn from(t: StageTimings) -> Self {
        let seconds = |d: Duration| d.as_secs_f64();
        PixorTimings {
            voxelize: seconds(t.voxelize),
            network: seconds(t.network),
            decode_nms: seconds(t.decode_nms),
            total: seconds(t.total()),
        }
    }
}

/// The default options: one thread, the best kernels, the model's thresholds.
#[no_mangle]
pub extern "C" fn pixor_options_default() -> PixorOptions {
    PixorOptions {
        threads: 1,
        kernels: PIXOR_KERNELS_AUTO,
        score_threshold: f32::NAN,
        nms_iou: f32::NAN,
    }
}

fn invalid(message: impl Into<String>) -> Failure {
    Failure::new(PixorStatus::PixorErrorInvalidArgument, message)
}

fn runtime_failure(error: &RuntimeError) -> Failure {
    let status = match error {
        RuntimeError::Model(_) => PixorStatus::PixorErrorModel,
        RuntimeError::Options(_) => PixorStatus::PixorErrorOptions,
        _ => PixorStatus::PixorErrorDetect,
    };
    Failure::from_error(status, error)
}

/// The runtime's options from the caller's; a null pointer is the defaults.
///
/// # Safety
/// `options` is null or points to a `PixorOptions`.
unsafe fn runtime_options(options: *const PixorOptions) -> Result<DetectorOptions, Failure> {
    // SAFETY: the caller's contract.
    let options = unsafe { options.as_ref() }
        .copied()
        .unwrap_or_else(|| pixor_options_default());
    if !(1..=256).contains(&options.threads) {
        return Err(invalid(format!(
            "options.threads is {}, expected 1 to 256",
            options.threads
        )));
    }
    let kernels = match options.kernels {
        PIXOR_KERNELS_AUTO => Kernels::Auto,
        PIXOR_KERNELS_AVX512 => Kernels::Avx512,
        PIXOR_KERNELS_AVX2 => Kernels::Avx2,
        PIXOR_KERNELS_NEON => Kernels::Neon,
        PIXOR_KERNELS_PORTABLE => Kernels::Portable,
        other => {
            return Err(invalid(format!(
                "options.kernels is {other}, expected one of the PIXOR_KERNELS_* values (0 to 4)"
            )))
        }
    };
    let mut runtime = DetectorOptions::default()
        .with_threads(options.threads as usize)
        .with_kernels(kernels);
    if !options.score_threshold.is_nan() {
        runtime = runtime.with_score_threshold(options.score_threshold);
    }
    if !options.nms_iou.is_nan() {
        runtime = runtime.with_nms_iou(options.nms_iou);
    }
    Ok(runtime)
}

/// Hands a loaded detector to the caller.
///
/// # Safety
/// `out` is a valid pointer to write to.
unsafe fn hand_over(detector: Detector, out: *mut *mut PixorDetector) {
    let handle = Box::new(PixorDetector {
        detector,
        boxes: Vec::new(),
        timings: PixorTimings::default(),
    });
    // SAFETY: the caller's contract.
    unsafe { *out = Box::into_raw(handle) };
}

/// Loads the model at `path` (a NUL-terminated UTF-8 path to an `.onnx` file `pixor
/// export` wrote) with `options` (NULL: the defaults), and stores the detector in `*out`;
/// `*out` is left untouched on failure. Loading is the expensive step: do it once.
///
/// # Safety
/// `path` is a NUL-terminated string; `options` is null or valid; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn pixor_detector_load(
    path: *const c_char,
    options: *const PixorOptions,
    out: *mut *mut PixorDetector,
) -> PixorStatus {
    guard(|| {
        if path.is_null() || out.is_null() {
            return Err(invalid(
                "pixor_detector_load: path and out must not be NULL",
            ));
        }
        // SAFETY: the caller's contract.
        let path = unsafe { CStr::from_ptr(path) }
            .to_str()
            .map_err(|_| invalid("pixor_detector_load: the path is not UTF-8"))?;
        // SAFETY: the caller's contract.
        let options = unsafe { runtime_options(options) }?;
        let detector = Detector::load(path, &options).map_err(|e| runtime_failure(&e))?;
        // SAFETY: `out` was checked non-null; the caller's contract makes it writable.
        unsafe { hand_over(detector, out) };
        Ok(())
    })
}

/// Loads a model from `len` bytes at `bytes` (an `.onnx` file's contents; the library
/// keeps no pointer to them). `name` (NUL-terminated, may be NULL) names the model in
/// error messages. Otherwise as `pixor_detector_load`.
///
/// # Safety
/// `bytes` points to `len` readable bytes; `name` is null or NUL-terminated; `options` is
/// null or valid; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn pixor_detector_from_bytes(
    bytes: *const u8,
    len: usize,
    name: *const c_char,
    options: *const PixorOptions,
    out: *mut *mut PixorDetector,
) -> PixorStatus {
    guard(|| {
        if bytes.is_null() || out.is_null() {
            return Err(invalid(
                "pixor_detector_from_bytes: bytes and out must not be NULL",
            ));
        }
        // SAFETY: the caller's contract.
        let model = unsafe { std::slice::from_raw_parts(bytes, len) };
        let name = if name.is_null() {
            "<model bytes>".to_string()
        } else {
            // SAFETY: the caller's contract.
            unsafe { CStr::from_ptr(name) }
                .to_string_lossy()
                .into_owned()
        };
        // SAFETY: the caller's contract.
        let options = unsafe { runtime_options(options) }?;
        let detector =
            Detector::from_bytes_named(model, &name, &options).map_err(|e| runtime_failure(&e))?;
        // SAFETY: `out` was checked non-null; the caller's contract makes it writable.
        unsafe { hand_over(detector, out) };
        Ok(())
    })
}

/// Writes the best `min(count, capacity)` boxes of `found` into `boxes` and `count` into
/// `*found`.
///
/// # Safety
/// `boxes` is valid for `capacity` writes (or `capacity` is 0); `found` is writable.
unsafe fn copy_out(
    all: &[PixorBox],
    boxes: *mut PixorBox,
    capacity: usize,
    found: *mut usize,
) -> Result<(), Failure> {
    let written = all.len().min(capacity);
    if written > 0 {
        // SAFETY: the caller's contract; `written` ≤ `capacity`.
        unsafe { std::ptr::copy_nonoverlapping(all.as_ptr(), boxes, written) };
    }
    // SAFETY: the caller's contract.
    unsafe { *found = all.len() };
    if all.len() > capacity {
        return Err(Failure::new(
            PixorStatus::PixorErrorBufferTooSmall,
            format!(
                "{} boxes were detected and the array holds {capacity}: the best {capacity} were written",
                all.len()
            ),
        ));
    }
    Ok(())
}

/// Detects cars in one sweep: `n_points` points of four floats each (x, y, z,
/// reflectance, the LiDAR frame), as a KITTI `.bin` holds them. Writes the boxes NMS
/// kept, best first, into `boxes` (room for `capacity`) and their number into `*found`.
/// Where `*found` > `capacity` the best `capacity` were written and the status is
/// `PIXOR_ERROR_BUFFER_TOO_SMALL`; `pixor_detector_copy_boxes` then fetches them all
/// without detecting again. A frame that fails leaves the detector usable.
///
/// # Safety
/// `detector` came from a load function and is not used by another thread meanwhile;
/// `points` points to `4 * n_points` readable floats (or `n_points` is 0); `boxes` is
/// valid for `capacity` writes (or `capacity` is 0); `found` is writable.
#[no_mangle]
pub unsafe extern "C" fn pixor_detect(
    detector: *mut PixorDetector,
    points: *const f32,
    n_points: usize,
    boxes: *mut PixorBox,
    capacity: usize,
    found: *mut usize,
) -> PixorStatus {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { detector.as_mut() }
            .ok_or_else(|| invalid("pixor_detect: detector must not be NULL"))?;
        if found.is_null()
            || (points.is_null() && n_points > 0)
            || (boxes.is_null() && capacity > 0)
        {
            return Err(invalid(
                "pixor_detect: found must not be NULL, nor points or boxes where their count is not 0",
            ));
        }
        if n_points
            .checked_mul(4 * size_of::<f32>())
            .is_none_or(|b| b > isize::MAX as usize)
        {
            return Err(invalid(format!(
                "pixor_detect: {n_points} points do not fit in memory"
            )));
        }
        let points: &[[f32; 4]] = if n_points == 0 {
            &[]
        } else {
            // SAFETY: the caller's contract; `[f32; 4]` has the alignment of `f32`.
            unsafe { std::slice::from_raw_parts(points.cast(), n_points) }
        };
        handle.boxes.clear();
        handle.timings = PixorTimings::default();
        let frame = handle
            .detector
            .detect(points)
            .map_err(|e| runtime_failure(&e))?;
        handle
            .boxes
            .extend(frame.detections.iter().map(PixorBox::from));
        handle.timings = frame.timings.into();
        // SAFETY: the caller's contract.
        unsafe { copy_out(&handle.boxes, boxes, capacity, found) }
    })
}

/// Copies the last frame's boxes again, as `pixor_detect` wrote them (none after a
/// failed frame): for a caller whose array was too small.
///
/// # Safety
/// As `pixor_detect` for `detector`, `boxes` and `found`.
#[no_mangle]
pub unsafe extern "C" fn pixor_detector_copy_boxes(
    detector: *const PixorDetector,
    boxes: *mut PixorBox,
    capacity: usize,
    found: *mut usize,
) -> PixorStatus {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { detector.as_ref() }
            .ok_or_else(|| invalid("pixor_detector_copy_boxes: detector must not be NULL"))?;
        if found.is_null() || (boxes.is_null() && capacity > 0) {
            return Err(invalid(
                "pixor_detector_copy_boxes: found must not be NULL, nor boxes where capacity is not 0",
            ));
        }
        // SAFETY: the caller's contract.
        unsafe { copy_out(&handle.boxes, boxes, capacity, found) }
    })
}

/// The stage timings of the last frame (zeros after a failed one) into `*out`.
///
/// # Safety
/// `detector` came from a load function; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn pixor_detector_last_timings(
    detector: *const PixorDetector,
    out: *mut PixorTimings,
) -> PixorStatus {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { detector.as_ref() }
            .ok_or_else(|| invalid("pixor_detector_last_timings: detector must not be NULL"))?;
        // SAFETY: the caller's contract.
        let out = unsafe { out.as_mut() }
            .ok_or_else(|| invalid("pixor_detector_last_timings: out must not be NULL"))?;
        *out = handle.timings;
        Ok(())
    })
}

/// Releases a detector and everything it holds; NULL is ignored.
///
/// # Safety
/// `detector` is null or came from a load function and is not used again.
#[no_mangle]
pub unsafe extern "C" fn pixor_detector_free(detector: *mut PixorDetector) {
    if !detector.is_null() {
        // A panic in a destructor must not unwind into C either; there is nothing to
        // report it to, so it is dropped.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            // SAFETY: the caller's contract: the pointer came from `Box::into_raw`.
            drop(unsafe { Box::from_raw(detector) });
        }));
    }
}
