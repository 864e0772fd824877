//! Invariants of the model: conservation laws with every dissipative or
//! external effect switched off, free flight with slack cables, and the
//! quaternion norm. The conservation laws are checked with DOPRI5 at rtol
//! 1e-11 (explicit, held to small steps by the node): they test the model.
//! The default RODAS5P is L-stable and its Jacobian leaves out the
//! gravity gradient (μ/r³ ≈ 5e-9 1/s²), so it neither conserves the energy
//! of an undamped stiff cable nor the orbit's angular momentum to 1e-11
//! relative; with the paper's damping that is not its job.

use nalgebra::Vector3;
use tcs_core::model::{idx, State};
use tcs_core::sim::{simulate, Observer, RunOptions};
use tcs_core::{Model, Observables, Scenario};

#[derive(Default)]
struct States {
    obs: Vec<Observables>,
    states: Vec<(f64, State)>,
}
impl Observer for States {
    fn sample(&mut self, o: &Observables) {
        self.obs.push(*o);
    }
    fn sample_state(&mut self, t: f64, y: &State) {
        self.states.push((t, *y));
    }
}

fn run(s: &Scenario, dt: f64) -> States {
    let mut rec = States::default();
    simulate(s, &RunOptions { sample_every_s: Some(dt), ..Default::default() }, &mut rec).expect("run");
    rec
}

/// No thrust, no damping, no J2, no gravity-gradient torque, an initially
/// stretched tether, relative velocity and spinning bodies.
fn conservative() -> Scenario {
    let mut s = Scenario { thrust_n: 0.0, duration_s: Some(1000.0), ..Default::default() };
    s.params.tether_damping_n_s_m = 0.0;
    s.params.bridle_damping_n_s_m = 0.0;
    s.params.j2 = 0.0;
    s.params.gravity_gradient_torque = false;
    s.deviation.tether_elongation_m = 0.01;
    s.deviation.rel_velocity_m_s = [0.02, -0.03, 0.01];
    s.deviation.target_rate_deg_s = [0.1, 0.2, 0.5];
    s.deviation.tug_rate_deg_s = [0.3, -0.2, 0.1];
    s.tolerance.method = tcs_core::params::Method::Dopri5;
    s.tolerance.rtol = 1e-11;
    s.tolerance.atol = 1e-11;
    s
}

/// Energy drift over 1000 s, stated against the internal energy (spring,
/// relative and rotational kinetic energy, ~0.6 J here). The absolute orbital
/// energy is −1.65e10 J: evaluating it in double costs ~2e-6 J, and without
/// compensated summation the position rounding walk alone drifted 8e-4 J;
/// the bound is 1e-4 J (< 2e-4 of the internal energy, 6e-15 of |E|).
const ENERGY_DRIFT_J: f64 = 1e-4;

#[test]
fn energy_conserved_without_thrust_damping_j2() {
    let s = conservative();
    let m = Model::new(&s);
    let rec = run(&s, 10.0);
    let e0 = m.energy(&rec.states[0].1);
    let mut worst: f64 = 0.0;
    for (_, y) in &rec.states {
        worst = worst.max((m.energy(y) - e0).abs());
    }
    // The motion must really exchange energy between the forms.
    let t_max = rec.obs.iter().map(|o| o.tether_tension_n).fold(0.0, f64::max);
    assert!(t_max > 1.0, "tether must be loaded, max {t_max} N");
    println!("energy drift over 1000 s: {worst:.3e} J (E0 = {e0:.6e} J)");
    assert!(worst < ENERGY_DRIFT_J, "energy drift {worst:.3e} J");
}

/// Angular momentum about the Earth's centre. Its orbital part is 4.5e14
/// kg m²/s, so double rounding of the absolute orbit (7.5e-9 m per ulp of
/// position, kept from random-walking by compensated summation) alone is
/// ~0.1 kg m²/s: the bound is 5 kg m²/s (1e-14 relative), while the target's
/// spin angular momentum changes by ~15 kg m²/s in this run, which the
/// check must see.
const ANGULAR_MOMENTUM_DRIFT: f64 = 5.0;

