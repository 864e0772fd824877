//! The error of the campaign crate's runs, reports and studies, with its
//! [`ErrorKind`] for the one table that maps it to an exit code or an
//! exception class.

use tcs_core::{Classified, ErrorKind};
use tcs_io::fsio::FsError;

/// Why a campaign could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// Reading or writing `path` failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The worker pool could not be started.
    #[error("thread pool: {0}")]
    ThreadPool(String),
    /// Run `index`'s record could not be serialised.
    #[error("run {index}: record: {message}")]
    Record { index: u64, message: String },
    /// The output folder belongs to something else, or its files are damaged.
    #[error("{0}")]
    Conflict(String),
    /// A file that cannot be read or written safely (a planted link, a
    /// device, too large, a locked folder, or an I/O error).
    #[error(transparent)]
    File(#[from] FsError),
    /// [`crate::Progress::stop_requested`] stopped the campaign with `done` of its
    /// `in_scope` runs in the journal.
    #[error("stopped with {done} of {in_scope} runs in the journal; finish with resume")]
    Stopped { done: u64, in_scope: u64 },
}

impl Classified for RunnerError {
    fn kind(&self) -> ErrorKind {
        match self {
            RunnerError::Io { .. } => ErrorKind::Io,
            // The system refused threads (a process or address-space limit).
            RunnerError::ThreadPool(_) => ErrorKind::Io,
            RunnerError::Record { .. } => ErrorKind::Internal,
            RunnerError::Conflict(_) => ErrorKind::BadInput,
            RunnerError::File(e) => e.kind(),
            RunnerError::Stopped { .. } => ErrorKind::Interrupted,
        }
    }
}
