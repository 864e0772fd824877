//! Validation against the reference paper's reported numbers
//! (`docs/model.md`; the paper's checkpoints) and against
//! closed forms. Each tolerance is a named constant with its reason. Where
//! the engine and the paper differ beyond a tolerance, the test says which is
//! wrong and why, and asserts what can be asserted honestly.

use crate::common::{rel, run, run_sampled, scenario, upward_crossings};
use tcs_core::Risk;
use tcs_core::Scenario;

/// Masses of Table 1.
const M2: f64 = 2500.0;
const M_NODE: f64 = 1.0;
/// Isp·g_e of eq. (13).
const ISP_GE: f64 = 296.0 * 9.80665;

/// Steady tension closed form. The paper's T = F·η2 = F·m2/m holds for a
/// massless node; with the 1 kg node the tether also accelerates the node:
/// T = F·(m2 + m_P2)/(m1 + m2 + m_P2) (1.1e-4 above F·m2/m). m1 is the mass
/// at the end of the run (0.5 kg of fuel burnt in 3000 s).
fn steady_tension(f: f64, m1: f64) -> f64 {
    f * (M2 + M_NODE) / (m1 + M2 + M_NODE)
}

/// The mean over the last 10% of 3000 s keeps a residual of the start-up
/// transient and of the orbit-rate coupling: measured 8e-6 (tether) and
/// 2.5e-5 (bridles) relative.
const STEADY_REL_TOL: f64 = 5e-5;
/// The paper prints 0.357 N and 6.06e-4 m: half a unit of the last digit.
const PAPER_STEADY_TENSION_TOL_N: f64 = 0.0005;
const PAPER_STEADY_ELONGATION_TOL_M: f64 = 0.005e-4;

#[test]
fn paper_reference_state_steady_tension_and_elongation() {
    let s = scenario("reference");
    let m = run(&s);
    let m1 = m.final_state.tug_mass_kg;
    let t_cf = steady_tension(0.5, m1);
    let k = 589.048_622_548_086_2; // EA/l̃ = 75e9·π·(0.5e-3)²/100
    println!(
        "steady tension {} (closed form {t_cf}), elongation {} (T/k = {})",
        m.steady_tension_n,
        m.steady_elongation_m,
        t_cf / k
    );
    assert!(rel(m.steady_tension_n, t_cf) < STEADY_REL_TOL);
    assert!(rel(m.steady_elongation_m, t_cf / k) < STEADY_REL_TOL);
    assert!((m.steady_tension_n - 0.357).abs() < PAPER_STEADY_TENSION_TOL_N);
    assert!((m.steady_elongation_m - 6.06e-4).abs() < PAPER_STEADY_ELONGATION_TOL_M);
}

/// Each steady bridle tension is T_b/(4·cos) with cos = √92/14, where the
/// bridles accelerate the target alone: 4·T_j·cos = m2·a, a = F/(m1+m2+m_P2).
#[test]
fn closed_form_steady_bridle_tension() {
    let s = scenario("reference");
    let (m, samples) = run_sampled(&s, 1.0);
    let tail: Vec<_> = samples.iter().filter(|o| o.t_s >= 2700.0).collect();
    let cos = 92f64.sqrt() / 14.0;
    let m1 = m.final_state.tug_mass_kg;
    let expected = 0.5 * M2 / (m1 + M2 + M_NODE) / (4.0 * cos);
    for j in 0..4 {
        let mean = tail.iter().map(|o| o.bridle_tension_n[j]).sum::<f64>() / tail.len() as f64;
        println!("bridle {j}: {mean} vs {expected}");
        assert!(rel(mean, expected) < STEADY_REL_TOL, "bridle {j}: {mean} vs {expected}");
    }
}

/// Fig. 3: tensions positive throughout after the start, peak below 0.7 N;
/// θ within about 0.01°, φ near zero; Euler angles and ψ1, ψ2 within 0.2°.
#[test]
fn paper_fig3_reference_state_stays_quiet() {
    let m = run(&scenario("reference"));
    assert!(m.risks.occurred().is_empty(), "{:?}", m.risks);
    assert!(m.tether_tension_max_n < 0.7, "{}", m.tether_tension_max_n);
    assert!(m.theta_max_deg.abs() < 0.01 && m.theta_min_deg.abs() < 0.01);
    assert!(m.phi_max_deg.abs() < 1e-6 && m.phi_min_deg.abs() < 1e-6);
    for a in m.tug_euler_max_abs_deg.iter().chain(m.target_euler_max_abs_deg.iter()) {
        assert!(*a < 0.2, "{a}");
    }
    assert!(m.psi1_max_deg < 0.2 && m.psi2_max_deg < 0.2);
}

