//! Ctrl-C, SIGTERM and SIGHUP during a batch: the first asks the batch to stop after the
//! frame in progress; a second stops the process at once, but never while a file is being
//! written, so no temporary file is left behind and no output is half-written.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, PoisonError};

/// The shell's code for a process ended by SIGINT (128 + 2), used for every stop signal.
pub const INTERRUPTED_EXIT: u8 = 130;

static REQUESTED: AtomicBool = AtomicBool::new(false);
/// Held for the whole of each output write; the second signal takes it before exiting.
static WRITING: Mutex<()> = Mutex::new(());

/// Installs the handler; where that fails a signal still ends the process, with outputs
/// whole (they are renamed into place) but possibly a temporary file left.
pub fn install() {
    let installed = ctrlc::set_handler(|| {
        if REQUESTED.swap(true, Ordering::SeqCst) {
            // Never released: the write in progress finishes, no other starts.
            let _writing = WRITING.lock().unwrap_or_else(PoisonError::into_inner);
            eprintln!("pixor: interrupted again: stopped now (every output written is complete; rerun with --skip-existing to finish)");
            std::process::exit(INTERRUPTED_EXIT.into());
        }
        eprintln!(
            "pixor: interrupted: stopping after the current frame (interrupt again to stop now)"
        );
    });
    if let Err(e) = installed {
        eprintln!("pixor: warning: cannot catch Ctrl-C ({e}): an interrupt stops the batch without a summary");
    }
}

/// Whether a stop signal has arrived.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// `pixor_builder::write_atomically`, never cut short by a second interrupt.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), pixor_builder::BuildError> {
    let _writing = WRITING.lock().unwrap_or_else(PoisonError::into_inner);
    pixor_builder::write_atomically(path, bytes)
}
