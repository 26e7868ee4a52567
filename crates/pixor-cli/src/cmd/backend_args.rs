//! The runtime options `detect` and `verify` share: threads, and where onnxruntime is.

use std::path::PathBuf;

use anyhow::bail;
use pixor_runtime::onnxruntime::DYLIB_ENV;
use pixor_runtime::Backend;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendName {
    /// tract, pure Rust (the default).
    Tract,
    /// onnxruntime, loaded from --ort-lib or $ORT_DYLIB_PATH.
    Ort,
}

#[derive(clap::Args)]
pub struct OrtArgs {
    /// onnxruntime shared library (the Python wheel's onnxruntime/capi/libonnxruntime.so.*);
    /// default: $ORT_DYLIB_PATH.
    #[arg(long, value_name = "PATH")]
    pub ort_lib: Option<PathBuf>,
}

impl OrtArgs {
    /// The onnxruntime backend, refused up front when no library is named anywhere.
    pub fn backend(&self) -> anyhow::Result<Backend> {
        if self.ort_lib.is_none() && std::env::var_os(DYLIB_ENV).is_none_or(|v| v.is_empty()) {
            bail!(
                "onnxruntime needs its shared library: pass --ort-lib PATH or set {DYLIB_ENV} \
                 (pip's onnxruntime ships it as site-packages/onnxruntime/capi/libonnxruntime.so.*)"
            );
        }
        Ok(Backend::Onnxruntime {
            library: self.ort_lib.clone(),
        })
    }

    pub fn select(&self, name: BackendName) -> anyhow::Result<Backend> {
        match name {
            BackendName::Tract => Ok(Backend::Tract),
            BackendName::Ort => self.backend(),
        }
    }
}
