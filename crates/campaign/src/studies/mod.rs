//! Studies on top of campaigns and single runs: safe envelopes, rare-event
//! probabilities, Sobol' sensitivity (and the journal both keep), ranking a
//! finished campaign's inputs, and the accuracy contract.

pub mod accuracy;
pub mod envelope;
pub mod rank;
pub mod rare;
pub mod sensitivity;
pub mod study;
