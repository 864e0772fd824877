//! Convergence: the accuracy contract (`tcs_campaign::studies::accuracy`, stated in
//! its module doc and README "Speed") on the paper's reference state and
//! Cases 1–3 at the default method and tolerance. Every metric of
//! `metrics.json` lies within max(1e-4 relative, its kind's decision-scale
//! floor: 1e-3°, 1e-4 N, 1e-4 m, 1e-3 s, ...) of a tight run (DOPRI5, an
//! independent explicit method, at 1000× tighter tolerance), and every
//! discrete result is the tight run's; a metric that an ensemble of tight
//! runs with 1e-9 relative perturbations of the initial state spreads
//! wider than its tolerance (ill-conditioned) must lie in the ensemble's
//! range widened by it. `tcs bench` runs the same check on S1–S4 with 8
//! members; here 4, to keep CI short. A last test shows the check is not
//! vacuous: 100× the default tolerance breaks it on Case 3.

use crate::common::scenario;
use tcs_campaign::studies::accuracy;

const MEMBERS: usize = 4;

fn check(name: &str) -> accuracy::ContractReport {
    let s = scenario(name);
    assert_eq!(s.tolerance.method, tcs_core::params::Method::Rodas5p, "the default method");
    assert_eq!(s.tolerance, tcs_core::Tolerance::default(), "{name}: the default tolerance");
    let (_, r) = accuracy::run_and_check(&s, MEMBERS).expect("runs");
    let w = r.worst().expect("metrics");
    println!(
        "{name}: worst {:.3} of tol at {} (value {:?}, tight {:?}, tol {:?})",
        w.score, w.metric, w.value, w.tight, w.tol
    );
    for c in r.ill_conditioned() {
        println!("{name}: ill-conditioned {} = {:?} in {:?} (tol {:?})", c.metric, c.value, c.ensemble_range, c.tol);
    }
    let bad: Vec<_> = r.failures().collect();
    assert!(bad.is_empty(), "{name}: the accuracy contract fails for {bad:#?}");
    r
}

#[test]
fn convergence_reference_state() {
    check("reference");
}

#[test]
fn convergence_case1_target_spin() {
    check("case1_target_spin");
}

#[test]
fn convergence_case2_transversal() {
    check("case2_transversal");
}

#[test]
fn convergence_case3_repeated_slack() {
    check("case3_longitudinal");
}

/// At 100× the default rtol and atol (2e-6) the contract fails on Case 3
/// on its physical extremes: measured, the steady tension 56 tolerances
/// off (1e-4 of 1.50 N), ψ1 and the tug's attitude maxima 2.2 and 2.3
/// (`tcs bench --rtol 1e-6` shows the same on S1–S3: ψ1, ψ2 and the
/// Euler maxima 3 to 79 tolerances off).
#[test]
fn the_contract_fails_at_100_times_the_default_tolerance() {
    let mut s = scenario("case3_longitudinal");
    let d = tcs_core::Tolerance::default();
    let m = tcs_core::simulate(&s, &Default::default(), &mut tcs_core::NoObserver).expect("run");
    s.tolerance.rtol = 100.0 * d.rtol;
    s.tolerance.atol = 100.0 * d.atol;
    let loose = tcs_core::simulate(&s, &Default::default(), &mut tcs_core::NoObserver).expect("run");
    let mut base = s.clone();
    base.tolerance = d;
    let e = accuracy::ensemble(&base, MEMBERS, &Default::default()).expect("runs");
    assert!(accuracy::check(&m, &e).ok(), "the default passes");
    let r = accuracy::check(&loose, &e);
    let bad: Vec<_> = r.failures().map(|c| (c.metric.clone(), c.score)).collect();
    println!("case3 at 100× the tolerance: {bad:?}");
    assert!(bad.iter().any(|(k, s)| k == "steady_tension_n" && *s > 10.0), "{bad:?}");
    assert!(bad.iter().any(|(k, s)| k == "psi1_max_deg" && *s > 1.5), "{bad:?}");
}
