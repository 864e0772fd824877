//! Error types of the core: bad input (named by field) and numerical failure
//! of a run (a result of its own, with the time and the state).

use thiserror::Error;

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

/// A run that could not be completed numerically. It carries the time and a
/// readable summary of the state where it happened; it is never a panic.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("numerical failure at t = {t_s:.6} s: {message}; state: {state}")]
pub struct NumericalFailure {
    pub t_s: f64,
    pub message: String,
    pub state: String,
}
