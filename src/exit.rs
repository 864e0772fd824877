//! Exit codes of `tcs`, documented once (also in `tcs --help` and README).
//!
//! | code | meaning |
//! | --- | --- |
//! | 0 | success (`regress`: no significant change) |
//! | 1 | a difference found: `regress`, a significant change; `campaign rerun`, a rerun that differs from its line of runs.jsonl (the fields are named) |
//! | 2 | bad input: malformed or hostile file, unknown field, wrong type, non-physical value, a limit exceeded, an output folder that is not comparable or not a tcs output folder |
//! | 3 | `simulate`: the run failed numerically (the message gives the time and the state) |
//! | 4 | an I/O error (a file cannot be read or written, the output folder is locked by another process) or an internal error |
//! | 5 | finished, but some runs failed (numerical failure, invalid sample, caught panic) or a benchmark accuracy check failed; `--allow-failures` turns this into 0 |
//!
//! A closed standard output (`tcs ... | head -1`) ends the program quietly.
//! `campaign run` interrupted by SIGINT or SIGTERM writes the manifest's
//! count of the runs in the journal, then exits 128 + signal (130, 143).

use tcs_core::{Classified, ErrorKind};

pub const OK: i32 = 0;
/// `tcs regress`: a significant change; `tcs campaign rerun`: the rerun
/// differs from the journal.
pub const CHANGED: i32 = 1;
pub const BAD_INPUT: i32 = 2;
pub const NUMERICAL: i32 = 3;
pub const IO: i32 = 4;
pub const FAILED_RUNS: i32 = 5;

/// The table above, for `tcs --help`.
pub const HELP: &str = "Exit codes:
  0  success (regress: no significant change)
  1  a difference: regress, a significant change; campaign rerun, the run differs from runs.jsonl
  2  bad input (file, field, limit; an output folder not comparable or not a tcs output)
  3  simulate: the run failed numerically
  4  I/O error (or the output folder is locked by another tcs process)
  5  finished with failed runs (or a bench accuracy FAIL); --allow-failures gives 0
  130/143  campaign run interrupted (SIGINT/SIGTERM): manifest updated, finish with --resume
";

/// Marks an error as bad input (exit 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Marks an error as a numerical failure (exit 3).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Numerical(pub String);

/// Marks an error as I/O (exit 4); unmarked errors are exit 4 too.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Io(pub String);

macro_rules! marker_kind {
    ($($t:ty => $k:ident),+) => {
        $(impl Classified for $t {
            fn kind(&self) -> ErrorKind {
                ErrorKind::$k
            }
        })+
    };
}
marker_kind!(BadInput => BadInput, Numerical => Numerical, Io => Io);

/// The exit code of an error kind: the one table.
pub fn code(kind: ErrorKind) -> i32 {
    match kind {
        ErrorKind::BadInput => BAD_INPUT,
        ErrorKind::Numerical => NUMERICAL,
        ErrorKind::Io | ErrorKind::Locked | ErrorKind::Internal => IO,
        ErrorKind::Interrupted => 128 + libc::SIGINT,
    }
}

/// The kind of the first error in `e`'s chain that knows its kind (the
/// outermost context that says one wins); an error that says none is I/O.
pub fn kind_of(e: &anyhow::Error) -> ErrorKind {
    e.chain().find_map(classified).unwrap_or(ErrorKind::Io)
}

/// The kind of one link of an error chain, when it is one of tcs's errors.
fn classified(c: &(dyn std::error::Error + 'static)) -> Option<ErrorKind> {
    macro_rules! first_of {
        ($($t:ty),+) => {
            $(if let Some(e) = c.downcast_ref::<$t>() {
                return Some(e.kind());
            })+
        };
    }
    first_of!(
        BadInput,
        Numerical,
        Io,
        tcs_io::input::InputFailure,
        tcs_io::json::JsonError,
        tcs_io::fsio::FsError,
        tcs_core::InputError,
        tcs_core::NumericalFailure,
        tcs_core::RunError,
        tcs_campaign::SpecError,
        tcs_campaign::RunnerError,
        tcs_campaign::outputs::table::TableError,
        tcs_campaign::merge::MergeError,
        tcs_campaign::studies::study::StudyError,
        tcs_campaign::studies::EstimateError,
        tcs_report::ReportError
    );
    None
}

pub fn code_of(e: &anyhow::Error) -> i32 {
    code(kind_of(e))
}

/// A failed write to standard output (`> /dev/full`, a full disk): an I/O
/// error, exit 4, with one line saying so.
pub fn stdout_failed(e: std::io::Error) -> anyhow::Error {
    Io(format!("failed printing to stdout: {e}")).into()
}

/// Ends the process quietly when standard output is closed (`tcs ... |
/// head -1`): a write to a closed pipe kills it with SIGPIPE, as for any
/// Unix filter, instead of an error for every line.
pub fn quiet_broken_pipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to its default at start-up,
    // before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
