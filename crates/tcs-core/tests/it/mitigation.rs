//! The mitigations against closed forms: the attitude controller's
//! single-axis response and its torque-limited phase, the residual
//! longitudinal oscillation that input-shaped and ramped thrust leave on the
//! reference tow, and the reference state unchanged with everything off.

use std::f64::consts::PI;

use tcs_core::control::{
    longitudinal_mode, ramp_residual_vibration, residual_vibration, shaper_impulses, AttitudeControl, AttitudeMode,
    Mode, RampShape, Shaper, ThrustProfile,
};
use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{Observables, Recorder, Scenario};

fn run(s: &Scenario, dt: f64) -> Vec<Observables> {
    let mut rec = Recorder::default();
    simulate(s, &RunOptions { sample_every_s: Some(dt), ..Default::default() }, &mut rec).expect("run");
    rec.samples
}

/// A tug that is free in rotation: no thrust, no gravity-gradient torque,
/// a tether of 1e-6 N/m (its force on a 1 m arm is below 1e-8 N·m).
fn free_tug(alpha0_deg: f64, control: AttitudeControl, duration_s: f64) -> Scenario {
    let mut s = Scenario { thrust_n: 0.0, duration_s: Some(duration_s), ..Default::default() };
    s.params.gravity_gradient_torque = false;
    s.params.tether_stiffness_n_m = Some(1e-6);
    s.params.tether_damping_n_s_m = 0.0;
    s.deviation.tug_euler_deg = [alpha0_deg, 0.0, 0.0];
    s.control.attitude = Some(control);
    s
}

/// Single axis (the tug's z, the first 3-1-2 angle α relative to H), small
/// error, no limit reached: α(t) = α0 e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t)
/// (a second-order system released from rest, e.g. Ogata, *Modern Control
/// Engineering*, §5-3), overshoot past zero e^{−ζπ/√(1−ζ²)} at t = π/ω_d.
/// The controller uses e = 2 sin(α/2), 1.3e-5 relative from α at 1°.
#[test]
fn attitude_pd_single_axis_response_is_second_order() {
    for mode in [AttitudeMode::HoldOrbital, AttitudeMode::PointTether] {
        let (w, z) = (0.2, 0.5);
        let c = AttitudeControl { mode, natural_frequency_rad_s: w, damping_ratio: z, max_torque_n_m: [100.0; 3] };
        let a0 = 1.0_f64.to_radians();
        let samples = run(&free_tug(1.0, c, 60.0), 0.1);
        let wd = w * (1.0 - z * z).sqrt();
        let closed = |t: f64| a0 * (-z * w * t).exp() * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin());
        let mut worst = 0.0_f64;
        for o in &samples {
            worst = worst.max((o.tug_euler_rad[0] - closed(o.t_s)).abs());
        }
        eprintln!("{mode:?}: worst |α − closed form| = {:.3e} rad ({:.2e} of α0)", worst, worst / a0);
        // Point mode: the tether direction seen from the tug turns with its
        // attachment point (1 m arm on a ~100 m tether): e differs from α
        // by that parallax, 1% of α (measured 1.27e-2).
        let tol = if mode == AttitudeMode::HoldOrbital { 1e-4 } else { 2e-2 };
        assert!(worst < tol * a0, "{mode:?}: {worst:e}");
        if mode == AttitudeMode::HoldOrbital {
            let undershoot = samples.iter().map(|o| o.tug_euler_rad[0]).fold(f64::INFINITY, f64::min);
            let expected = -a0 * (-z * PI / (1.0 - z * z).sqrt()).exp();
            assert!((undershoot - expected).abs() < 2e-3 * a0, "overshoot {undershoot:e} vs {expected:e}");
        }
    }
}

