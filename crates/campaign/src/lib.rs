//! # tcs-campaign
//!
//! Monte Carlo dispersion campaigns on top of `tcs-core`: a campaign file
//! ([`spec`]) names a base scenario, thrust levels and distributions of
//! scenario fields; [`sampling`] turns each run index into its deviations
//! deterministically; [`runner`] runs them on all cores (rayon) into an
//! append-only journal that survives interrupts and resumes; [`report`]
//! classifies them into risk maps and margin summaries ([`stats`]).

pub mod accuracy;
pub mod envelope;
pub mod fsio;
pub mod guard;
pub mod json;
pub mod limits;
pub mod merge;
pub mod parquet_out;
pub mod paths;
pub mod rank;
pub mod rare;
pub mod record;
pub mod regress;
pub mod report;
pub mod runner;
pub mod sampling;
pub mod sensitivity;
pub mod series;
pub mod spec;
pub mod stats;
pub mod study;
pub mod table;

pub use record::{RunRecord, Status};
pub use runner::{Manifest, NoProgress, Outcome, Progress, RunConfig, RunnerError, Shard};
pub use spec::{Campaign, CampaignFile, Distribution, SamplerKind, SpecError};
