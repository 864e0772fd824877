//! A campaign from start to end, as `tcs campaign run` and the Python
//! binding make it: the runs ([`crate::run::runner::run`]), then the reports
//! ([`write_reports`]: risk map, summary, runs.csv), then the count of failed
//! runs. The runner knows nothing of the reports; this is where they meet.

use std::path::Path;

use crate::design::spec::Campaign;
use crate::error::RunnerError;
use crate::run::runner::{run, write_atomic, Outcome, Progress, RunConfig, RISK_MAP, RUNS, RUNS_CSV, SUMMARY};

/// Builds `risk_map.json`, `summary.json` and `runs.csv` (the journal as a
/// flat table, [`crate::outputs::table`]) from the journal in `dir`.
pub fn write_reports(c: &Campaign, dir: &Path) -> Result<crate::outputs::report::RiskMap, RunnerError> {
    let journal = dir.join(RUNS);
    let mut error = None;
    let records = crate::outputs::report::records(&journal)?.map_while(|r| match r {
        Ok(r) => Some(r),
        Err(e) => {
            error = Some(e);
            None
        }
    });
    let (map, summary) = crate::outputs::report::build(c, records);
    if let Some(e) = error {
        return Err(e);
    }
    write_atomic(&dir.join(RISK_MAP), (serde_json::to_string_pretty(&map).expect("map") + "\n").as_bytes())?;
    write_atomic(&dir.join(SUMMARY), (serde_json::to_string_pretty(&summary).expect("summary") + "\n").as_bytes())?;
    let csv = dir.join(RUNS_CSV);
    crate::outputs::table::write_csv(c, &journal, &csv).map_err(|e| match e.on(&csv) {
        crate::outputs::table::TableError::Bad(m) => RunnerError::Conflict(m),
        crate::outputs::table::TableError::Io { path, source } => RunnerError::Io { path, source },
        crate::outputs::table::TableError::Write(source) => RunnerError::Io { path: csv.clone(), source },
    })?;
    Ok(map)
}

/// A campaign run to its end, as `tcs campaign run` and the Python binding
/// make it: the runs ([`run`](crate::run::runner::run)), then the reports ([`write_reports`]), then
/// the count of failed runs in the journal ([`failed_runs`]).
#[derive(Debug, Clone)]
pub struct Finished {
    pub outcome: Outcome,
    pub map: crate::outputs::report::RiskMap,
    /// Runs of the journal that did not complete (numerical failure,
    /// invalid sample, caught panic).
    pub failed: u64,
    /// The first [`FIRST_FAILED`] of their indices.
    pub first_failed: Vec<u64>,
}

/// Runs the campaign into `cfg.out` and writes its reports; the caller holds
/// the folder's lock ([`fsio::DirLock`]).
pub fn run_and_report(c: &Campaign, cfg: &RunConfig, progress: &dyn Progress) -> Result<Finished, RunnerError> {
    let outcome = run(c, cfg, progress)?;
    let map = write_reports(c, &cfg.out)?;
    let (failed, first_failed) = failed_runs(&cfg.out.join(RUNS))?;
    Ok(Finished { outcome, map, failed, first_failed })
}

/// Failed-run indices named in messages.
pub const FIRST_FAILED: usize = 10;

/// How many runs of the journal did not complete (numerical failure,
/// invalid sample, caught panic), and the first [`FIRST_FAILED`] indices.
pub fn failed_runs(journal: &Path) -> Result<(u64, Vec<u64>), RunnerError> {
    let mut n = 0;
    let mut first = Vec::new();
    for r in crate::outputs::report::records(journal)? {
        let r = r?;
        if r.status != crate::run::record::Status::Ok {
            n += 1;
            if first.len() < FIRST_FAILED {
                first.push(r.index);
            }
        }
    }
    Ok((n, first))
}
