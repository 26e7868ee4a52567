//! A model run by a runtime the binary does not link, through its Python package:
//! `tools/run_model.py` and the adapters of `tools/pixor_runtimes` (carried in the
//! binary), one long-lived process per model, requests and replies as JSON lines.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{bail, Context};
use ndarray::ArrayD;
use ndarray_npy::{ReadNpyExt, WriteNpyExt};
use serde::Deserialize;

const SERVER: &str = include_str!("../../../assets/run_model.py");
const ADAPTERS: [(&str, &str); 3] = [
    (
        "__init__.py",
        include_str!("../../../assets/pixor_runtimes/__init__.py"),
    ),
    (
        "onnxruntime.py",
        include_str!("../../../assets/pixor_runtimes/onnxruntime.py"),
    ),
    (
        "openvino.py",
        include_str!("../../../assets/pixor_runtimes/openvino.py"),
    ),
];

#[derive(Deserialize)]
struct Hello {
    inputs: Vec<String>,
    outputs: Vec<String>,
    float64: bool,
}

#[derive(Deserialize)]
struct Reply {
    #[serde(default)]
    error: Option<String>,
}

/// One model compiled by one runtime in a Python process.
pub struct ModelServer {
    runtime: String,
    float64: bool,
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    dir: tempfile::TempDir,
    log: PathBuf,
    inputs: Vec<String>,
    outputs: Vec<String>,
}

/// The last non-empty line the runtime wrote to its stderr, or `fallback`.
fn last_line(log: &Path, fallback: &str) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or(fallback)
        .trim()
        .to_string()
}

impl ModelServer {
    /// Starts `runtime` (an adapter's name: a bundled one, or one in `adapters`) on
    /// `model` (bytes), with the inner tensors `expose` added to its outputs. Fails with
    /// the runtime's own reason when it cannot load the model or when Python lacks its
    /// package.
    pub fn start(
        python: &Path,
        runtime: &str,
        adapters: Option<&Path>,
        model: &[u8],
        expose: &[&str],
        threads: u16,
    ) -> anyhow::Result<Self> {
        let dir =
            tempfile::tempdir().context("creating a scratch folder for the reference runtime")?;
        let bundled = dir.path().join("pixor_runtimes");
        std::fs::create_dir(&bundled).context("writing the runtime adapters")?;
        for (name, text) in ADAPTERS {
            std::fs::write(bundled.join(name), text).context("writing the runtime adapters")?;
        }
        std::fs::write(dir.path().join("run_model.py"), SERVER).context("writing run_model.py")?;
        let log_path = dir.path().join("stderr.log");
        let log =
            std::fs::File::create(&log_path).context("creating the reference runtime's log")?;
        let model_path = dir.path().join("model.onnx");
        std::fs::write(&model_path, model)
            .context("writing the model for the reference runtime")?;
        let mut command = Command::new(python);
        if let Some(folder) = adapters {
            command
                .arg(dir.path().join("run_model.py"))
                .arg("--adapters")
                .arg(folder);
        } else {
            command.arg(dir.path().join("run_model.py"));
        }
        let mut child = command
            .args(["--runtime", runtime, "--model"])
            .arg(&model_path)
            .arg("--expose")
            .arg(expose.join(","))
            .arg("--threads")
            .arg(threads.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .with_context(|| {
                format!(
                    "{}: cannot start Python for {runtime} (pass --python)",
                    python.display()
                )
            })?;
        let stdin = child.stdin.take().expect("piped");
        let stdout = BufReader::new(child.stdout.take().expect("piped"));
        // From here the child is ours to end: dropping the server kills and reaps it.
        let mut server = ModelServer {
            runtime: runtime.to_string(),
            float64: true,
            child,
            stdin,
            stdout,
            dir,
            log: log_path,
            inputs: Vec::new(),
            outputs: Vec::new(),
        };
        let mut line = String::new();
        server
            .stdout
            .read_line(&mut line)
            .with_context(|| format!("reading {runtime}'s first reply"))?;
        if let Ok(Reply { error: Some(e) }) = serde_json::from_str::<Reply>(&line) {
            bail!("{e}");
        }
        let hello: Hello = serde_json::from_str(&line).map_err(|_| {
            anyhow::anyhow!(
                "{runtime} did not start: {} (on {}; pip install -r tools/requirements.txt)",
                last_line(&server.log, "no reply"),
                python.display()
            )
        })?;
        server.float64 = hello.float64;
        server.inputs = hello.inputs;
        server.outputs = hello.outputs;
        Ok(server)
    }

    /// The graph's input names.
    pub fn inputs(&self) -> &[String] {
        &self.inputs
    }

    /// Whether the runtime computes float64 tensors as such (its adapter's `FLOAT64`).
    pub fn computes_float64(&self) -> bool {
        self.float64
    }

    /// Runs the model on `feeds` and returns every output (exposed ones included) by name.
    pub fn run(
        &mut self,
        feeds: &[(&str, ArrayD<f32>)],
    ) -> anyhow::Result<HashMap<String, ArrayD<f32>>> {
        let out = self.dir.path().join("out");
        std::fs::create_dir_all(&out).context("creating the runtime's output folder")?;
        let mut inputs = serde_json::Map::new();
        // Files by position, never by tensor name: a name is no safe file name.
        for (i, (name, array)) in feeds.iter().enumerate() {
            let path = self.dir.path().join(format!("input{i}.npy"));
            let file = std::fs::File::create(&path).with_context(|| path.display().to_string())?;
            array
                .write_npy(std::io::BufWriter::new(file))
                .with_context(|| path.display().to_string())?;
            inputs.insert(name.to_string(), path.display().to_string().into());
        }
        let request = serde_json::json!({ "inputs": inputs, "out": out.display().to_string() });
        writeln!(self.stdin, "{request}")
            .and_then(|_| self.stdin.flush())
            .with_context(|| format!("{} stopped", self.runtime))?;
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .with_context(|| format!("reading {}'s reply", self.runtime))?;
        match serde_json::from_str::<Reply>(&line) {
            Ok(Reply { error: None }) => {}
            Ok(Reply { error: Some(e) }) => bail!("{e}"),
            Err(_) => bail!(
                "{} stopped without a reply: {}",
                self.runtime,
                last_line(&self.log, "no message")
            ),
        }
        let mut outputs = HashMap::new();
        for (i, name) in self.outputs.iter().enumerate() {
            let what = || format!("{}'s output {name}", self.runtime);
            let path = out.join(format!("{i}.npy"));
            let file = std::fs::File::open(&path).with_context(what)?;
            let array = ArrayD::<f32>::read_npy(file).with_context(what)?;
            std::fs::remove_file(&path).ok();
            outputs.insert(name.clone(), array);
        }
        Ok(outputs)
    }
}

impl Drop for ModelServer {
    fn drop(&mut self) {
        // Killed rather than asked (a runtime may be stuck), then reaped, so that no
        // process outlives the command or its scratch folder.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
