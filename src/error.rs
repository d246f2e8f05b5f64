//! The library's error type: every failure names the file, the field and the cause.

use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in momo-data's library code.
///
/// The binary maps [`Error::Usage`] to exit code 2, [`Error::Interrupted`] to 130 and
/// everything else to 1
/// (`main.rs` is the only place that decides exit codes).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file exists but its content is wrong: which file, which field, what is wrong.
    #[error("{}: {field}: {cause}", path.display())]
    Input {
        path: PathBuf,
        field: String,
        cause: String,
    },
    /// An operating-system error on a path.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An output already exists and `--force` was not given.
    #[error("{}: already exists (pass --force to overwrite it)", path.display())]
    Exists { path: PathBuf },
    /// Several independent problems found in one pass (annotations, validation):
    /// all of them are reported, not just the first.
    #[error("{summary}:\n{}", list.iter().map(|l| format!("  - {l}")).collect::<Vec<_>>().join("\n"))]
    Many { summary: String, list: Vec<String> },
    /// The command line asks for something inconsistent (exit code 2).
    #[error("{0}")]
    Usage(String),
    /// A signal asked the run to stop (exit code 130); nothing was committed after it.
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    /// A content error in `path` at `field`.
    pub fn input(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        cause: impl Into<String>,
    ) -> Self {
        Error::Input {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            cause: cause.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// Whether this error is the user's command line (exit code 2) rather than the data (1).
    pub fn is_usage(&self) -> bool {
        matches!(self, Error::Usage(_))
    }
}

/// Attach a path to `hdf5_pure` errors at the point where the path is known.
pub(crate) trait H5Context<T> {
    fn h5(self, path: &Path, field: &str) -> Result<T>;
}

impl<T> H5Context<T> for std::result::Result<T, hdf5_pure::Error> {
    fn h5(self, path: &Path, field: &str) -> Result<T> {
        self.map_err(|e| Error::input(path, field, e.to_string()))
    }
}

/// Attach a path to I/O errors.
pub(crate) trait IoContext<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| Error::io(path, e))
    }
}