/// With the torque limit holding, the tug turns at the limit's constant
/// acceleration a = τmax/I_z: α = α0 − ½ a t², until the PD command falls
/// back inside the limit, at the t_s solving
/// ωn²·2 sin(α(t)/2) − 2ζωn·a·t = a. Then the response leaves the parabola.
#[test]
fn torque_limited_slew_follows_the_constant_acceleration_arc() {
    let (w, z, tmax) = (0.2, 0.7, 0.05);
    let c = AttitudeControl {
        mode: AttitudeMode::HoldOrbital,
        natural_frequency_rad_s: w,
        damping_ratio: z,
        max_torque_n_m: [tmax; 3],
    };
    let s = free_tug(30.0, c, 300.0);
    let a = tmax / s.params.tug_inertia_kg_m2[2];
    let a0 = 30.0_f64.to_radians();
    let arc = |t: f64| a0 - 0.5 * a * t * t;
    let g = |t: f64| w * w * 2.0 * (arc(t) / 2.0).sin() - 2.0 * z * w * a * t - a;
    let (mut lo, mut hi) = (0.0, 200.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if g(m) > 0.0 {
            lo = m;
        } else {
            hi = m;
        }
    }
    let ts = lo;
    eprintln!(
        "torque-limited: a = {a:.4e} rad/s², desaturation at t_s = {ts:.3} s, α(t_s) = {:.3}°",
        arc(ts).to_degrees()
    );
    assert!(ts > 10.0 && arc(ts) > 0.0, "the limit must hold for a while: t_s = {ts}");
    let samples = run(&s, 0.5);
    let mut worst = 0.0_f64;
    for o in samples.iter().filter(|o| o.t_s <= ts) {
        worst = worst.max((o.tug_euler_rad[0] - arc(o.t_s)).abs());
    }
    eprintln!("worst |α − arc| before t_s: {worst:.3e} rad");
    assert!(worst < 1e-6, "{worst:e}");
    // Past t_s the controller brakes: α stays above the parabola.
    let later = samples.iter().find(|o| o.t_s >= ts + 20.0).unwrap();
    assert!(later.tug_euler_rad[0] - arc(later.t_s) > 1e-3, "{:?}", later.tug_euler_rad);
    // (The limit then holds again while braking: a rate of a·t_s = 0.011
    // rad/s needs v²/2a = 0.44 rad to stop at a, more than the 0.08 rad
    // left, so the slew overshoots; a torque-limited PD settles slowly.)
}

/// The fitted amplitude of T(t) − T_ss ≈ e^{−ζωt}(a cos ω_d t + b sin ω_d t)
/// on [t0, t1] (linear least squares with the mode's ω, ζ), times e^{ζωt}:
/// the oscillation's amplitude referred to t = 0.
fn residual_amplitude(samples: &[Observables], mode: Mode, t_ss: f64, t0: f64, t1: f64) -> f64 {
    let (zw, wd) = (mode.zeta * mode.omega_rad_s, mode.damped_rad_s());
    let (mut scc, mut scs, mut sss, mut syc, mut sys) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for o in samples.iter().filter(|o| o.t_s >= t0 && o.t_s <= t1) {
        let e = (-zw * o.t_s).exp();
        let (c, s) = (e * (wd * o.t_s).cos(), e * (wd * o.t_s).sin());
        let y = o.tether_tension_n - t_ss;
        scc += c * c;
        scs += c * s;
        sss += s * s;
        syc += y * c;
        sys += y * s;
    }
    let det = scc * sss - scs * scs;
    let a = (syc * sss - sys * scs) / det;
    let b = (sys * scc - syc * scs) / det;
    (a * a + b * b).sqrt()
}

/// Shaped and ramped thrust on the reference tow (F = 0.5 N from rest at
/// natural length). The tension's residual oscillation after the last
/// impulse, referred to t = 0, is T_ss·R/√(1 − ζ²) with
/// R = |Σ A_i e^{(ζω + iω_d)t_i}| (= V·e^{ζω t_N}, V Singer & Seering's
/// residual vibration) for the tow's own mode (ω, ζ) from
/// [`longitudinal_mode`], T_ss = F·m2/m: ZV designed on that mode leaves
/// R = 0; designed 20% off it leaves the curve's value; a linear ramp over
/// T leaves R = |e^{λT} − 1|/(|λ|T), λ = ζω + iω_d.
#[test]
fn shaped_and_ramped_thrust_leave_the_predicted_residual_oscillation() {
    let base = Scenario { duration_s: Some(80.0), ..Default::default() };
    let mode = longitudinal_mode(&base.params);
    let t_ss = base.thrust_n * base.params.target_mass_kg / (base.params.tug_mass_kg + base.params.target_mass_kg);
    let unit = t_ss / (1.0 - mode.zeta * mode.zeta).sqrt();
    eprintln!(
        "longitudinal mode: ω = {:.4} rad/s (period {:.3} s), ζ = {:.4}",
        mode.omega_rad_s,
        2.0 * PI / mode.omega_rad_s,
        mode.zeta
    );
    let f_own = mode.omega_rad_s / (2.0 * PI);
    let mut cases: Vec<(String, ThrustProfile, f64, f64)> = Vec::new();
    for (shaper, r) in [(Shaper::Zv, 1.0), (Shaper::Zv, 0.8), (Shaper::Zv, 1.2), (Shaper::Zvd, 1.2)] {
        let design = Mode { omega_rad_s: mode.omega_rad_s * r, zeta: mode.zeta };
        let imp = shaper_impulses(shaper, design);
        let t_n = imp.last().unwrap().1;
        let expect = residual_vibration(&imp, mode) * (mode.zeta * mode.omega_rad_s * t_n).exp();
        let profile = ThrustProfile::Shaped { shaper, frequency_hz: Some(f_own * r), damping_ratio: Some(mode.zeta) };
        cases.push((format!("{shaper:?} at {r}×ω"), profile, t_n, expect));
    }
    for ramp in [5.0, 8.0] {
        let expect = ramp_residual_vibration(ramp, mode) * (mode.zeta * mode.omega_rad_s * ramp).exp();
        cases.push((
            format!("ramp {ramp} s"),
            ThrustProfile::Ramp { ramp_s: ramp, shape: RampShape::Linear },
            ramp,
            expect,
        ));
    }
    for (name, profile, t_n, expect) in cases {
        let mut s = base.clone();
        s.control.thrust_profile = profile;
        let samples = run(&s, 0.02);
        let period = 2.0 * PI / mode.damped_rad_s();
        let got = residual_amplitude(&samples, mode, t_ss, t_n + 0.5 * period, t_n + 3.5 * period) / unit;
        eprintln!("{name}: residual R = {got:.4} (closed form {expect:.4})");
        assert!((got - expect).abs() < 0.02 + 0.03 * expect, "{name}: {got} vs {expect}");
    }
}

