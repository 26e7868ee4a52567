//! The one error type of this crate: every variant names the file it came from.

use std::path::PathBuf;

/// A KITTI file that could not be read or does not follow its format.
///
/// `Display` is one line that starts with the path (and line number where there is one).
#[derive(Debug, thiserror::Error)]
pub enum KittiError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error(
        "{}: size {size} bytes is not a multiple of 16 (a velodyne file is float32 x, y, z, reflectance records)",
        path.display()
    )]
    VelodyneSize { path: PathBuf, size: usize },

    /// A missing, repeated or malformed calibration entry; `key` is the calib key, e.g. `P2`.
    #[error("{}: calib `{key}`: {reason}", path.display())]
    Calib {
        path: PathBuf,
        key: String,
        reason: String,
    },

    /// A calib line that is not `key: values`.
    #[error("{}:{line}: calib line is not `key: values`: {reason}", path.display())]
    CalibSyntax {
        path: PathBuf,
        line: usize,
        reason: String,
    },

    #[error(
        "{}:{line}: label has {found} fields, expected 15 (or 16 with a score)",
        path.display()
    )]
    LabelFieldCount {
        path: PathBuf,
        line: usize,
        found: usize,
    },

    /// `field` is the KITTI field name, e.g. `bbox.left` or `rotation_y`.
    #[error("{}:{line}: label field {field}: {reason}", path.display())]
    LabelField {
        path: PathBuf,
        line: usize,
        field: &'static str,
        reason: String,
    },

    /// A problem in `image_2_sizes.csv`; `line` 1 is the header.
    #[error("{}:{line}: image sizes: {reason}", path.display())]
    ImageSizes {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}

impl KittiError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        KittiError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Parses one finite float, describing the token when it is not one.
pub(crate) fn parse_finite(token: &str) -> Result<f64, String> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("`{token}` is not finite ({v})")),
        Err(e) => Err(format!("`{token}` is not a number ({e})")),
    }
}
