//! Readers of recordings, one module per format, and the discovery of input files.

pub mod aloha_hdf5;
pub mod mcap;

use std::path::{Path, PathBuf};

use crate::error::{Error, IoContext, Result};
use crate::fsutil::relative_str;

/// An input file found on the command line or under an input directory.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct InputFile {
    /// The name the dataset records (relative to its input directory, or as given).
    pub name: String,
    pub path: PathBuf,
}

/// File endings taken as recordings when walking a directory.
const RECORDING_EXTENSIONS: [&str; 3] = ["hdf5", "h5", "mcap"];

fn is_recording(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| RECORDING_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

fn walk(dir: &Path, root: &Path, out: &mut Vec<InputFile>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .at(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .at(dir)?;
    entries.sort();
    for p in entries {
        let hidden = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if hidden {
            continue;
        }
        if p.is_dir() {
            walk(&p, root, out)?;
        } else if is_recording(&p) {
            out.push(InputFile {
                name: relative_str(&p, root),
                path: p,
            });
        }
    }
    Ok(())
}

/// Whether a file is an MCAP recording (by its ending).
pub fn is_mcap(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Expand inputs (files, or directories walked recursively) into recording files, sorted by
/// name so that `demo_N` numbering is stable.
pub fn discover(inputs: &[PathBuf]) -> Result<Vec<InputFile>> {
    let mut out = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).at(input)?;
        if meta.is_dir() {
            let before = out.len();
            walk(input, input, &mut out)?;
            if out.len() == before {
                return Err(Error::input(
                    input,
                    "directory",
                    "contains no .hdf5 / .h5 / .mcap recordings",
                ));
            }
        } else {
            out.push(InputFile {
                name: relative_str(input, Path::new("")),
                path: input.clone(),
            });
        }
    }
    out.sort();
    for w in out.windows(2) {
        if w[0].name == w[1].name {
            return Err(Error::Usage(format!(
                "two inputs have the same name {:?} ({} and {}); pass their common parent directory instead",
                w[0].name,
                w[0].path.display(),
                w[1].path.display()
            )));
        }
    }
    Ok(out)
}
