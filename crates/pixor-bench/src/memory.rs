//! Memory: the peak resident set of `pixor detect` on one frame, measured from outside.

use std::path::PathBuf;
use std::process::{Command, Stdio};

use anyhow::{bail, Context};

use crate::frames::frame_paths;
use crate::stats::verdict;

#[derive(clap::Args)]
pub struct MemoryArgs {
    /// Exported model (the goal is stated for the paper profile).
    #[arg(long)]
    model: PathBuf,
    /// The frame; default: the first sweep in the shared KITTI velodyne/ folder.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// The `pixor` binary; default: the workspace's target/release/pixor.
    #[arg(long)]
    pixor: Option<PathBuf>,
    /// Network threads of the child.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Also measure `--backend ort` with this onnxruntime library (default: $ORT_DYLIB_PATH
    /// or the venv's wheel, when found).
    #[arg(long)]
    ort_lib: Option<PathBuf>,
}

/// Peak resident memory in KiB of the finished child, from `wait4`'s resource usage
/// (Linux reports `ru_maxrss` in KiB). Its stderr is returned for error messages.
fn run_and_measure(
    mut command: Command,
) -> anyhow::Result<(i64, std::process::ExitStatus, String)> {
    let stderr = tempfile::tempfile().context("creating a file for the child's stderr")?;
    let child = command
        .stdout(Stdio::null())
        .stderr(stderr.try_clone().context("duplicating the stderr file")?)
        .spawn()
        .with_context(|| format!("starting {command:?}"))?;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain data, fully written by a successful wait4.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our own unwaited child; the pointers are to live locals.
    let waited = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if waited != pid {
        bail!(
            "waiting for {command:?}: {}",
            std::io::Error::last_os_error()
        );
    }
    let exit = std::os::unix::process::ExitStatusExt::from_raw(status);
    let mut text = String::new();
    use std::io::{Read, Seek};
    let mut stderr = stderr;
    stderr
        .rewind()
        .and_then(|_| stderr.read_to_string(&mut text).map(|_| ()))
        .context("reading the child's stderr")?;
    Ok((usage.ru_maxrss, exit, text))
}

pub fn run(args: MemoryArgs) -> anyhow::Result<()> {
    let pixor = args
        .pixor
        .clone()
        .unwrap_or_else(|| pixor_testkit::workspace_root().join("target/release/pixor"));
    if !pixor.is_file() {
        bail!("{}: no pixor binary (build it with cargo build --release -p pixor-cli, or pass --pixor)", pixor.display());
    }
    let frame = match &args.frame {
        Some(p) => p.clone(),
        None => frame_paths(&[])?.remove(0),
    };
    let library = args.ort_lib.clone().or_else(pixor_testkit::ort_library);
    let out = tempfile::tempdir().context("creating a temporary output folder")?;
    println!(
        "memory: peak resident set of `{} detect` on {}, {} thread(s), measured by wait4",
        pixor.display(),
        frame.display(),
        args.threads
    );
    let mut backends = vec![("tract", None)];
    if let Some(lib) = &library {
        backends.push(("ort", Some(lib.clone())));
    }
    let mut tract_peak = None;
    for (backend, lib) in backends {
        let mut command = Command::new(&pixor);
        command
            .arg("detect")
            .arg("--model")
            .arg(&args.model)
            .arg("--out")
            .arg(out.path());
        command
            .arg("--threads")
            .arg(args.threads.to_string())
            .arg("--backend")
            .arg(backend);
        if let Some(lib) = lib {
            command.arg("--ort-lib").arg(lib);
        }
        command.arg(&frame);
        let (max_rss_kib, status, stderr) = run_and_measure(command)?;
        if !status.success() {
            bail!(
                "pixor detect --backend {backend} failed ({status}): {}",
                stderr.trim()
            );
        }
        let mib = max_rss_kib as f64 / 1024.0;
        println!("{backend:<6} peak RSS {mib:>8.1} MiB");
        if backend == "tract" {
            tract_peak = Some(mib);
        }
    }
    if let Some(mib) = tract_peak {
        println!(
            "goal ≤ 1 GiB (tract, the default backend): {} ({mib:.0} MiB)",
            verdict(mib <= 1024.0)
        );
    }
    Ok(())
}
