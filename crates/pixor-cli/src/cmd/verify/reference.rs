//! The voxelizer reference: `tools/voxelize_reference.py` (numpy), carried in the binary.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};
use ndarray_npy::ReadNpyExt;

const SCRIPT: &str = include_str!("../../../assets/voxelize_reference.py");

/// A Python interpreter with numpy, and a scratch folder holding the script, the
/// model's config and one frame's tensor at a time (85 MB for the paper's grid).
pub struct VoxelReference {
    python: PathBuf,
    dir: tempfile::TempDir,
}

impl VoxelReference {
    /// `python`, else `$PIXOR_PYTHON`, else `python3` on the PATH.
    pub fn new(python: Option<&Path>, config_json: &str) -> anyhow::Result<Self> {
        let python = match python {
            Some(p) => p.to_path_buf(),
            None => std::env::var_os("PIXOR_PYTHON")
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
                .unwrap_or_else(|| "python3".into()),
        };
        let dir =
            tempfile::tempdir().context("creating a scratch folder for the voxelizer reference")?;
        std::fs::write(dir.path().join("voxelize_reference.py"), SCRIPT)
            .context("writing the voxelizer reference")?;
        std::fs::write(dir.path().join("config.json"), config_json)
            .context("writing the config for the reference")?;
        let probe = Command::new(&python).args(["-c", "import numpy"]).output();
        match probe {
            Ok(o) if o.status.success() => Ok(VoxelReference { python, dir }),
            Ok(_) => bail!("{}: this Python has no numpy, which the voxelizer reference needs (or pass --python)", python.display()),
            Err(e) => bail!("{}: cannot run Python for the voxelizer reference: {e} (pass --python)", python.display()),
        }
    }

    pub fn python(&self) -> &Path {
        &self.python
    }

    /// The reference tensor of one `.bin`, flat NCHW.
    pub fn voxelize(&self, bin: &Path) -> anyhow::Result<Vec<f32>> {
        let out = self.dir.path().join("out");
        let o = Command::new(&self.python)
            .arg(self.dir.path().join("voxelize_reference.py"))
            .arg("--config")
            .arg(self.dir.path().join("config.json"))
            .arg("--out")
            .arg(&out)
            .arg(bin)
            .output()
            .with_context(|| format!("running {}", self.python.display()))?;
        if !o.status.success() {
            let stderr = String::from_utf8_lossy(&o.stderr);
            bail!(
                "the numpy reference failed: {}",
                stderr.trim().lines().last().unwrap_or("no message")
            );
        }
        let stem = bin
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let npy = out.join(format!("{stem}.bev.npy"));
        let file = std::fs::File::open(&npy).with_context(|| npy.display().to_string())?;
        let array =
            ndarray::ArrayD::<f32>::read_npy(file).with_context(|| npy.display().to_string())?;
        let _ = std::fs::remove_file(&npy);
        Ok(array.as_standard_layout().iter().copied().collect())
    }
}
