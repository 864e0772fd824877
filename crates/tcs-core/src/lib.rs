//! # tcs-core
//!
//! Dynamics of the tethered combination system (TCS) of the reference paper
//! *Dynamics of tether-tugging reorbiting with net capture*: a tug towing a
//! net-captured GEO debris object through a tether and four bridles, with a
//! small constant thrust, up to the graveyard orbit.
//!
//! - [`params`]: Table 1 and docs/model.md parameters, thresholds, tolerances.
//! - [`scenario`]: one run's thrust, end, deviations (serde types).
//! - [`control`]: mitigations: thrust profiles and feedback, tug attitude control.
//! - [`model`]: state, right-hand side (eqs. (3)–(18)), observables.
//! - [`integrator`]: RODAS5P (default), ROS34PW2, DOPRI5 with dense output,
//!   root and extremum finders.
//! - [`risk`]: the seven risks, their classes, counted sets.
//! - [`events`]: the event table (channels, levels, slack episodes) and
//!   the in-step location of extrema and crossings.
//! - [`sim`]: the driver: steps, cable switches, end conditions, channels.
//! - [`frames`]: rotations, quaternions, Euler 3-1-2.
//!
//! No files, no printing: callers pass data in and get data out.

// Index loops over cables, channels and vector components read like the
// equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod error;
pub mod events;
pub mod frames;
pub mod integrator;
pub mod metrics;
pub mod model;
pub mod params;
pub mod risk;
pub mod scenario;
pub mod sim;

pub use error::{Classified, ErrorKind, FailureKind, InputError, Num, NumericalFailure};
pub use metrics::{EndReason, Metrics, SlackSummary};
pub use model::{Model, Observables};
pub use params::{Params, Thresholds, Tolerance};
pub use risk::{DecidingMargins, PerRisk, Risk, RiskClass, RiskSet, Risks};
pub use scenario::{AfterRupture, Deviation, End, Scenario};
pub use sim::{simulate, NoObserver, Observer, Recorder, RunError, RunOptions};