#[test]
fn angular_momentum_conserved_without_thrust_damping_j2() {
    let s = conservative();
    let m = Model::new(&s);
    let rec = run(&s, 10.0);
    let h0 = m.angular_momentum(&rec.states[0].1);
    let mut worst: f64 = 0.0;
    for (_, y) in &rec.states {
        worst = worst.max((m.angular_momentum(y) - h0).norm());
    }
    let spin = |y: &State| {
        Vector3::new(y[idx::W2], y[idx::W2 + 1], y[idx::W2 + 2]).component_mul(&Vector3::new(2500.0, 3000.0, 2000.0))
    };
    let spin_change = (spin(&rec.states.last().unwrap().1) - spin(&rec.states[0].1)).norm();
    println!("angular momentum drift: {worst:.3e} of |H| = {:.3e}; target spin change {spin_change:.3}", h0.norm());
    assert!(spin_change > 1.0, "spins must exchange momentum with the orbit: {spin_change}");
    assert!(worst < ANGULAR_MOMENTUM_DRIFT, "drift {worst:.3e}");
}

/// Free flight: thrust off, tether 1 m short of natural length and the
/// bodies closing at 1 cm/s. The tether never pulls, so d(t) must follow
/// the two-body relative motion of two free Kepler orbits, integrated here
/// independently, to 1e-6 m over 300 s. The bridles stay at natural length
/// and only hold the 1 kg node against the tidal acceleration
/// (≤ m_P2·3n²·11.6 m ≈ 2e-7 N): bounded at 1e-6 N, which moves the
/// 2500 kg target by < 1e-8 m in 300 s.
#[test]
fn slack_cables_mean_free_flight() {
    let mut s = Scenario { thrust_n: 0.0, duration_s: Some(300.0), ..Default::default() };
    s.params.j2 = 0.0;
    s.deviation.tether_elongation_m = -1.0;
    s.deviation.rel_velocity_m_s = [0.0, 0.01, 0.0];
    s.tolerance.rtol = 1e-12;
    s.tolerance.atol = 1e-12;
    let m = Model::new(&s);
    let rec = run(&s, 10.0);
    for o in &rec.obs {
        assert_eq!(o.tether_tension_n, 0.0, "t = {}", o.t_s);
        assert!(o.bridle_tension_n.iter().all(|&b| b < 1e-6), "t = {}: {:?}", o.t_s, o.bridle_tension_n);
    }
    // Independent: propagate r1, r2 as separate Kepler orbits (RK4, 0.05 s).
    let y0 = rec.states[0].1;
    let kin = m.kinematics(0.0, &y0, None);
    let mu = s.params.mu_m3_s2;
    let v = Vector3::new(y0[idx::V], y0[idx::V + 1], y0[idx::V + 2]);
    let dd = Vector3::new(y0[idx::DD], y0[idx::DD + 1], y0[idx::DD + 2]);
    let mut b1 = (kin.r1, v - kin.eta2 * dd);
    let mut b2 = (kin.r2, v + kin.eta1 * dd);
    let acc = |r: &Vector3<f64>| -mu * r / r.norm().powi(3);
    let rk4 = |b: &mut (Vector3<f64>, Vector3<f64>), h: f64| {
        let (r, v) = *b;
        let (k1r, k1v) = (v, acc(&r));
        let (k2r, k2v) = (v + 0.5 * h * k1v, acc(&(r + 0.5 * h * k1r)));
        let (k3r, k3v) = (v + 0.5 * h * k2v, acc(&(r + 0.5 * h * k2r)));
        let (k4r, k4v) = (v + h * k3v, acc(&(r + h * k3r)));
        b.0 = r + h / 6.0 * (k1r + 2.0 * k2r + 2.0 * k3r + k4r);
        b.1 = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    };
    let h = 0.05;
    let mut t = 0.0;
    let mut worst: f64 = 0.0;
    for (ts, y) in &rec.states[1..] {
        while t < ts - 1e-9 {
            rk4(&mut b1, h);
            rk4(&mut b2, h);
            t += h;
        }
        let d_free = b2.0 - b1.0;
        let d = Vector3::new(y[idx::D], y[idx::D + 1], y[idx::D + 2]);
        worst = worst.max((d - d_free).norm());
    }
    println!("free-flight |d − d_free| max: {worst:.3e} m");
    assert!(worst < 1e-6, "{worst}");
}

