//! Reading an input file (scenario, campaign, envelope, study file) the one
//! way tcs reads them, for the CLI and the Python binding alike: a regular
//! file (no link, no device) of at most [`MAX_INPUT_BYTES`], UTF-8 text,
//! parsed strictly ([`crate::json`]) so that a failure names the file, the
//! field path and the line.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;
use tcs_core::{Classified, ErrorKind};

use crate::fsio::{self, FsError};
use crate::limits::{MAX_INPUT_BYTES, MAX_THREADS};

/// An input that cannot be used: bad input (a missing, unreadable, linked
/// or oversized file, malformed JSON, a value out of range) or, for a file
/// that exists but fails while being read, an I/O error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct InputFailure {
    pub kind: ErrorKind,
    pub message: String,
}

impl InputFailure {
    pub fn bad(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::BadInput, message: message.into() }
    }
}

impl Classified for InputFailure {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// Reads an input file as text: a regular file of at most `limit_bytes`,
/// valid UTF-8. A missing or unreadable input is bad input (exit 2), as is
/// a link, a device or a file over the limit.
pub fn read_text(path: &Path, limit_bytes: u64) -> Result<String, InputFailure> {
    let bytes = fsio::read_limited(path, limit_bytes).map_err(|e| match e {
        FsError::Io { path, source } => InputFailure::bad(format!("{}: cannot read: {source}", path.display())),
        e => InputFailure { kind: e.kind(), message: e.to_string() },
    })?;
    String::from_utf8(bytes).map_err(|e| InputFailure::bad(format!("{}: not UTF-8 text: {e}", path.display())))
}

/// Parses a JSON input file into `T` strictly; a failure names the file,
/// the field path (e.g. `deviation.target_rate_deg_s`) and the line and
/// column.
pub fn read_json<T: DeserializeOwned + Serialize>(path: &Path) -> Result<T, InputFailure> {
    let text = read_text(path, MAX_INPUT_BYTES)?;
    parse_json(&text, &path.display().to_string())
}

/// Parses `text` (named `origin` in messages) into `T` strictly.
pub fn parse_json<T: DeserializeOwned + Serialize>(text: &str, origin: &str) -> Result<T, InputFailure> {
    crate::json::parse_limited(text, origin, crate::limits::MAX_INPUT_VALUES)
        .map_err(|e| InputFailure::bad(e.to_string()))
}

/// A worker-thread count: 1 ..= [`MAX_THREADS`] (`None`: all cores).
pub fn check_threads(threads: Option<usize>) -> Result<(), InputFailure> {
    match threads {
        Some(n) if n == 0 || n > MAX_THREADS => {
            Err(InputFailure::bad(format!("--threads: must be in 1..={MAX_THREADS}, got {n}")))
        }
        _ => Ok(()),
    }
}
