//! Faults in `pixor detect` batches: unreadable inputs, a file that vanishes mid-run, an
//! output folder that goes away, Ctrl-C and SIGTERM. The good frames' outputs must equal a
//! clean run's, nothing half-written or temporary may be left, the summary must name each
//! failure and why, and a rerun with `--skip-existing` must finish the rest.
//!
//! Every fault is set up so that it works as root too (chmod alone does not stop root).

mod batch_support;

use std::os::unix::fs::MetadataExt;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};

use batch_support::{
    clean_outputs, copy_frames, detect_args, outputs, pixor, subset, Pause, Running,
};

/// The summary's line for one failure: it starts so, names the file, and gives the reason once.
fn assert_failure_line(stderr: &str, file: &Path, reason: &str) {
    let file = file.display().to_string();
    let line = stderr
        .lines()
        .find(|l| l.starts_with("pixor: failed: ") && l.contains(&file));
    let line = line.unwrap_or_else(|| panic!("no summary line names {file}:\n{stderr}"));
    assert_eq!(
        line.matches(reason).count(),
        1,
        "{reason:?} not in {line:?} once"
    );
}

fn assert_no_panic(stderr: &str) {
    assert!(!stderr.contains("panicked"), "{stderr}");
}

fn names(frames: &[PathBuf]) -> Vec<String> {
    frames
        .iter()
        .map(|f| f.file_stem().unwrap().to_string_lossy().into_owned())
        .collect()
}

fn is_root() -> bool {
    // SAFETY: geteuid cannot fail and touches no memory.
    unsafe { libc::geteuid() == 0 }
}

#[test]
fn unreadable_inputs_fail_alone_and_the_good_frames_complete() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let good = copy_frames(&input, 3);
    let clean = clean_outputs(&good, &dir.path().join("clean"));
    let a_folder = input.join("folder.bin");
    std::fs::create_dir(&a_folder).unwrap();
    let short = input.join("short.bin");
    std::fs::write(&short, [0u8; 33]).unwrap();
    let locked = input.join("locked.bin");
    if !is_root() {
        std::fs::copy(&good[0], &locked).unwrap();
        std::fs::set_permissions(&locked, std::os::unix::fs::PermissionsExt::from_mode(0o000))
            .unwrap();
    }
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let missing = dir.path().join("missing.bin");
    let out = dir.path().join("out");

    let o = pixor(&detect_args(
        &out,
        &[input, empty.clone(), missing.clone()],
        &[],
    ));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_no_panic(&stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_failure_line(&stderr, &a_folder, "Is a directory");
    assert_failure_line(&stderr, &short, "33 bytes");
    assert_failure_line(&stderr, &missing, "No such file");
    assert_failure_line(&stderr, &empty, "no .bin files");
    let frames = if is_root() {
        6
    } else {
        assert_failure_line(&stderr, &locked, "Permission denied");
        7
    };
    assert!(
        stderr.contains(&format!(
            "pixor: {} of {frames} frame(s) failed",
            frames - 3
        )),
        "{stderr}"
    );
    assert!(
        stderr.contains("pixor: 1 input(s) gave no frames"),
        "{stderr}"
    );
    assert_eq!(outputs(&out), clean);
}

#[test]
fn inputs_with_no_frame_at_all_are_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let (empty, other) = (dir.path().join("empty"), dir.path().join("other"));
    std::fs::create_dir(&empty).unwrap();
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "not a sweep").unwrap();
    let out = dir.path().join("out");
    let o = pixor(&detect_args(&out, &[empty.clone(), other.clone()], &[]));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    for folder in [&empty, &other] {
        assert!(
            stderr.contains(&format!("{}: no .bin files", folder.display())),
            "{stderr}"
        );
    }
    assert!(!out.exists(), "nothing to do, nothing created");
}

/// The frames of a batch held at its third frame (a FIFO), and the clean run to compare with.
struct HeldBatch {
    dir: tempfile::TempDir,
    frames: Vec<PathBuf>,
    batch: Vec<PathBuf>,
    clean: std::collections::BTreeMap<String, serde_json::Value>,
    /// The bytes the FIFO frame reads as: those of its regular copy.
    paused_bytes: Vec<u8>,
}

impl HeldBatch {
    fn new(n: usize) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let frames = copy_frames(&dir.path().join("frames"), n);
        let clean = clean_outputs(&frames, &dir.path().join("clean"));
        let batch = copy_frames(&dir.path().join("batch"), n);
        let paused_bytes = std::fs::read(&batch[2]).unwrap();
        std::fs::remove_file(&batch[2]).unwrap();
        HeldBatch {
            dir,
            frames,
            batch,
            clean,
            paused_bytes,
        }
    }

    fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    /// Starts the batch and returns once it is reading the third frame.
    fn start(&self, extra: &[&str]) -> (Running, batch_support::Held) {
        let pause = Pause::new(&self.batch[2]);
        let mut running = Running::spawn(&detect_args(&self.out(), &self.batch, extra));
        let held = pause.reached(&mut running);
        (running, held)
    }
}

