//! What a campaign's journal becomes: risk maps, summaries, regression
//! tests, flat tables and time series.

pub mod parquet_out;
pub mod regress;
pub mod report;
pub mod series;
pub mod stats;
pub mod table;
