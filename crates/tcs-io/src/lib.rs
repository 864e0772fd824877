//! # tcs-io
//!
//! The file discipline every part of tcs shares, and nothing else: it knows
//! no campaign, envelope or study.
//!
//! - [`fsio`]: every output written through a unique temporary and a rename,
//!   links refused, inputs read only from regular files up to a limit, the
//!   bounded reader of every JSON-lines journal, the output folder's lock.
//! - [`json`]: strict JSON (no duplicate keys, no positional forms, no
//!   trailing content), errors naming the field path and the line.
//! - [`input`]: reading an input file (scenario, campaign, envelope, study)
//!   strictly, as the CLI and the Python binding both do.
//! - [`limits`]: the documented limits on sizes and counts.
//! - [`guard`]: a panic inside one run becomes that run's failure.
//! - [`seal`]: the check that ends each journal line, so that a line
//!   edited after tcs wrote it is refused, not believed.

pub mod fsio;
pub mod guard;
pub mod input;
pub mod json;
pub mod limits;
pub mod seal;
pub mod suggest;
