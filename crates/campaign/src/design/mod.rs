//! What a campaign runs: the file, its field paths, and how each run index
//! becomes a thrust level and a set of deviations.

pub mod correlation;
pub mod normal;
pub mod paths;
pub mod qmc;
pub mod sampling;
pub mod spec;
