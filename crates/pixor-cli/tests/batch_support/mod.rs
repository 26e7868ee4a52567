//! Support for the batch fault tests: real frames copied to a scratch folder, a clean run
//! to compare with, a `pixor detect` child whose stderr is read as it runs, and a FIFO
//! input that holds the batch at a known frame while a test breaks something.
//!
//! The FIFO is what makes these tests deterministic without a test hook in the binary:
//! `pixor detect` reads each input with an ordinary open + read, so when it reaches a FIFO
//! it blocks until the test has opened the other end and then until the test writes the
//! frame's bytes and closes it. Between those two points every earlier frame is done and
//! no later one has started.

use std::collections::BTreeMap;
use std::ffi::{OsStr, OsString};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

/// Not a timing under test: how long a test waits for the child before calling it hung.
pub const HANG_GUARD: Duration = Duration::from_secs(300);

pub fn golden_model() -> PathBuf {
    pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.onnx")
}

/// The golden model's untrained scores are all low: a zero threshold lets every cell through
/// to NMS, so that the outputs compared are not empty lists.
const ALL_CELLS: &str = "0.0";

/// `pixor detect --model <golden> --score-threshold 0 --out <out> <inputs>` with `extra` flags.
pub fn detect_args(out: &Path, inputs: &[PathBuf], extra: &[&str]) -> Vec<OsString> {
    let mut args: Vec<OsString> = vec![
        "detect".into(),
        "--model".into(),
        golden_model().into(),
        "--out".into(),
        out.into(),
    ];
    args.extend(["--score-threshold".into(), ALL_CELLS.into()]);
    args.extend(extra.iter().map(OsString::from));
    args.extend(inputs.iter().map(OsString::from));
    args
}

pub fn pixor<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pixor"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

/// `n` distinct real frames (full sweeps) copied into `dir`, in name order.
pub fn copy_frames(dir: &Path, n: usize) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap();
    let full: Vec<PathBuf> = pixor_testkit::kitti_velodyne_files()
        .into_iter()
        .filter(|p| {
            p.parent()
                .and_then(Path::file_name)
                .is_some_and(|d| d == "velodyne")
        })
        .collect();
    assert!(
        full.len() >= n,
        "need {n} full sweeps, found {}",
        full.len()
    );
    full[..n]
        .iter()
        .map(|src| {
            let dst = dir.join(src.file_name().unwrap());
            std::fs::copy(src, &dst).unwrap();
            dst
        })
        .collect()
}

/// The parsed `<frame>.json` outputs in `dir`, after checking that nothing else is there:
/// no temporary file, no partial output.
pub fn outputs(dir: &Path) -> BTreeMap<String, serde_json::Value> {
    let mut found = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let frame = name
            .strip_suffix(".json")
            .filter(|_| !name.starts_with('.'));
        let frame = frame.unwrap_or_else(|| {
            panic!(
                "{}: not a frame output (temporary or stray file)",
                path.display()
            )
        });
        let text = std::fs::read_to_string(&path).unwrap();
        let value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{}: not complete JSON: {e}", path.display()));
        found.insert(frame.to_string(), value);
    }
    found
}

/// A clean run of `inputs` into `out`: the reference every faulty run is compared with.
/// The same binary, model and bytes give bitwise the same boxes, so equality is exact.
pub fn clean_outputs(inputs: &[PathBuf], out: &Path) -> BTreeMap<String, serde_json::Value> {
    let o = pixor(&detect_args(out, inputs, &[]));
    assert!(
        o.status.success(),
        "clean run failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let found = outputs(out);
    assert_eq!(found.len(), inputs.len());
    let boxes: usize = found
        .values()
        .map(|v| v.as_array().map_or(0, Vec::len))
        .sum();
    assert!(
        boxes > 0,
        "the clean run found no boxes at all: the comparisons would prove little"
    );
    found
}

/// Only the entries of `all` named in `frames`.
pub fn subset(
    all: &BTreeMap<String, serde_json::Value>,
    frames: &[&str],
) -> BTreeMap<String, serde_json::Value> {
    frames
        .iter()
        .map(|f| (f.to_string(), all[*f].clone()))
        .collect()
}

/// A running `pixor` whose stderr lines arrive as they are printed; killed if dropped early.
pub struct Running {
    child: Child,
    lines: Receiver<String>,
    seen: Vec<String>,
}

impl Running {
    pub fn spawn(args: &[OsString]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_pixor"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (send, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if send.send(line).is_err() {
                    break;
                }
            }
        });
        Running {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    pub fn signal(&self, signal: libc::c_int) {
        // SAFETY: kill has no memory effects; the child is ours and not yet reaped.
        assert_eq!(
            unsafe { libc::kill(self.child.id() as libc::pid_t, signal) },
            0
        );
    }

    /// Waits for a stderr line containing `needle`.
    pub fn wait_for_line(&mut self, needle: &str) {
        while !self.seen.iter().any(|l| l.contains(needle)) {
            match self.lines.recv_timeout(HANG_GUARD) {
                Ok(line) => self.seen.push(line),
                Err(_) => panic!(
                    "no line with {needle:?}; stderr so far:\n{}",
                    self.seen.join("\n")
                ),
            }
        }
    }

    /// Waits for the exit; its status and the whole of stderr. A child still running after
    /// [`HANG_GUARD`] fails the test (and is killed on drop).
    pub fn finish(mut self) -> (ExitStatus, String) {
        let started = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > HANG_GUARD {
                panic!(
                    "pixor still running after {HANG_GUARD:?}; stderr so far:\n{}",
                    self.seen.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        // The reader ends at EOF, which the exit brings.
        while let Ok(line) = self.lines.recv_timeout(HANG_GUARD) {
            self.seen.push(line);
        }
        (status, self.seen.join("\n"))
    }

    fn exited(&mut self) -> bool {
        self.child.try_wait().unwrap().is_some()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A FIFO standing in for one input frame, holding the batch there.
pub struct Pause {
    path: PathBuf,
}

impl Pause {
    pub fn new(path: &Path) -> Self {
        let c_path = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(
            unsafe { libc::mkfifo(c_path.as_ptr(), 0o644) },
            0,
            "mkfifo {}",
            path.display()
        );
        Pause {
            path: path.to_path_buf(),
        }
    }

    /// Returns once `pixor` has opened the FIFO: every frame before it is finished.
    pub fn reached(&self, running: &mut Running) -> Held {
        let started = Instant::now();
        loop {
            // Non-blocking, so that a child that never gets here fails the test instead of hanging it.
            match std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(libc::O_NONBLOCK)
                .open(&self.path)
            {
                Ok(file) => {
                    set_blocking(&file);
                    return Held { file };
                }
                Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {}
                Err(e) => panic!("{}: {e}", self.path.display()),
            }
            if running.exited() || started.elapsed() > HANG_GUARD {
                panic!(
                    "pixor never opened {}; stderr:\n{}",
                    self.path.display(),
                    running.seen.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

fn set_blocking(file: &std::fs::File) {
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    // SAFETY: fcntl on a descriptor this function borrows.
    unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        assert!(flags >= 0 && libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK) == 0);
    }
}

/// The batch, held at the FIFO's frame until [`Held::release`].
pub struct Held {
    file: std::fs::File,
}

impl Held {
    /// Lets the batch go on, the FIFO's frame reading as `bytes`.
    pub fn release(mut self, bytes: &[u8]) {
        self.file.write_all(bytes).unwrap();
    }
}
