//! The runtime options `detect`, `verify`, `bench` and `inspect` share: where onnxruntime
//! and OpenVINO are, which kernels run, and the environment variables that set their
//! defaults.
//!
//! The runtime library reads no environment variable of its own; the binary does, here,
//! and refuses a value it does not take in one line naming the variable, so that a typo
//! never runs (and is never measured as) the default path under another name.

use std::ffi::OsString;
use std::path::PathBuf;

use anyhow::bail;
use pixor_runtime::{Backend, Kernels, ORT_LIBRARY_VARIABLE};

/// The default of `--kernels`.
pub const KERNELS_VARIABLE: &str = "PIXOR_KERNELS";

/// The default of `--openvino-lib`.
pub const OPENVINO_LIBRARY_VARIABLE: &str = "PIXOR_OPENVINO_LIB";

/// Variables earlier versions read to steer the kernels, now refused when set so that a
/// script relying on them learns it at once.
const RETIRED: [&str; 2] = ["PIXOR_DIRECT_CONV", "PIXOR_VOXELIZE_SIMD"];

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendName {
    /// tract, pure Rust (the default).
    Tract,
    /// onnxruntime, loaded from --ort-lib or $ORT_DYLIB_PATH.
    Ort,
    /// OpenVINO's CPU plugin in float32, loaded from --openvino-lib or $PIXOR_OPENVINO_LIB.
    Openvino,
}

/// Where the runtimes loaded at run time are (onnxruntime, OpenVINO).
#[derive(clap::Args)]
pub struct OrtArgs {
    /// onnxruntime shared library (the Python wheel's onnxruntime/capi/libonnxruntime.so.*);
    /// default: $ORT_DYLIB_PATH.
    #[arg(long, value_name = "PATH")]
    pub ort_lib: Option<PathBuf>,
    /// OpenVINO's C API library (the Python wheel's openvino/libs/libopenvino_c.so.*);
    /// default: $PIXOR_OPENVINO_LIB.
    #[arg(long, value_name = "PATH")]
    pub openvino_lib: Option<PathBuf>,
}

impl OrtArgs {
    /// The onnxruntime backend, refused up front when no library is named anywhere.
    pub fn backend(&self) -> anyhow::Result<Backend> {
        let unset = std::env::var_os(ORT_LIBRARY_VARIABLE).is_none_or(|v| v.is_empty());
        if self.ort_lib.is_none() && unset {
            bail!(
                "onnxruntime needs its shared library: pass --ort-lib PATH or set {ORT_LIBRARY_VARIABLE} \
                 (pip's onnxruntime ships it as site-packages/onnxruntime/capi/libonnxruntime.so.*)"
            );
        }
        Ok(Backend::Onnxruntime {
            library: self.ort_lib.clone(),
        })
    }

    /// The OpenVINO backend, refused up front when no library is named anywhere.
    pub fn openvino_backend(&self) -> anyhow::Result<Backend> {
        let library = self.openvino_lib.clone().or_else(|| {
            std::env::var_os(OPENVINO_LIBRARY_VARIABLE)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        });
        match library {
            Some(library) => Ok(Backend::Openvino { library }),
            None => bail!(
                "OpenVINO needs its C API library: pass --openvino-lib PATH or set {OPENVINO_LIBRARY_VARIABLE} \
                 (pip's openvino ships it as site-packages/openvino/libs/libopenvino_c.so.*)"
            ),
        }
    }

    pub fn select(&self, name: BackendName) -> anyhow::Result<Backend> {
        match name {
            BackendName::Tract => Ok(Backend::Tract),
            BackendName::Ort => self.backend(),
            BackendName::Openvino => self.openvino_backend(),
        }
    }
}

#[derive(clap::Args)]
pub struct KernelArgs {
    /// The instruction set of the runtime's own kernels: auto (the best this CPU has),
    /// avx512, avx2, neon or portable; a path the CPU lacks is refused.
    /// Default: $PIXOR_KERNELS, else auto.
    #[arg(long, value_name = "PATH", value_parser = parse_kernels)]
    pub kernels: Option<Kernels>,
}

fn parse_kernels(s: &str) -> Result<Kernels, String> {
    s.parse::<Kernels>().map_err(|e| e.to_string())
}

impl KernelArgs {
    /// `--kernels`, else `$PIXOR_KERNELS`, else auto; a retired steering variable set,
    /// or `PIXOR_KERNELS` set to a value it does not take, is an error.
    pub fn kernels(&self) -> anyhow::Result<Kernels> {
        let get = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
        kernels_from(
            self.kernels,
            get(KERNELS_VARIABLE),
            RETIRED.map(|name| (name, get(name))),
        )
    }
}

fn kernels_from(
    flag: Option<Kernels>,
    variable: Option<OsString>,
    retired: [(&str, Option<OsString>); 2],
) -> anyhow::Result<Kernels> {
    if let Some((name, value)) = retired.iter().find_map(|(n, v)| Some((n, v.as_ref()?))) {
        bail!(
            "the environment sets {name}={value:?}, which is no longer read: \
             choose the kernels with --kernels or {KERNELS_VARIABLE} (e.g. portable)"
        );
    }
    if let Some(kernels) = flag {
        return Ok(kernels);
    }
    match variable {
        None => Ok(Kernels::Auto),
        Some(value) => match value.to_str().map(str::parse::<Kernels>) {
            Some(Ok(kernels)) => Ok(kernels),
            _ => bail!(
                "the environment sets {KERNELS_VARIABLE}={value:?}, which is none of its values \
                 (auto, avx512, avx2, neon, portable, or unset)"
            ),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &str) -> Option<OsString> {
        Some(v.into())
    }

    const UNSET: [(&str, Option<OsString>); 2] =
        [("PIXOR_DIRECT_CONV", None), ("PIXOR_VOXELIZE_SIMD", None)];

    #[test]
    fn the_flag_wins_then_the_variable_then_auto() {
        assert_eq!(kernels_from(None, None, UNSET).unwrap(), Kernels::Auto);
        let variable = set("portable");
        assert_eq!(
            kernels_from(None, variable.clone(), UNSET).unwrap(),
            Kernels::Portable
        );
        let flag = Some(Kernels::Avx2);
        assert_eq!(kernels_from(flag, variable, UNSET).unwrap(), Kernels::Avx2);
    }

    #[test]
    fn a_typo_or_a_retired_variable_is_one_line_naming_it() {
        for typo in ["avx-512", "AVX2", "sse4.1", "none"] {
            let e = kernels_from(None, set(typo), UNSET)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("PIXOR_KERNELS={typo:?}")) && e.contains("avx512"),
                "{e}"
            );
            assert_eq!(e.lines().count(), 1);
        }
        let retired = [
            ("PIXOR_DIRECT_CONV", set("0")),
            ("PIXOR_VOXELIZE_SIMD", None),
        ];
        let e = kernels_from(Some(Kernels::Auto), None, retired)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("PIXOR_DIRECT_CONV=\"0\"") && e.contains("--kernels"),
            "{e}"
        );
    }
}
