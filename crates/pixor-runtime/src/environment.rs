//! The environment variables that steer the runtime's kernel choice, read and checked in one place.
//!
//! Both exist so that a machine can run, and measure, what other CPUs run:
//! `PIXOR_DIRECT_CONV=0` keeps the convolutions and transposed convolutions off the
//! AVX-512 direct kernels, and
//! `PIXOR_VOXELIZE_SIMD` caps the voxelizer's classification at `sse4.1` or `none` (the
//! portable path). A value neither takes is an error ([`Detector`] and [`Voxelizer`]
//! refuse to start), not ignored: a typo would otherwise run, and be measured as, the
//! default path under the name of another. An empty value counts as unset.
//!
//! [`Detector`]: crate::Detector
//! [`Voxelizer`]: crate::pipeline::voxelize::Voxelizer

use std::ffi::OsString;

/// `0` keeps the convolutions, the transposed ones and the sparse stem off the runtime's
/// AVX-512 kernels.
pub const DIRECT_CONV: &str = "PIXOR_DIRECT_CONV";
/// `sse4.1` or `none` caps the voxelizer's classification path.
pub const VOXELIZE_SIMD: &str = "PIXOR_VOXELIZE_SIMD";

/// A steering variable set to a value it does not take.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the environment sets {variable}={value:?}, which is none of its values ({accepted})")]
pub struct EnvironmentError {
    pub variable: &'static str,
    /// The value as set (lossily, if it is not UTF-8).
    pub value: String,
    /// The values it takes, as a reader would type them.
    pub accepted: &'static str,
}

/// The most capable voxelizer classification path the environment allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdCap {
    /// Whatever the CPU has best (unset, or `avx512`).
    Best,
    /// At most SSE4.1 (`sse4.1`).
    Sse41,
    /// The portable path (`none`).
    Portable,
}

/// `PIXOR_VOXELIZE_SIMD` as set now.
pub fn voxelize_simd_cap() -> Result<SimdCap, EnvironmentError> {
    parse_simd_cap(std::env::var_os(VOXELIZE_SIMD))
}

/// Whether `PIXOR_DIRECT_CONV` allows the direct kernels (it does unless it is `0`).
pub fn direct_conv_allowed() -> Result<bool, EnvironmentError> {
    parse_direct_conv(std::env::var_os(DIRECT_CONV))
}

/// Checks every steering variable.
pub fn check() -> Result<(), EnvironmentError> {
    voxelize_simd_cap()?;
    direct_conv_allowed()?;
    Ok(())
}

fn parse_simd_cap(value: Option<OsString>) -> Result<SimdCap, EnvironmentError> {
    match value.as_ref().map(|v| v.to_str()) {
        None | Some(Some("" | "avx512")) => Ok(SimdCap::Best),
        Some(Some("sse4.1")) => Ok(SimdCap::Sse41),
        Some(Some("none")) => Ok(SimdCap::Portable),
        Some(_) => Err(unknown(
            VOXELIZE_SIMD,
            value,
            "avx512, sse4.1, none, or unset",
        )),
    }
}

fn parse_direct_conv(value: Option<OsString>) -> Result<bool, EnvironmentError> {
    match value.as_ref().map(|v| v.to_str()) {
        None | Some(Some("" | "1")) => Ok(true),
        Some(Some("0")) => Ok(false),
        Some(_) => Err(unknown(
            DIRECT_CONV,
            value,
            "0 to turn the direct kernels off, 1 or unset to use them",
        )),
    }
}

fn unknown(
    variable: &'static str,
    value: Option<OsString>,
    accepted: &'static str,
) -> EnvironmentError {
    EnvironmentError {
        variable,
        value: value.unwrap_or_default().to_string_lossy().into_owned(),
        accepted,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &str) -> Option<OsString> {
        Some(v.into())
    }

    #[test]
    fn the_documented_values_and_unset_are_taken() {
        assert_eq!(parse_simd_cap(None), Ok(SimdCap::Best));
        assert_eq!(parse_simd_cap(set("")), Ok(SimdCap::Best));
        assert_eq!(parse_simd_cap(set("avx512")), Ok(SimdCap::Best));
        assert_eq!(parse_simd_cap(set("sse4.1")), Ok(SimdCap::Sse41));
        assert_eq!(parse_simd_cap(set("none")), Ok(SimdCap::Portable));
        assert_eq!(parse_direct_conv(None), Ok(true));
        assert_eq!(parse_direct_conv(set("")), Ok(true));
        assert_eq!(parse_direct_conv(set("1")), Ok(true));
        assert_eq!(parse_direct_conv(set("0")), Ok(false));
    }

    #[test]
    fn a_typo_is_an_error_naming_the_variable_the_value_and_what_it_takes() {
        for typo in ["sse41", "SSE4.1", "avx2", " none", "portable"] {
            let e = parse_simd_cap(set(typo)).unwrap_err();
            assert_eq!((e.variable, e.value.as_str()), (VOXELIZE_SIMD, typo));
            let line = e.to_string();
            assert!(
                line.contains(&format!("PIXOR_VOXELIZE_SIMD={typo:?}"))
                    && line.contains("sse4.1, none"),
                "{line}"
            );
        }
        for typo in ["off", "false", "00", "yes"] {
            let e = parse_direct_conv(set(typo)).unwrap_err();
            assert_eq!((e.variable, e.value.as_str()), (DIRECT_CONV, typo));
            assert!(
                e.to_string().contains("0 to turn the direct kernels off"),
                "{e}"
            );
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_value_that_is_not_utf8_is_an_error_too() {
        use std::os::unix::ffi::OsStringExt;
        let e = parse_simd_cap(Some(OsString::from_vec(vec![b's', 0xff]))).unwrap_err();
        assert_eq!(e.value, "s\u{fffd}");
    }
}
