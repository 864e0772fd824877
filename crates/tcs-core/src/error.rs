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

/// A run that could not be completed numerically. It carries the time,
/// what went wrong and a readable summary of the state where it happened;
/// it is never a panic.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("numerical failure at t = {t_s:.6} s: {kind}; state: {state}")]
pub struct NumericalFailure {
    pub t_s: f64,
    pub kind: FailureKind,
    pub state: String,
}

/// Why a run failed numerically: each way the driver gives up, one
/// variant (its message is the variant's `Display`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FailureKind {
    /// The step the error control asks for fell below 1e-13·max(|t|, 1) s.
    StepUnderflow { h_s: f64 },
    /// More than `tolerance.max_steps` steps.
    StepLimit { max_steps: u64 },
    /// The state became NaN or infinite.
    NonFinite,
    /// 10 000 cable switches within `span_s` (< 1e-4 s) of simulated time.
    Chatter { switches: u32, span_s: f64 },
    /// More cable switches in one run than [`crate::sim::MAX_MODE_SWITCHES`].
    SwitchLimit { max_switches: u64 },
    /// One step burnt the tug's mass to below 1e-6 of its initial value:
    /// past the dry mass, where the run ends first (`propellant_exhausted`),
    /// so only a step that overshot it by the whole propellant gets here.
    MassExhausted,
}

impl FailureKind {
    /// The kind's name in snake case (`step_underflow`, …).
    pub fn name(&self) -> &'static str {
        match self {
            FailureKind::StepUnderflow { .. } => "step_underflow",
            FailureKind::StepLimit { .. } => "step_limit",
            FailureKind::NonFinite => "non_finite_state",
            FailureKind::Chatter { .. } => "cable_chatter",
            FailureKind::SwitchLimit { .. } => "switch_limit",
            FailureKind::MassExhausted => "mass_exhausted",
        }
    }
}

impl std::fmt::Display for FailureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureKind::StepUnderflow { h_s } => write!(f, "step size underflow (h = {h_s:.3e} s)"),
            FailureKind::StepLimit { max_steps } => write!(f, "more than tolerance.max_steps = {max_steps} steps"),
            FailureKind::NonFinite => write!(f, "state became non-finite"),
            FailureKind::Chatter { switches, span_s } => {
                write!(f, "cable modes chatter: {switches} switches in {span_s:.3e} s of simulated time")
            }
            FailureKind::SwitchLimit { max_switches } => write!(f, "more than {max_switches} cable switches"),
            FailureKind::MassExhausted => write!(f, "the tug's mass is exhausted (all of it burnt as propellant)"),
        }
    }
}
