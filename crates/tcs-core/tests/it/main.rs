//! tcs-core's integration tests: conservation laws and free flight
//! (`invariants`), the mitigations against closed forms (`mitigation`).

mod invariants;
mod mitigation;