#[test]
fn a_file_that_vanishes_mid_run_fails_alone() {
    let b = HeldBatch::new(5);
    let (running, held) = b.start(&[]);
    std::fs::remove_file(&b.batch[3]).unwrap();
    held.release(&b.paused_bytes);
    let (status, stderr) = running.finish();
    assert_no_panic(&stderr);
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert_failure_line(&stderr, &b.batch[3], "No such file");
    assert!(stderr.contains("pixor: 1 of 5 frame(s) failed"), "{stderr}");
    let n = names(&b.frames);
    assert_eq!(
        outputs(&b.out()),
        subset(&b.clean, &[&n[0], &n[1], &n[2], &n[4]])
    );
}

#[test]
fn an_output_folder_that_goes_away_fails_its_frames_and_a_rerun_finishes() {
    let b = HeldBatch::new(5);
    let (running, held) = b.start(&[]);
    // A regular file where the folder was: root cannot write into it either.
    let (out, saved) = (b.out(), b.dir.path().join("out.saved"));
    std::fs::rename(&out, &saved).unwrap();
    std::fs::write(&out, "").unwrap();
    held.release(&b.paused_bytes);
    let (status, stderr) = running.finish();
    assert_no_panic(&stderr);
    assert_eq!(status.code(), Some(1), "{stderr}");
    let n = names(&b.frames);
    for (input, frame) in b.batch[2..].iter().zip(&n[2..]) {
        assert_failure_line(
            &stderr,
            input,
            &format!(
                "{}: Not a directory",
                out.join(format!("{frame}.json")).display()
            ),
        );
    }
    assert!(stderr.contains("pixor: 3 of 5 frame(s) failed"), "{stderr}");
    assert_eq!(outputs(&saved), subset(&b.clean, &[&n[0], &n[1]]));

    std::fs::remove_file(&out).unwrap();
    std::fs::rename(&saved, &out).unwrap();
    let first = out.join(format!("{}.json", n[0]));
    let inode = std::fs::metadata(&first).unwrap().ino();
    let o = pixor(&detect_args(&out, &b.frames, &["--skip-existing"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(outputs(&out), b.clean);
    assert_eq!(
        std::fs::metadata(&first).unwrap().ino(),
        inode,
        "a finished frame was redone"
    );
}

/// A stop signal while the third of eight frames is read: that frame finishes, the batch
/// stops, the summary names the frames not done, and `--skip-existing` finishes them.
fn a_stop_signal_ends_the_batch_after_the_current_frame(signal: libc::c_int) {
    let b = HeldBatch::new(8);
    let (mut running, held) = b.start(&[]);
    running.signal(signal);
    running.wait_for_line("pixor: interrupted: stopping after the current frame");
    held.release(&b.paused_bytes);
    let (status, stderr) = running.finish();
    assert_no_panic(&stderr);
    assert_eq!(status.code(), Some(130), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("pixor: interrupted after 3 of 8 frame(s); not done: "));
    let line = line.unwrap_or_else(|| panic!("no interrupt summary:\n{stderr}"));
    for undone in &b.batch[3..] {
        assert!(
            line.contains(&undone.display().to_string()),
            "{undone:?} not in {line:?}"
        );
    }
    let n = names(&b.frames);
    assert_eq!(outputs(&b.out()), subset(&b.clean, &[&n[0], &n[1], &n[2]]));

    let o = pixor(&detect_args(&b.out(), &b.frames, &["--skip-existing"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(outputs(&b.out()), b.clean);
}

#[test]
fn ctrl_c_ends_the_batch_after_the_current_frame() {
    a_stop_signal_ends_the_batch_after_the_current_frame(libc::SIGINT);
}

#[test]
fn sigterm_ends_the_batch_after_the_current_frame() {
    a_stop_signal_ends_the_batch_after_the_current_frame(libc::SIGTERM);
}

#[test]
fn a_second_ctrl_c_stops_at_once_leaving_only_complete_outputs() {
    let b = HeldBatch::new(4);
    let (mut running, held) = b.start(&[]);
    running.signal(libc::SIGINT);
    running.wait_for_line("pixor: interrupted: stopping after the current frame");
    running.signal(libc::SIGINT);
    let (status, stderr) = running.finish();
    drop(held);
    assert_no_panic(&stderr);
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert_eq!(status.signal(), None, "exited by itself, not killed");
    assert!(
        stderr.contains("pixor: interrupted again: stopped now"),
        "{stderr}"
    );
    let n = names(&b.frames);
    assert_eq!(outputs(&b.out()), subset(&b.clean, &[&n[0], &n[1]]));
}
