//! The closing lines of a batch: each failure with its reason, the counts, the frames an
//! interrupt left undone, and the exit code that goes with them.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::interrupt::INTERRUPTED_EXIT;

/// Undone frames named in the interrupt line before the rest are only counted.
const UNDONE_NAMED: usize = 10;

/// A frame that failed, and why, in one line that names the input file.
pub struct Failure {
    pub file: PathBuf,
    pub reason: String,
}

impl Failure {
    pub fn new(file: &Path, error: &anyhow::Error) -> Self {
        let mut reason = one_line(error);
        let name = file.display().to_string();
        // Write errors name only the output file: the input goes first so each line says which frame.
        if !reason.contains(&name) {
            reason = format!("{name}: {reason}");
        }
        Failure {
            file: file.to_path_buf(),
            reason,
        }
    }
}

pub use crate::error_line::one_line;

/// What a batch did, frame by frame, in the order it ran them.
pub struct Outcome<'a> {
    files: &'a [PathBuf],
    /// Inputs that gave no frame (see `inputs::list_inputs`).
    problems: Vec<anyhow::Error>,
    pub failures: Vec<Failure>,
    /// Frames run (written, skipped or failed): all of them unless an interrupt came first.
    pub attempted: usize,
}

impl<'a> Outcome<'a> {
    pub fn new(files: &'a [PathBuf], problems: Vec<anyhow::Error>) -> Self {
        Outcome {
            files,
            problems,
            failures: Vec::new(),
            attempted: 0,
        }
    }

    /// Prints the summary on stderr and returns the exit code: 130 when an interrupt left
    /// frames undone, 1 when anything failed, 0 otherwise. An interrupt during the last frame
    /// leaves none undone, so that run ends as if it had not come.
    pub fn report(&self, out: &Path) -> ExitCode {
        for problem in &self.problems {
            eprintln!("pixor: failed: {}", one_line(problem));
        }
        for failure in &self.failures {
            eprintln!("pixor: failed: {}", failure.reason);
        }
        let total = self.files.len();
        if !self.problems.is_empty() {
            eprintln!("pixor: {} input(s) gave no frames", self.problems.len());
        }
        if !self.failures.is_empty() {
            let names: Vec<String> = self
                .failures
                .iter()
                .map(|f| f.file.display().to_string())
                .collect();
            eprintln!(
                "pixor: {} of {} frame(s) failed: {}",
                self.failures.len(),
                total,
                names.join(", ")
            );
        }
        if self.attempted < total {
            let undone = &self.files[self.attempted..];
            let mut names: Vec<String> = undone
                .iter()
                .take(UNDONE_NAMED)
                .map(|f| f.display().to_string())
                .collect();
            if undone.len() > UNDONE_NAMED {
                names.push(format!("and {} more", undone.len() - UNDONE_NAMED));
            }
            eprintln!(
                "pixor: interrupted after {} of {total} frame(s); not done: {} (rerun with --skip-existing to finish them)",
                self.attempted,
                names.join(", ")
            );
            return ExitCode::from(INTERRUPTED_EXIT);
        }
        if self.problems.is_empty() && self.failures.is_empty() {
            eprintln!("{total} frame(s) → {}", out.display());
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }
    }
}