/// Table 3 prints t_f with 2 decimals (±0.005 h); 0.01 h allows for the
/// rounding of both the paper's figure and its terminal step.
const TABLE3_TIME_TOL_H: f64 = 0.01;
/// The paper's m_p column is 0.11–0.23% above F·t_f/(Isp·g_e) evaluated at
/// its own t_f (14.04 vs 14.007 kg, 32.00 vs 31.95, 90.13 vs 90.04): eq. (13)
/// with constant F makes the fuel exactly F·t_f/(Isp·g_e), so the paper's
/// fuel column is inconsistent with its own time column by that much (its
/// 14.04 kg would need t_f = 22.64 h). The engine's fuel equals the closed
/// form to 1e-9; against the paper it is held to 0.3%.
const TABLE3_FUEL_VS_PAPER_REL: f64 = 3e-3;
const FUEL_CLOSED_FORM_REL: f64 = 1e-9;

fn table3(name: &str, f: f64, t_paper_h: f64, fuel_paper_kg: f64) {
    let m = run(&scenario(name));
    let t_h = m.final_state.t_s / 3600.0;
    let fuel_cf = f * m.final_state.t_s / ISP_GE;
    println!(
        "{name}: t_f = {t_h:.4} h (paper {t_paper_h}), fuel {} kg (closed form {fuel_cf}, paper {fuel_paper_kg})",
        m.final_state.fuel_used_kg
    );
    assert!(m.final_state.reached_graveyard);
    assert!((m.final_state.perigee_radius_m - 42_464.0e3).abs() < 1e-3);
    assert!((t_h - t_paper_h).abs() < TABLE3_TIME_TOL_H, "t_f {t_h} h vs {t_paper_h} h");
    assert!(rel(m.final_state.fuel_used_kg, fuel_cf) < FUEL_CLOSED_FORM_REL);
    assert!(rel(m.final_state.fuel_used_kg, fuel_paper_kg) < TABLE3_FUEL_VS_PAPER_REL);
    // Fig. 4(b): the swing angle stays below 0.1° over the whole reorbit.
    assert!(m.theta_max_deg.abs() < 0.1 && m.theta_min_deg.abs() < 0.1);
}

#[test]
fn paper_table3_thrust_0p5_reorbit_time_and_fuel() {
    table3("table3_0p5n", 0.5, 22.59, 14.04);
}

#[test]
fn paper_table3_thrust_2_reorbit_time_and_fuel() {
    table3("table3_2n", 2.0, 12.88, 32.00);
}

#[test]
fn paper_table3_thrust_10_reorbit_time_and_fuel() {
    table3("table3_10n", 10.0, 7.26, 90.13);
}

