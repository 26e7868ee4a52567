//! What the fuzz targets share: scratch files for the APIs that only take a path, the
//! check that an error is one line naming its file, and a synthetic calibration.

use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A calibration written for the fuzz targets (not taken from any KITTI frame): a camera
/// 0.27 m behind and 0.08 m below the LiDAR, axes swapped as KITTI's are, focal length 700 px.
pub const SYNTHETIC_CALIB: &str = "\
P0: 700 0 600 0 0 700 180 0 0 0 1 0
P2: 700 0 600 45 0 700 180 0.1 0 0 1 0.003
R0_rect: 1 0 0 0 1 0 0 0 1
Tr_velo_to_cam: 0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27
Tr_imu_to_velo: 1 0 0 -0.8 0 1 0 0.3 0 0 1 -0.9
";

/// Writes `bytes` to the file `name` in this process's own temporary folder and returns
/// its path. The same path is rewritten on every call, so a long run makes one file, not
/// millions.
pub fn scratch_file(name: &str, bytes: &[u8]) -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("pixor-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("the temporary folder is writable");
        dir
    });
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("the scratch file is writable");
    path
}

/// The team's error standard, for the crates that promise it: one line that names the file.
pub fn assert_one_line_naming(error: &dyn Display, path: &Path) {
    let text = error.to_string();
    assert!(!text.contains('\n'), "the error is not one line: {text:?}");
    assert_names(&text, path);
}

/// The weaker check, for errors that may quote a string from the file as it is (newlines
/// included; see README.md, findings): the message names the file.
pub fn assert_names(text: &str, path: &Path) {
    assert!(
        text.contains(&path.display().to_string()),
        "the error does not name {}: {text}",
        path.display()
    );
}

/// With `PIXOR_FUZZ_TRACE` set, prints what a target made of its input (reading one
/// input by hand: `cargo fuzz run <target> <file>`); silent otherwise, so runs stay fast.
pub fn trace(what: &str, value: &dyn std::fmt::Debug) {
    static ON: OnceLock<bool> = OnceLock::new();
    if *ON.get_or_init(|| std::env::var_os("PIXOR_FUZZ_TRACE").is_some()) {
        eprintln!("{what}: {value:?}");
    }
}
