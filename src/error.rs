//! One error type for the whole crate.
//!
//! Every error that comes from user input (a scene file, an OBJ, a command-line value, an EXR given to a
//! command) is an [`Error::Input`]: it names the file and the problem and maps to exit code 2. Everything
//! else (a disk that fills up while writing, a job too large for the memory the process may use) is an
//! [`Error::Io`] or an [`Error::Limit`] and maps to exit code 1; a render stopped by a signal is
//! [`Error::Interrupted`] (exit code 130). A batch that
//! finished with failed scenes, or was interrupted, is an [`Error::Batch`] (exit code 1 or 130).

use std::path::{Path, PathBuf};

/// The crate's error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input: a file that cannot be read or parsed, or a value that is out of range.
    #[error("{}: {msg}", file.display())]
    Input { file: PathBuf, msg: String },
    /// A bad command-line combination that names no file.
    #[error("{0}")]
    Usage(String),
    /// A failure that is not the user's input, e.g. writing the output.
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A limit of the machine or the process (memory), not of the input: exit code 1.
    #[error("{}: {msg}", file.display())]
    Limit { file: PathBuf, msg: String },
    /// Stopped by SIGINT, SIGTERM or SIGHUP before anything was written: exit code 130.
    #[error("{0}")]
    Interrupted(String),
    /// A batch that ran to its end or was stopped, but not every scene succeeded: `code` is 1 when a
    /// scene failed and 130 when a signal (SIGINT, SIGTERM) stopped it.
    #[error("{msg}")]
    Batch { msg: String, code: u8 },
    /// `phongrt compare` ran and the images differ beyond a `--fail` threshold: exit code 3, used
    /// for nothing else.
    #[error("{0}")]
    Threshold(String),
}

impl Error {
    /// An input error about `file`.
    pub fn input(file: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Input {
            file: file.as_ref().to_path_buf(),
            msg: msg.into(),
        }
    }

    /// An I/O failure on `file`.
    pub fn io(file: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            file: file.as_ref().to_path_buf(),
            source,
        }
    }

    /// The process exit code for this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Input { .. } | Error::Usage(_) => 2,
            Error::Io { .. } | Error::Limit { .. } => 1,
            Error::Interrupted(_) => 130,
            Error::Batch { code, .. } => *code,
            Error::Threshold(_) => 3,
        }
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, Error>;
