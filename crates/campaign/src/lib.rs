//! # tcs-campaign
//!
//! Monte Carlo dispersion campaigns and the studies built on them, on top of
//! `tcs-core` (the dynamics) and `tcs-io` (the file discipline). Four rooms,
//! each depending only on the ones above it:
//!
//! - [`design`]: what to run. The campaign file and its validation
//!   ([`design::spec`]), dotted field paths ([`design::paths`]), run index →
//!   thrust level and deviations ([`design::sampling`]) over the
//!   quasi-random and stratified designs ([`design::qmc`]) and the normal
//!   distribution's maths ([`design::normal`]).
//! - [`run`]: running it. One run's record ([`run::record`]); the journal,
//!   resume, shards and the worker pool ([`run::runner`]).
//! - [`outputs`]: what a finished journal becomes. Risk maps, summaries and
//!   the variants' paired comparison ([`outputs::report`]), their
//!   statistics ([`outputs::stats`]), regression ([`outputs::regress`]),
//!   the flat tables ([`outputs::table`], [`outputs::parquet_out`]) and
//!   time series ([`outputs::series`]).
//! - [`studies`]: questions asked of many campaigns or runs. Envelopes,
//!   rare events, sensitivity, the study journal, ranking a finished
//!   campaign, and the accuracy contract.
//!
//! At the root, [`pipeline`] runs a campaign and writes its reports (what
//! the CLI and the Python binding call) and [`merge`] joins shard folders.

pub mod design;
pub mod error;
pub mod merge;
pub mod outputs;
pub mod pipeline;
pub mod run;
pub mod studies;

pub use design::spec::{Campaign, CampaignFile, Distribution, SamplerKind, SpecError};
pub use error::RunnerError;
pub use run::record::{RunRecord, Status};
pub use run::runner::{Manifest, NoProgress, Outcome, Progress, RunConfig, Shard};