/// Case 1 (Fig. 5): tether tension below 2.2 N; all four bridles go slack
/// at some moment; the tug's pitch swings far beyond the attitude-loss
/// threshold (paper: up to 32°).
///
/// Differences found, and why:
/// - The engine's tether goes slack briefly at t ≈ 7.8 s (length 0.19 mm
///   below natural for ~1 s), where the paper reports positive tension
///   throughout. The spin of the target loads the bridles and tether in the
///   first seconds (tension 1.83 N at 4 s, 3 mm of stretch) and excites the
///   tug–target longitudinal mode (period 2π/√(k_s/μ) ≈ 8.6 s with
///   k_s = 384 N/m, the tether and the four bridles in series); its
///   amplitude exceeds the steady 0.6 mm stretch, so the tether unloads. This
///   follows from the stated model and parameters; the paper's plot is
///   either too coarse to show a 1 s dip or its unstated node model damps
///   the start differently. Asserted as found, not hidden.
/// - The tug's peak pitch depends strongly on the node mass, which the paper
///   does not give: 22.2° / 24.8° / 43.8° for 0.1 / 1 / 10 kg (the tug's
///   tether-pendulum mode, period ≈ 197 s, is near the target's pitch mode,
///   ≈ 139 s, so the energy transfer is sensitive). The paper's 32° lies in
///   that band, which is what is asserted.
#[test]
fn paper_case1_target_spin() {
    let s = scenario("case1_target_spin");
    let (m, samples) = run_sampled(&s, 0.05);
    println!("case 1: {m:#?}");
    assert!(m.tether_tension_max_n < 2.2, "{}", m.tether_tension_max_n);
    for j in 0..4 {
        let slack = samples.iter().any(|o| o.t_s > 0.0 && o.bridle_tension_n[j] == 0.0);
        assert!(slack, "bridle {j} never slack");
    }
    assert!(m.risks.get(Risk::AttitudeLoss).is_some());
    assert!(
        m.risks.get(Risk::Intertwist).is_none()
            && m.risks.get(Risk::Collision).is_none()
            && m.risks.get(Risk::Rupture).is_none()
    );
    let t_slack = m.tether_slack.first_episode_t_s.expect("the engine finds a brief tether slack, see above");
    assert!((7.0..9.0).contains(&t_slack), "{t_slack}");
    // Sub-millimetre: an operational episode, not the tether-slack risk
    // (slack_depth_m = 1 cm).
    assert!(m.tether_slack.depth_max_m < 1e-3, "{}", m.tether_slack.depth_max_m);
    assert!(m.risks.get(Risk::TetherSlack).is_none());
    let mut pitch = Vec::new();
    for node in [0.1, 10.0] {
        let mut s2 = s.clone();
        s2.params.node_mass_kg = node;
        pitch.push(run(&s2).tug_euler_max_abs_deg[0]);
    }
    let lo = pitch.iter().copied().fold(m.tug_euler_max_abs_deg[0], f64::min);
    let hi = pitch.iter().copied().fold(m.tug_euler_max_abs_deg[0], f64::max);
    println!("tug pitch max over node mass 0.1..10 kg: {lo}..{hi} deg (1 kg: {})", m.tug_euler_max_abs_deg[0]);
    assert!(lo < 32.0 && 32.0 < hi, "paper's 32 deg outside {lo}..{hi}");
}

/// Fig. 6: at 2 °/s target spin ψ1 exceeds 90° (intertwist); at 0.5 °/s it
/// stays far below. The engine's threshold (bisection, 3000 s runs) is at
/// 1.27 °/s: consistent with the paper, which reports 2 °/s as the first
/// plotted rate with intertwist.
#[test]
fn paper_fig6_intertwist_at_2_deg_s() {
    let mut s = scenario("case1_target_spin");
    s.deviation.target_rate_deg_s = [0.0, 0.0, 2.0];
    let m = run(&s);
    assert!(m.risks.get(Risk::Intertwist).is_some() && m.psi1_max_deg > 90.0, "{}", m.psi1_max_deg);
    let base = run(&scenario("case1_target_spin"));
    assert!(base.psi1_max_deg < 45.0);
}

/// Case 2 (Fig. 8): θ swings about 0 with amplitude 24.5° and period 3020 s;
/// tensions positive, below 0.8 N; ψ1, ψ2 below 2°.
///
/// Closed form for the amplitude: energy of the relative pendulum in the
/// thrust's apparent gravity g = F/m1 on the arm |d| = 112.59 m:
/// 1 − cos θ_m = v²/(2·g·|d|) → θ_m = 24.33°; its period with the
/// finite-amplitude factor 1 + θ_m²/16 is 2981 s × 1.0113 = 3015 s. The paper's
/// 24.5° and 3020 s agree with both.
const CASE2_AMPLITUDE_TOL_DEG: f64 = 0.3;
/// 1% of the period: the paper reads it off a plot.
const CASE2_PERIOD_REL_TOL: f64 = 0.01;

