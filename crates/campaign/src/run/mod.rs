//! Running a campaign: one run's record and the journal that collects them.

pub mod record;
pub mod runner;
