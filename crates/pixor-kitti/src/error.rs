//! The one error type of this crate: every variant names the file it came from.

use std::path::PathBuf;

/// A KITTI file that could not be read or does not follow its format.
///
/// `Display` is one line that starts with the path (and line number where there is one).
#[derive(Debug, thiserror::Error)]
pub enum KittiError {
    /// The file could not be read: missing, unreadable, or (for a text format) not UTF-8.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why reading it failed.
        #[source]
        source: std::io::Error,
    },

    /// A velodyne file that is not a whole number of
    /// [`POINT_RECORD_BYTES`](crate::POINT_RECORD_BYTES) records.
    #[error(
        "{}: size {size} bytes is not a multiple of 16 (a velodyne file is float32 x, y, z, reflectance records)",
        path.display()
    )]
    VelodyneSize {
        /// The file.
        path: PathBuf,
        /// Its length in bytes.
        size: usize,
    },

    /// A missing, repeated or malformed calibration entry; `key` is the calib key, e.g. `P2`.
    #[error("{}: calib `{key}`: {reason}", path.display())]
    Calib {
        /// The calib file.
        path: PathBuf,
        /// The entry's key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },

    /// A calib line that is not `key: values`.
    #[error("{}:{line}: calib line is not `key: values`: {reason}", path.display())]
    CalibSyntax {
        /// The calib file.
        path: PathBuf,
        /// The line, 1-based.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },

    /// A label line with neither [`LABEL_FIELDS`](crate::LABEL_FIELDS) fields nor one
    /// more, the score.
    #[error(
        "{}:{line}: label has {found} fields, expected 15 (or 16 with a score)",
        path.display()
    )]
    LabelFieldCount {
        /// The label file.
        path: PathBuf,
        /// The line, 1-based.
        line: usize,
        /// Whitespace-separated fields on it.
        found: usize,
    },

    /// A label field that is not a finite number (`occluded`: not an integer).
    #[error("{}:{line}: label field {field}: {reason}", path.display())]
    LabelField {
        /// The label file.
        path: PathBuf,
        /// The line, 1-based.
        line: usize,
        /// The KITTI field name, e.g. `bbox.left` or `rotation_y`.
        field: &'static str,
        /// The token and why it does not parse.
        reason: String,
    },

    /// A problem in `image_2_sizes.csv`; `line` 1 is the header.
    #[error("{}:{line}: image sizes: {reason}", path.display())]
    ImageSizes {
        /// The CSV file.
        path: PathBuf,
        /// The line, 1-based.
        line: usize,
        /// What is wrong with it.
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
