//! Documented limits on sizes and counts, checked before anything is
//! allocated or run: a tiny hostile file must not make tcs exhaust memory or
//! run for ever. Beyond a limit tcs exits 2 naming the field.

/// Runs of one campaign (samples × thrust levels × variants).
pub const MAX_RUNS: u64 = 10_000_000;
/// Thrust levels of a campaign or envelope.
pub const MAX_THRUST_LEVELS: usize = 1_000;
/// Variants of a campaign (designs compared on the same draws).
pub const MAX_VARIANTS: usize = 16;
/// Overrides of one variant.
pub const MAX_OVERRIDES: usize = 1_000;
/// Parts of an override's dotted path (the scenario is a few levels deep;
/// a path of millions of parts would nest as many objects).
pub const MAX_PATH_PARTS: usize = 32;
/// Points of a `grid` sampler's full factorial (= samples per thrust level).
pub const MAX_GRID_POINTS: u64 = 10_000_000;
/// Values of one `grid` distribution.
pub const MAX_GRID_VALUES: usize = 100_000;
/// Bins (or edges − 1) of one risk-map axis.
pub const MAX_BINS: usize = 10_000;
/// Cells of a risk map in all: the product of the axes' bins times the
/// thrust levels times the variants (each level of each variant has its
/// cells). A cell is ~1.4 kB of risk_map.json and ~0.4 kB in memory, so
/// the map stays under ~300 MB, within what `tcs report` and `tcs regress`
/// read back ([`MAX_OUTPUT_READ_BYTES`]); a million cells at each of 20
/// levels had taken 4.7 GB and aborted.
pub const MAX_CELLS: u64 = 200_000;
/// Coarse-scan points of an envelope axis or along a plane's ray.
pub const MAX_SCAN_POINTS: usize = 10_000;
/// Rays of an envelope plane.
pub const MAX_RAYS: usize = 10_000;
/// Bisection steps of an envelope switch (more than enough to reach the
/// spacing of doubles on any range).
pub const MAX_BISECTIONS: u32 = 200;
/// Scales of a probabilistic envelope.
pub const MAX_SCALES: usize = 1_000;
/// Rows of one time series (`simulate`, `campaign rerun`: duration_s /
/// `--sample-every`). timeseries.csv is streamed, so memory does not bind;
/// the file does: a million rows are ~360 MB, within what `tcs report`
/// reads back ([`MAX_OUTPUT_READ_BYTES`]), so `--plot` works up to the limit.
pub const MAX_SERIES_SAMPLES: f64 = 1_000_000.0;
/// Size of an input file (scenario, campaign, envelope) in bytes.
pub const MAX_INPUT_BYTES: u64 = 16 * 1024 * 1024;
/// Size of an output file read back (risk_map.json, summary.json, envelope.json,
/// metrics.json, timeseries.csv) in bytes.
pub const MAX_OUTPUT_READ_BYTES: u64 = 1024 * 1024 * 1024;
/// Worker threads (`--threads`): each is a real thread with its own stack.
pub const MAX_THREADS: usize = 4096;
/// A worker pool has at most this many threads per core the machine
/// reports: the runs are CPU-bound, so more only cost their start (1 000
/// threads took 10–14 s to run 8 runs) and address space.
pub const THREADS_PER_CORE: usize = 4;

/// The threads a worker pool starts for `work` items: what was asked
/// (`None`: one per core), at most one per item and at most
/// [`THREADS_PER_CORE`] per core, at least 1. The outputs do not depend on
/// it (every run is its own and written in index order).
pub fn pool_threads(requested: Option<usize>, work: u64) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let items = usize::try_from(work).unwrap_or(usize::MAX);
    requested.unwrap_or(cores).min(cores.saturating_mul(THREADS_PER_CORE)).min(items).max(1)
}

/// JSON values (numbers, strings, arrays, objects) in one input file, at
/// most: three grids of the largest size are 300 000; a 16 MiB file of
/// empty arrays would be 5 million, read whole before its first wrong
/// type is named.
pub const MAX_INPUT_VALUES: usize = 1_000_000;

#[cfg(test)]
mod tests {
    use super::*;

    /// The pool never exceeds the work or the per-core cap, and a request
    /// below both is what it gets.
    #[test]
    fn pool_threads_follow_the_work_and_the_machine() {
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
        assert_eq!(pool_threads(Some(MAX_THREADS), 8), 8.min(cores * THREADS_PER_CORE));
        assert_eq!(pool_threads(Some(MAX_THREADS), u64::MAX), cores * THREADS_PER_CORE);
        assert_eq!(pool_threads(None, u64::MAX), cores);
        assert_eq!(pool_threads(Some(1), 100), 1);
        assert_eq!(pool_threads(Some(3), 0), 1);
    }
}
