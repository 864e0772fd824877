//! The `tcs` binary's integration tests, one test binary with a module per
//! area (linking the engine once instead of once per file). `common` holds
//! the helpers: running the binary, temporary folders, reading outputs.
//!
//! The browser and Slurm tests are ignored by `cargo test`; `.ci/run` runs
//! them with `cargo test --release --test it -- --ignored browser::` and
//! `... slurm::` after installing Chromium and starting a local cluster.

mod analyst;
mod architecture;
mod browser;
mod campaign;
mod cli;
mod common;
mod control;
mod convergence;
mod envelope;
mod hostile;
mod hostile_outputs;
mod hostile_props;
mod methods;
mod paper_validation;
mod rare;
mod regress;
mod report;
mod risk_verdicts;
mod slurm;
mod variants;
