//! Exit codes of `tcs`, documented once.
//!
//! | code | meaning |
//! | --- | --- |
//! | 0 | success |
//! | 1 | an I/O or internal error |
//! | 2 | bad input: malformed file, unknown field, wrong type, non-physical value |
//! | 3 | the run failed numerically (the message gives the time and the state) |
//!
//! `tcs regress` uses 0 (no significant change), 1 (a significant change)
//! and 2 (not comparable: another campaign, or bad input).

pub const OK: i32 = 0;
/// `tcs regress`: a significant change.
pub const CHANGED: i32 = 1;
pub const FAILURE: i32 = 1;
pub const BAD_INPUT: i32 = 2;
pub const NUMERICAL: i32 = 3;

/// Marks an error as bad input (exit 2).
#[derive(Debug)]
pub struct BadInput(pub String);
impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadInput {}

/// Marks an error as a numerical failure (exit 3).
#[derive(Debug)]
pub struct Numerical(pub String);
impl std::fmt::Display for Numerical {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Numerical {}

pub fn code_of(e: &anyhow::Error) -> i32 {
    if e.chain().any(|c| c.is::<BadInput>()) {
        BAD_INPUT
    } else if e.chain().any(|c| c.is::<Numerical>()) {
        NUMERICAL
    } else {
        FAILURE
    }
}