#[test]
fn paper_case2_transversal_velocity() {
    let s = scenario("case2_transversal");
    let (m, samples) = run_sampled(&s, 1.0);
    let amp = 0.5 * (m.theta_max_deg - m.theta_min_deg);
    let up = upward_crossings(&samples, |o| o.theta_rad);
    let down = upward_crossings(&samples, |o| -o.theta_rad);
    println!(
        "case 2: amplitude {amp}, up {up:?}, down {down:?}, T max {}, psi {} {}",
        m.tether_tension_max_n, m.psi1_max_deg, m.psi2_max_deg
    );
    assert!((amp - 24.5).abs() < CASE2_AMPLITUDE_TOL_DEG, "{amp}");
    assert!(m.theta_max_deg > 0.0 && m.theta_min_deg < 0.0 && (m.theta_max_deg + m.theta_min_deg).abs() < 0.1);
    assert!(down.len() >= 2, "{down:?}");
    let period = down[1] - down[0];
    assert!(rel(period, 3020.0) < CASE2_PERIOD_REL_TOL, "{period}");
    assert!(m.tether_tension_max_n < 0.8);
    assert!(m.risks.get(Risk::TetherSlack).is_none() && m.risks.get(Risk::BridleSlack).is_none());
    assert!(
        m.risks.get(Risk::Collision).is_none()
            && m.risks.get(Risk::Rupture).is_none()
            && m.risks.get(Risk::Spin).is_none()
    );
    assert!(m.psi1_max_deg < 2.0 && m.psi2_max_deg < 2.0);
}

/// Small-angle pendulum closed form: T = 2π√(m1·|d|/F) for a small
/// transversal kick (0.005 m/s, amplitude 1.2°). The closed form leaves out
/// the tidal term 3n² against F/(m1|d|) (+0.18% on the period), the bodies'
/// own inertia (+0.013%) and the finite amplitude (+0.003%): 0.3%.
const PENDULUM_REL_TOL: f64 = 3e-3;

#[test]
fn closed_form_small_angle_pendulum_period() {
    let mut s = scenario("case2_transversal");
    s.deviation.rel_velocity_m_s = [0.005, 0.0, 0.0];
    s.duration_s = Some(6500.0);
    let (_, samples) = run_sampled(&s, 1.0);
    let down = upward_crossings(&samples, |o| -o.theta_rad);
    let period = down[1] - down[0];
    let m1 = samples.iter().find(|o| o.t_s >= down[0]).unwrap().tug_mass_kg;
    let d = 103.0 + 92f64.sqrt();
    let cf = std::f64::consts::TAU * (m1 * d / 0.5).sqrt();
    println!("pendulum period {period} s vs closed form {cf} s");
    assert!(rel(period, cf) < PENDULUM_REL_TOL, "{period} vs {cf}");
}

/// Fig. 9: at 0.6 m/s transversal velocity the system spins. The closed form
/// for going over the top is v ≥ 2√(g·|d|) = 0.475 m/s; the engine's
/// threshold is 0.463 m/s (bisection, 4000 s runs).
#[test]
fn paper_fig9_spin_at_0p6_m_s() {
    let mut s = scenario("case2_transversal");
    s.deviation.rel_velocity_m_s = [0.6, 0.0, 0.0];
    s.duration_s = Some(4000.0);
    assert!(run(&s).risks.get(Risk::Spin).is_some());
    s.deviation.rel_velocity_m_s = [0.4, 0.0, 0.0];
    assert!(run(&s).risks.get(Risk::Spin).is_none());
}

/// Case 3 (Fig. 11) closed form of the first impact: with the tether and the
/// four bridles in series, k/c is the same for both (5.66 1/s), so a
/// massless node makes one Kelvin–Voigt element k_s = 384.34 N/m,
/// c_s = 67.86 N s/m on the reduced mass μ = 714.29 kg, driven by μ·F/m1 and
/// starting at 0.1 m/s: peak 49.196 N, force back to zero at 4.197 s
/// (integrated at 1e-5 s). Everything is along ŷ, so the 1-D model is the
/// whole first impact. The 1 kg node adds <0.1%.
///
/// The paper's 4.2 s impact duration agrees. Its peak of 47.5 N does not:
/// it is 3.5% below the closed form of its own parameters, and no node mass
/// changes that (0.1 / 1 / 10 kg give 49.235 / 49.233 / 49.210 N). A peak of
/// 47.5 N with a 4.2 s impact needs ~1.5× the series damping; the paper's
/// figure is taken as wrong in this one number.
const CASE3_PEAK_CLOSED_FORM_N: f64 = 49.196;
const CASE3_IMPACT_CLOSED_FORM_S: f64 = 4.197;
const CASE3_PEAK_REL_TOL: f64 = 2e-3;
/// Sampled at 1 ms.
const CASE3_IMPACT_TOL_S: f64 = 0.01;

