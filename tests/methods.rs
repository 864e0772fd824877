//! The Rosenbrock-W option (ROS34PW2 with the node's analytic Jacobian
//! rows) against the same closed forms as the default method: it must get
//! the physics right, at a fraction of the steps. (It does not meet the
//! 1e-4 self-consistency of every metric at rtol 1e-8 in every scenario —
//! `tcs bench` shows the attitude-loss time of S1 off by 1.4 ms and a ψ2
//! maximum of S2 off by 0.5% — so it is not the default.)

mod common;

use common::{rel, run, scenario};
use tcs_core::params::Method;
use tcs_core::Scenario;

fn rosw(mut s: Scenario) -> Scenario {
    s.tolerance.method = Method::Ros34pw2;
    s.tolerance.rtol = 1e-8;
    s.tolerance.atol = 1e-8;
    s
}

/// Closed form F·(m2 + m_P2)/m_tot with the end mass (see paper_validation.rs).
#[test]
fn rosw_reference_steady_tension_closed_form() {
    let m = run(&rosw(scenario("reference")));
    let cf = 0.5 * 2501.0 / (m.final_state.tug_mass_kg + 2501.0);
    assert!(rel(m.steady_tension_n, cf) < 5e-5, "{} vs {cf}", m.steady_tension_n);
    let d = run(&scenario("reference"));
    assert!(
        m.solver.rhs_evaluations * 5 < d.solver.rhs_evaluations,
        "{} vs {}",
        m.solver.rhs_evaluations,
        d.solver.rhs_evaluations
    );
}

/// Case 3's first impact: the series Kelvin–Voigt closed form 49.196 N.
#[test]
fn rosw_case3_impact_closed_form() {
    let m = run(&rosw(scenario("case3_longitudinal")));
    assert!(rel(m.tether_tension_max_n, 49.196) < 2e-3, "{}", m.tether_tension_max_n);
    let t = m.risks.tether_slack.unwrap();
    assert!((t - 4.372).abs() < 0.01, "{t}");
}

/// Table 3 at 0.5 N: the whole reorbit, 22.59 h, and the fuel closed form.
#[test]
fn rosw_table3_0p5_reorbit() {
    let m = run(&rosw(scenario("table3_0p5n")));
    let t_h = m.final_state.t_s / 3600.0;
    assert!((t_h - 22.59).abs() < 0.01, "{t_h}");
    assert!(rel(m.final_state.fuel_used_kg, 0.5 * m.final_state.t_s / (296.0 * 9.80665)) < 1e-9);
}