/// The quaternions are integrated without projection: their norm must stay
/// 1 to 1e-10 over a 3000 s tumbling run (Case 1 with a tug spin too) with
/// DOPRI5 at rtol 1e-9 (measured 5e-15), to 20·rtol with the default
/// method and tolerance (measured 2.85e-7 at 2e-8, 6.7e-8 at 5e-9,
/// 1.05e-8 at the earlier default 3e-9: its steps are ~30× longer; the rotation
/// matrix normalises q, so the norm's drift does not reach the physics,
/// and the accuracy contract on the metrics is what sets the tolerance).
#[test]
fn quaternion_norm_preserved() {
    let mut s = Scenario { duration_s: Some(3000.0), ..Default::default() };
    s.deviation.target_rate_deg_s = [0.3, -0.2, 0.5];
    s.deviation.tug_rate_deg_s = [1.0, 0.5, -0.7];
    let mut d = s.clone();
    d.tolerance.method = tcs_core::params::Method::Dopri5;
    d.tolerance.rtol = 1e-9;
    d.tolerance.atol = 1e-9;
    // The default's bound follows its tolerance: the norm error is local
    // error accumulated over the run, 2e-7 at rtol 1e-8 became 4e-7 when
    // the default went to 2e-8 (measured 2.85e-7).
    let default_bound = 20.0 * s.tolerance.rtol;
    for (s, bound) in [(d, 1e-10), (s, default_bound)] {
        let rec = run(&s, 50.0);
        let mut worst: f64 = 0.0;
        for (_, y) in &rec.states {
            for q in [idx::Q1, idx::Q2] {
                let n = (y[q] * y[q] + y[q + 1] * y[q + 1] + y[q + 2] * y[q + 2] + y[q + 3] * y[q + 3]).sqrt();
                worst = worst.max((n - 1.0).abs());
            }
        }
        println!("{:?}: quaternion norm error max: {worst:.3e}", s.tolerance.method);
        assert!(worst < bound, "{worst}");
    }
}

/// The tracked attitude maximum is the largest angle reached, also through
/// the ±180° cut: a tug spinning at 10 °/s about its z axis for 300 s
/// turns through 180° 8 times, inside steps, and its α is reported in
/// (−180°, 180°]. No 1-ms sample of the series may exceed the tracked
/// maximum, which is 180° itself (a step whose ends straddle the cut
/// reached it; before the wrapped channels this case gave 179.54° where
/// the series reaches 179.9998°, from the independent comparison).
#[test]
fn attitude_maxima_reach_180_degrees_through_the_cut() {
    let mut s = Scenario { duration_s: Some(300.0), ..Default::default() };
    s.deviation.tug_rate_deg_s = [0.0, 0.0, 10.0];
    let mut rec = States::default();
    let m = simulate(&s, &RunOptions { sample_every_s: Some(1e-3), ..Default::default() }, &mut rec).expect("run");
    let series = rec.obs.iter().map(|o| o.tug_euler_rad[0].to_degrees().abs()).fold(0.0, f64::max);
    let tracked = m.tug_euler_max_abs_deg[0];
    assert!(series > 179.99, "the series reaches {series}");
    assert!(tracked >= series - 1e-9, "tracked {tracked} below the series' {series}");
    assert_eq!(tracked, 180.0);
}
