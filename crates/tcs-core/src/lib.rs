//! # tcs-core
//!
//! Dynamics of the tethered combination system (TCS) of the reference paper
//! *Dynamics of tether-tugging reorbiting with net capture*: a tug towing a
//! net-captured GEO debris object through a tether and four bridles, with a
//! small constant thrust, up to the graveyard orbit.
//!
//! - [`params`]: Table 1 and CONVENTIONS.md parameters, thresholds, tolerances.
//! - [`scenario`]: one run's thrust, end, deviations (serde types).
//! - [`model`]: state, right-hand side (eqs. (3)–(18)), observables.
//! - [`integrator`]: DOPRI5 with dense output, root and extremum finders.
//! - [`sim`]: the driver: cable-switch location, risk events, extremes.
//! - [`frames`]: rotations, quaternions, Euler 3-1-2.
//!
//! No files, no printing: callers pass data in and get data out.

// Index loops over cables, channels and vector components read like the
// equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod error;
pub mod frames;
pub mod integrator;
pub mod metrics;
pub mod model;
pub mod params;
pub mod scenario;
pub mod sim;

pub use error::{InputError, NumericalFailure};
pub use metrics::{Metrics, Risks, RISK_NAMES};
pub use model::{Model, Observables};
pub use params::{Params, Thresholds, Tolerance};
pub use scenario::{Deviation, End, Scenario};
pub use sim::{simulate, NoObserver, Observer, Recorder, RunError, RunOptions};
