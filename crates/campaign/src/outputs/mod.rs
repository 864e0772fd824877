//! What a campaign's journal becomes: risk maps, summaries, regression
//! tests, flat tables, time series and the accuracy contract's tolerances.

pub mod parquet_out;
pub mod regress;
pub mod report;
pub mod series;
pub mod stats;
pub mod table;
pub mod tolerance;
