//! The optional methods against the same closed forms as the default
//! (RODAS5P): DOPRI5, explicit and held by the node's stiff mode to ~11 ms
//! steps, and ROS34PW2, a 3rd-order Rosenbrock-W method with the same
//! analytic Jacobian. Each must get the physics right; the default must do
//! it with far fewer right-hand-side evaluations than DOPRI5.

use crate::common::{rel, run, scenario};
use tcs_core::params::Method;
use tcs_core::Scenario;

fn rosw(mut s: Scenario) -> Scenario {
    s.tolerance.method = Method::Ros34pw2;
    s
}

fn dopri5(mut s: Scenario) -> Scenario {
    s.tolerance.method = Method::Dopri5;
    s
}

/// Closed form F·(m2 + m_P2)/m_tot with the end mass (see paper_validation.rs).
#[test]
fn rosw_reference_steady_tension_closed_form() {
    let m = run(&rosw(scenario("reference")));
    let cf = 0.5 * 2501.0 / (m.final_state.tug_mass_kg + 2501.0);
    assert!(rel(m.steady_tension_n, cf) < 5e-5, "{} vs {cf}", m.steady_tension_n);
}

/// DOPRI5 on the same closed form, and the cost ratio: the default method
/// needs at least 10× fewer right-hand-side evaluations (measured ≈ 30×).
#[test]
fn dopri5_reference_steady_tension_and_cost() {
    let d = run(&dopri5(scenario("reference")));
    let cf = 0.5 * 2501.0 / (d.final_state.tug_mass_kg + 2501.0);
    assert!(rel(d.steady_tension_n, cf) < 5e-5, "{} vs {cf}", d.steady_tension_n);
    let m = run(&scenario("reference"));
    assert!(
        m.solver.rhs_evaluations * 10 < d.solver.rhs_evaluations,
        "default {} vs dopri5 {}",
        m.solver.rhs_evaluations,
        d.solver.rhs_evaluations
    );
}

/// Case 3's first impact: the series Kelvin–Voigt closed form 49.196 N.
#[test]
fn rosw_case3_impact_closed_form() {
    let m = run(&rosw(scenario("case3_longitudinal")));
    assert!(rel(m.tether_tension_max_n, 49.196) < 2e-3, "{}", m.tether_tension_max_n);
    let t = m.tether_slack.first_episode_t_s.unwrap();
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
