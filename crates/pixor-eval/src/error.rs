//! The one error type of this crate: every variant names the file or input involved.

use std::path::PathBuf;

/// Predictions or ground truth that could not be read, or an evaluation that cannot run.
///
/// `Display` is one line starting with the file (where there is one) and the reason.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A prediction file that could not be read at all.
    #[error("{}: cannot read predictions: {source}", path.display())]
    Io {
        /// The prediction file.
        path: PathBuf,
        /// Why reading it failed.
        #[source]
        source: std::io::Error,
    },

    /// A prediction file whose content is not what its extension promises.
    #[error("{}: predictions: {reason}", path.display())]
    Predictions {
        /// The prediction file.
        path: PathBuf,
        /// What is wrong with it, including the detection or line where there is one.
        reason: String,
    },

    /// A KITTI file (label, calib, image sizes) that pixor-kitti refused.
    #[error(transparent)]
    Kitti(#[from] pixor_kitti::KittiError),

    /// Drawing or encoding the precision–recall plot failed.
    #[error("precision-recall plot: {0}")]
    Plot(String),

    /// Inputs that are individually valid but cannot be evaluated together.
    #[error("{0}")]
    Invalid(String),
}
