//! # tcs-campaign
//!
//! Monte Carlo dispersion campaigns on top of `tcs-core`: sampling of
//! deviations and thrust levels, parallel runs (rayon), risk classification,
//! risk maps, safe envelopes and regression statistics.
//!
//! The campaign issue fills this crate; until then it only names its place
//! in the workspace.