/// The hold law's frame H turns with the orbit (n ≈ 7.3e-5 rad/s), and so
/// does the orbital thrust direction ŷ_H. The Rosenbrock methods' structured
/// Jacobian has no r and v columns; without the orbit drift in their ∂f/∂t
/// term (`Model::add_orbit_drift`) the stages miss ω̇1's drift ωn²·n and
/// d̈'s F·n/m1: Table 3's reorbit at 0.5 N takes, at the default 1e-8,
/// 16 223 steps (at 5e-9: 22 554, ḋ setting the step) and 74 972 with the
/// hold law (at 5e-9: 103 839, ω1 setting it), several times as many for
/// a controller that, on the reference state, has nothing to correct.
/// With the drift: 11 470 and 11 470 (at 5e-9: 13 216 and 13 168). The
/// bounds: the uncontrolled run within 13 000 steps (4/5 of its count
/// without the drift), the hold within 5% of it. Step counts do not depend
/// on the load of the machine (only a different libm could move them).
#[test]
fn the_attitude_hold_costs_no_steps_on_the_reference_reorbit() {
    let plain = Scenario { thrust_n: 0.5, end: tcs_core::End::Graveyard, ..Default::default() };
    let mut held = plain.clone();
    held.control.attitude = Some(AttitudeControl {
        mode: AttitudeMode::HoldOrbital,
        natural_frequency_rad_s: 0.1,
        damping_ratio: 0.7,
        max_torque_n_m: [2.0; 3],
    });
    let steps = |s: &Scenario| {
        let m = simulate(s, &RunOptions::default(), &mut tcs_core::NoObserver).expect("run");
        assert!(m.final_state.reached_graveyard);
        m.solver.steps
    };
    let (a, b) = (steps(&plain), steps(&held));
    eprintln!("Table 3 reorbit at 0.5 N: {a} steps without a controller, {b} with the hold law");
    assert!(a <= 13_000, "uncontrolled reorbit: {a} steps");
    assert!((b as f64) <= 1.05 * a as f64, "hold law: {b} steps against {a}");
}

/// With a strong length-rate feedback (200 N·s/m, thrust between 0 and
/// 3 N) the fuel used agrees with a DOPRI5 run at rtol 1e-11 to the
/// accuracy contract's 1e-4 relative (8.4e-6 kg of 0.0835 kg): the mass
/// row of the Jacobian carries the feedback (∂ṁ1/∂l̇). Without it the
/// default run was 2.1e-5 kg off (2.2 times that tolerance; the
/// independent comparison's case), with it 1.9e-7 kg.
#[test]
fn fuel_with_thrust_feedback_matches_a_tight_run() {
    let mut s = Scenario { thrust_n: 2.0, duration_s: Some(300.0), ..Default::default() };
    s.deviation.rel_velocity_m_s = [0.05, -0.3, 0.0];
    s.control.thrust_feedback =
        Some(tcs_core::control::ThrustFeedback { damping_n_s_m: 200.0, min_n: 0.0, max_n: 3.0 });
    let mut tight = s.clone();
    tight.tolerance.method = tcs_core::params::Method::Dopri5;
    tight.tolerance.rtol = 1e-11;
    tight.tolerance.atol = 1e-11;
    let fuel = |s: &Scenario| {
        simulate(s, &RunOptions::default(), &mut tcs_core::NoObserver).expect("run").final_state.fuel_used_kg
    };
    let (f, ft) = (fuel(&s), fuel(&tight));
    assert!((f - ft).abs() < 1e-4 * ft, "fuel {f} vs tight {ft}: {:.2e} kg", (f - ft).abs());
}
