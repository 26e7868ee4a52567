//! Which frames a batch runs: the `.bin` files named on the command line, folders expanded,
//! and the inputs that gave no frame, each with its reason.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};

/// The frames found, in order, and the inputs that could not be listed.
pub struct Listing {
    pub files: Vec<PathBuf>,
    /// One error per input folder (or folder entry) that gave no frame, naming it and why.
    pub problems: Vec<anyhow::Error>,
}

/// Lists every input; a folder that cannot be read, an entry of it that cannot be read or a
/// folder with no `.bin` is a problem of its own and does not stop the other inputs.
pub fn list_inputs(inputs: &[PathBuf]) -> Listing {
    let mut listing = Listing {
        files: Vec::new(),
        problems: Vec::new(),
    };
    for input in inputs {
        if input.is_dir() {
            if let Err(e) = list_folder(input, &mut listing) {
                listing.problems.push(e);
            }
        } else {
            // A missing or unreadable file fails when its frame is read, naming it there.
            listing.files.push(input.clone());
        }
    }
    listing
}

fn list_folder(dir: &Path, listing: &mut Listing) -> anyhow::Result<()> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list this folder", dir.display()))?;
    let mut found = Vec::new();
    let mut unreadable = 0;
    for entry in entries {
        match entry {
            Ok(entry) => {
                let path = entry.path();
                if path.extension().is_some_and(|e| e == "bin") {
                    found.push(path);
                }
            }
            Err(e) => {
                unreadable += 1;
                listing.problems.push(anyhow!(
                    "{}: an entry of this folder cannot be read: {e}",
                    dir.display()
                ));
            }
        }
    }
    if found.is_empty() && unreadable == 0 {
        bail!("{}: no .bin files in this folder", dir.display());
    }
    found.sort();
    listing.files.extend(found);
    Ok(())
}

/// `.bin` files named by the inputs, folders expanded (sorted), in the given order; the
/// first input that cannot be listed is an error (for commands that need every frame).
pub fn expand_inputs(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let listing = list_inputs(inputs);
    match listing.problems.into_iter().next() {
        Some(problem) => Err(problem),
        None => Ok(listing.files),
    }
}

pub fn frame_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Refuses inputs whose outputs would collide: one file per frame name.
pub fn check_unique_frames(files: &[PathBuf]) -> anyhow::Result<()> {
    let mut stems: Vec<(String, &PathBuf)> = files.iter().map(|f| (frame_name(f), f)).collect();
    stems.sort();
    if let Some(w) = stems.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!(
            "{} and {} are both frame {}: run them separately (e.g. velodyne/ and velodyne_reduced/)",
            w[0].1.display(),
            w[1].1.display(),
            w[0].0
        );
    }
    Ok(())
}
