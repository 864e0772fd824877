//! The report's error, with its kind: a folder that is missing a file or
//! holds a damaged one is bad input naming the file; a failed write is I/O.

use tcs_core::{Classified, ErrorKind};

/// Why a report could not be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ReportError {
    pub kind: ErrorKind,
    pub message: String,
}

impl ReportError {
    /// A missing, damaged or foreign file of the folder (exit 2).
    pub fn bad(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::BadInput, message: message.into() }
    }

    /// A file that could not be read or written (exit 4).
    pub fn io(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Io, message: message.into() }
    }
}

impl Classified for ReportError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

macro_rules! from_classified {
    ($($t:ty),+) => {
        $(impl From<$t> for ReportError {
            fn from(e: $t) -> Self {
                Self { kind: e.kind(), message: e.to_string() }
            }
        })+
    };
}
from_classified!(
    tcs_io::fsio::FsError,
    tcs_io::json::JsonError,
    tcs_io::input::InputFailure,
    tcs_campaign::RunnerError,
    tcs_campaign::SpecError,
    tcs_campaign::outputs::table::TableError,
    tcs_core::RunError
);

impl From<std::io::Error> for ReportError {
    fn from(e: std::io::Error) -> Self {
        Self::io(e.to_string())
    }
}

impl From<std::fmt::Error> for ReportError {
    fn from(e: std::fmt::Error) -> Self {
        Self { kind: ErrorKind::Internal, message: e.to_string() }
    }
}

impl From<serde_json::Error> for ReportError {
    fn from(e: serde_json::Error) -> Self {
        Self { kind: ErrorKind::Internal, message: e.to_string() }
    }
}

impl<E: std::error::Error + Send + Sync> From<plotters::drawing::DrawingAreaErrorKind<E>> for ReportError {
    fn from(e: plotters::drawing::DrawingAreaErrorKind<E>) -> Self {
        Self::io(format!("drawing a figure: {e}"))
    }
}
