//! Status codes, the per-thread last error, and the guard that keeps panics on the Rust side.

use std::cell::RefCell;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// What a call did. Anything but `PIXOR_OK` leaves its reason in `pixor_last_error`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixorStatus {
    /// Success.
    PixorOk = 0,
    /// A null pointer where one was required, a length that overflows, or an option
    /// outside its range.
    PixorErrorInvalidArgument = 1,
    /// The model could not be read or is not a model `pixor export` wrote.
    PixorErrorModel = 2,
    /// The options do not fit this CPU or this model (a kernel path the CPU lacks).
    PixorErrorOptions = 3,
    /// The frame could not be processed; the detector stays usable for the next one.
    PixorErrorDetect = 4,
    /// More boxes were detected than the array holds: the best that fit were written and
    /// the count says how many there were.
    PixorErrorBufferTooSmall = 5,
    /// A bug in the library (a Rust panic, caught at the boundary).
    PixorErrorPanic = 6,
}

/// A failure on its way to the caller: its status and its one line.
#[derive(Debug)]
pub(crate) struct Failure {
    pub(crate) status: PixorStatus,
    pub(crate) message: String,
}

impl Failure {
    pub(crate) fn new(status: PixorStatus, message: impl Into<String>) -> Self {
        Failure {
            status,
            message: message.into(),
        }
    }

    /// An error and its causes as one line, as the `pixor` command prints them.
    pub(crate) fn from_error(status: PixorStatus, error: &dyn std::error::Error) -> Self {
        Failure::new(status, pixor_runtime::one_line(error))
    }
}

thread_local! {
    static LAST_ERROR: RefCell<Option<CString>> = const { RefCell::new(None) };
}

fn set_last_error(message: &str) {
    // A message holds no NUL (it was escaped); should one slip through, cut it there
    // rather than lose the message.
    let bytes: Vec<u8> = message.bytes().take_while(|&b| b != 0).collect();
    let text = CString::new(bytes).expect("NUL bytes were cut");
    LAST_ERROR.with(|last| *last.borrow_mut() = Some(text));
}

/// Runs one entry point's body: its failure, or a panic, becomes a status and the
/// thread's last error.
pub(crate) fn guard(body: impl FnOnce() -> Result<(), Failure>) -> PixorStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => PixorStatus::PixorOk,
        Ok(Err(failure)) => {
            set_last_error(&failure.message);
            failure.status
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_string());
            set_last_error(&format!(
                "internal error in libpixor_capi (please report): {what}"
            ));
            PixorStatus::PixorErrorPanic
        }
    }
}

/// The reason for this thread's last failed call, one line of UTF-8; NULL if no call on
/// this thread has failed. The text stays valid until the next failure on this thread.
#[no_mangle]
pub extern "C" fn pixor_last_error() -> *const c_char {
    LAST_ERROR.with(|last| match &*last.borrow() {
        Some(text) => text.as_ptr(),
        None => std::ptr::null(),
    })
}

/// The library's version, e.g. "0.1.0"; a static string.
#[no_mangle]
pub extern "C" fn pixor_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last_error() -> String {
        let text = pixor_last_error();
        assert!(!text.is_null());
        unsafe { CStr::from_ptr(text) }
            .to_str()
            .unwrap()
            .to_string()
    }

    #[test]
    fn a_panic_is_a_status_and_a_message_not_an_unwind() {
        let status = guard(|| panic!("the index was {}", 7));
        assert_eq!(status, PixorStatus::PixorErrorPanic);
        assert!(last_error().contains("the index was 7"), "{}", last_error());
    }

    #[test]
    fn causes_join_once_on_one_line() {
        #[derive(Debug)]
        struct Outer(std::io::Error);
        impl std::fmt::Display for Outer {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "model.onnx: cannot read")
            }
        }
        impl std::error::Error for Outer {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let error = Outer(std::io::Error::other("no such\nfile"));
        let status = guard(|| Err(Failure::from_error(PixorStatus::PixorErrorModel, &error)));
        assert_eq!(status, PixorStatus::PixorErrorModel);
        assert_eq!(last_error(), "model.onnx: cannot read: no such\\nfile");
    }

    #[test]
    fn each_thread_keeps_its_own_last_error() {
        guard(|| Err(Failure::new(PixorStatus::PixorErrorDetect, "here")));
        std::thread::spawn(|| assert!(pixor_last_error().is_null()))
            .join()
            .unwrap();
        assert_eq!(last_error(), "here");
    }

    #[test]
    fn the_version_is_the_crates() {
        let version = unsafe { CStr::from_ptr(pixor_version()) };
        assert_eq!(version.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
    }
}