#[test]
fn paper_case3_longitudinal_impact() {
    let s = scenario("case3_longitudinal");
    let mut short = s.clone();
    short.duration_s = Some(20.0);
    let (_, samples) = run_sampled(&short, 1e-3);
    let end = samples.iter().find(|o| o.t_s > 0.5 && o.tether_tension_n == 0.0).expect("impact ends").t_s;
    let m = run(&s);
    println!("case 3: peak {} N, impact {end} s, tug pitch {}", m.tether_tension_max_n, m.tug_euler_max_abs_deg[0]);
    assert!(rel(m.tether_tension_max_n, CASE3_PEAK_CLOSED_FORM_N) < CASE3_PEAK_REL_TOL);
    assert!((end - CASE3_IMPACT_CLOSED_FORM_S).abs() < CASE3_IMPACT_TOL_S, "{end}");
    assert!((end - 4.2).abs() < 0.05, "paper's 4.2 s");
    // Rebound (tension zero) and repeated impacts: the tether goes slack,
    // deep and long enough to be the tether-slack risk.
    println!("case 3 tether slack: {:?}", m.tether_slack);
    assert!(m.risks.get(Risk::TetherSlack).is_some());
    assert!(m.solver.mode_switches > 10, "{}", m.solver.mode_switches);
    // The tug's pitch swings beyond the 20° threshold (paper: up to 23°).
    assert!(m.risks.get(Risk::AttitudeLoss).is_some());
}

/// Repeated impacts settle (Fig. 11(b)): the last slack episode of the
/// tether ends within the first 500 s of 2000 (engine: 292 s) and over the
/// last 10% the centroid distance stays within 0.5 m of the taut 112.59 m
/// (engine: 112.33..112.60 m; the tug's pitch still swings, so the tension
/// oscillates between 0.26 and 5.1 N about its 1.43 N steady value).
#[test]
fn paper_fig11_impacts_settle() {
    let (m, samples) = run_sampled(&scenario("case3_longitudinal"), 0.1);
    let last_slack =
        samples.iter().filter(|o| o.t_s > 0.0 && o.tether_tension_n == 0.0).map(|o| o.t_s).fold(0.0, f64::max);
    println!("case 3 last slack at {last_slack} s, steady {}", m.steady_tension_n);
    assert!(last_slack > 4.0 && last_slack < 500.0, "{last_slack}");
    let d0 = 103.0 + 92f64.sqrt();
    for o in samples.iter().filter(|o| o.t_s >= 1800.0) {
        assert!((o.distance_m - d0).abs() < 0.5, "t = {}: {}", o.t_s, o.distance_m);
    }
}

/// Case A (Fig. 12): 5.5 m/s longitudinal at 2 N reaches the rupture load
/// 2607.5 N during the first impact. Engine threshold: 5.28 m/s.
#[test]
fn paper_case_a_rupture() {
    let m = run(&scenario("caseA_rupture"));
    let t = m.risks.get(Risk::Rupture).expect("rupture");
    assert!(t < 4.3, "{t}");
    assert!(m.tether_tension_max_n >= 2607.5);
}

/// Case B (Fig. 12): 0.81 m/s longitudinal at 2 N brings the bodies within
/// D_safe = 20 m after the rebound. Engine threshold: 0.742 m/s.
#[test]
fn paper_case_b_collision() {
    let m = run(&scenario("caseB_collision"));
    assert!(m.risks.get(Risk::Collision).is_some());
    assert!(m.distance_min_m < 20.0);
    assert!(m.risks.get(Risk::Rupture).is_none());
    let mut s: Scenario = scenario("caseB_collision");
    s.deviation.rel_velocity_m_s = [0.0, -0.5, 0.0];
    assert!(run(&s).risks.get(Risk::Collision).is_none());
}

/// Fig. 13: more thrust, smaller rebound: the minimum distance after the
/// first impact grows with F (Case 3 at 0.5, 2 and 10 N).
#[test]
fn paper_fig13_more_thrust_smaller_rebound() {
    let mut dmin = Vec::new();
    for f in [0.5, 2.0, 10.0] {
        let mut s = scenario("case3_longitudinal");
        s.thrust_n = f;
        s.duration_s = Some(600.0);
        dmin.push(run(&s).distance_min_m);
    }
    println!("min distance at 0.5/2/10 N: {dmin:?}");
    assert!(dmin[0] < dmin[1] && dmin[1] < dmin[2], "{dmin:?}");
}
