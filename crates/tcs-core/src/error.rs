//! Error types of the core: bad input (named by field) and numerical failure
//! of a run (a result of its own, with the time and the state).

use thiserror::Error;

/// What kind of failure an error is, for the one table that turns it into
/// an exit code (the CLI's `exit.rs`) or an exception class (the Python
/// binding). Every library error of tcs says its kind through
/// [`Classified::kind`]; nobody classifies by reading a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// A malformed, hostile or non-physical input, a limit exceeded, an
    /// output folder that is not comparable or not tcs's (exit 2).
    BadInput,
    /// A run that failed numerically (exit 3).
    Numerical,
    /// A file that could not be read or written (exit 4).
    Io,
    /// The output folder is held by another tcs process (exit 4).
    Locked,
    /// A bug: a caught panic, a thread that could not start (exit 4).
    Internal,
    /// A long command stopped on request (SIGINT, SIGTERM, a Python
    /// KeyboardInterrupt) with its work journaled: exit 128 + signal.
    Interrupted,
}

/// An error that knows its [`ErrorKind`].
pub trait Classified: std::error::Error {
    fn kind(&self) -> ErrorKind;
}

impl Classified for InputError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::BadInput
    }
}

impl Classified for NumericalFailure {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Numerical
    }
}

/// A scenario or parameter value that cannot be used, named by its field path.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {message}")]
pub struct InputError {
    /// Dotted path of the offending field, e.g. `params.node_mass_kg`.
    pub field: String,
    pub message: String,
}

impl InputError {
    pub fn field(field: &str, message: impl Into<String>) -> Self {
        Self { field: field.to_string(), message: message.into() }
    }
}

/// A number as a message shows it: as written for ordinary magnitudes
/// (`0.5`, `3000`, from 1e-5 to below 1e9), in exponent form beyond them
/// (`1e12`, `1e300`, `5e-324`), where `{}` of an f64 prints every one of
/// 300 digits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        let exponent = a.is_finite() && a != 0.0 && !(1e-5..1e9).contains(&a);
        match (exponent, f.precision()) {
            (true, Some(p)) => write!(f, "{:.*e}", p, self.0),
            (true, None) => write!(f, "{:e}", self.0),
            (false, Some(p)) => write!(f, "{:.*}", p, self.0),
            (false, None) => write!(f, "{}", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Num;

    #[test]
    fn numbers_in_messages_stay_short() {
        let shown: Vec<String> =
            [0.5, 3000.0, -2.25, 0.0, 1e300, -1e308, 5e-324, 1e-6, 1e12, f64::NAN, f64::INFINITY, 123456.0]
                .iter()
                .map(|x| Num(*x).to_string())
                .collect();
        assert_eq!(
            shown,
            ["0.5", "3000", "-2.25", "0", "1e300", "-1e308", "5e-324", "1e-6", "1e12", "NaN", "inf", "123456"]
        );
    }
}

/// A run that could not be completed numerically. It carries the time and a
/// readable summary of the state where it happened; it is never a panic.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("numerical failure at t = {t_s:.6} s: {message}; state: {state}")]
pub struct NumericalFailure {
    pub t_s: f64,
    pub message: String,
    pub state: String,
}
