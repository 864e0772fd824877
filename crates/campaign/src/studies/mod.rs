//! Studies on top of campaigns and single runs: safe envelopes, rare-event
//! probabilities, Sobol' sensitivity (and the journal both keep), ranking a
//! finished campaign's inputs, and the accuracy contract.

pub mod accuracy;
pub mod envelope;
pub mod rank;
pub mod rare;
pub mod sensitivity;
pub mod study;

/// Why an estimator (subset simulation, importance sampling, the design
/// point, Sobol' indices) gave no estimate: its settings cannot be used
/// (bad input), or it stopped (a run of the limit state failed, a value
/// was not finite, no design point was found: numerical, and the study's
/// journal keeps every run made). The message says which.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EstimateError {
    #[error("{0}")]
    Settings(String),
    #[error("{0}")]
    Stopped(String),
}

impl tcs_core::Classified for EstimateError {
    fn kind(&self) -> tcs_core::ErrorKind {
        match self {
            EstimateError::Settings(_) => tcs_core::ErrorKind::BadInput,
            EstimateError::Stopped(_) => tcs_core::ErrorKind::Numerical,
        }
    }
}
