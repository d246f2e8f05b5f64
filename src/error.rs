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
    /// A file exists but its content is wrong: which file, which field, what is wrong (and the
    /// error of the library that found it, as the cause's source).
    #[error("{}: {field}: {cause}", path.display())]
    Input {
        path: PathBuf,
        field: String,
        #[source]
        cause: Invalid,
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

/// Why some content is wrong, before the file it came from is known: helpers return it, and
/// the caller that knows the path and field wraps it in [`Error::Input`]. An error of the library
/// that found the problem (hdf5, parquet, JSON, …) is kept as its source.
#[derive(Debug)]
pub struct Invalid {
    message: String,
    source: Option<Box<dyn std::error::Error + Send + Sync>>,
}

impl Invalid {
    /// A problem described in words.
    pub fn new(message: impl Into<String>) -> Invalid {
        Invalid {
            message: message.into(),
            source: None,
        }
    }

    /// A problem another library reported, kept as the source (its text is the message).
    pub fn from_error(e: impl std::error::Error + Send + Sync + 'static) -> Invalid {
        Invalid {
            message: e.to_string(),
            source: Some(Box::new(e)),
        }
    }

    /// The message.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// Whether the message mentions `text`.
    pub fn contains(&self, text: &str) -> bool {
        self.message.contains(text)
    }
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Invalid {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

impl From<String> for Invalid {
    fn from(message: String) -> Invalid {
        Invalid::new(message)
    }
}

impl From<&str> for Invalid {
    fn from(message: &str) -> Invalid {
        Invalid::new(message)
    }
}

impl Error {
    /// A content error in `path` at `field`.
    pub fn input(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        cause: impl Into<Invalid>,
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
        self.map_err(|e| Error::input(path, field, Invalid::from_error(e)))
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
