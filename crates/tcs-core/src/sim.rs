//! The simulation driver: steps the model, keeps every step on one side of
//! each cable switch, locates events on the dense output and keeps the
//! running extremes.
//!
//! Per accepted step [t, t1] (the cable modes frozen, so the right-hand side
//! is smooth on it):
//! 1. **Cable switches.** For each cable the switching function
//!    `h = min(k·Δl, k·Δl + c·l̇)` (eqs. (15)–(16): length at natural, and
//!    spring + damper = 0) must keep the sign of its mode. Where it does not
//!    at t1, its root is located on the dense output (Brent), the step is cut
//!    there and the integration restarts with the new modes: no step
//!    straddles a switch.
//! 2. **Terminal event.** The graveyard condition a(1 − e) ≥ a0 + ΔH, located
//!    the same way.
//! 3. **Risks.** Each threshold of CONVENTIONS.md is an event function on the
//!    observables; its first crossing is located by root finding on the
//!    dense output.
//! 4. **Extremes.** Peak tensions, minimum distance, max ψ1, ψ2, Euler angles
//!    and swing angles: a sampled local maximum is refined by golden-section
//!    search on the dense output of the two steps around it.
//! 5. **Steady means.** ∫T dt and ∫Δl dt over the last 10% of the run, by
//!    three-point Gauss–Legendre on each step's dense output.
//!
//! The node's states are weighted `tolerance.node_error_weight` in the
//! error norm while all five cables are taut, 1 otherwise (set at each mode
//! switch).
//!
//! Output goes through [`Observer`], with a no-op default, so that a Monte
//! Carlo run stores no trace.

use crate::error::{InputError, NumericalFailure};
use crate::frames::wrap_pi;
use crate::integrator::{
    brent_root, golden_max, Controller, DenseOutput, Dopri5, Rhs, RosW, Stepper, RODAS5P, ROS34PW2,
};
use crate::metrics::{Final, Metrics, Risks, SolverStats};
use crate::model::{Model, Modes, Observables, State, CABLES};
use crate::params::Method;
use crate::scenario::{End, Scenario};

/// Receives samples of a run. Every method has a no-op default.
pub trait Observer {
    /// A sample at a requested output time; `theta_rad` is unwrapped.
    fn sample(&mut self, _obs: &Observables) {}
    /// The raw state at the same sample times (for invariant checks).
    fn sample_state(&mut self, _t: f64, _y: &State) {}
}

/// An observer that keeps nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

/// An observer that keeps every sample.
#[derive(Default)]
pub struct Recorder {
    pub samples: Vec<Observables>,
}
impl Observer for Recorder {
    fn sample(&mut self, obs: &Observables) {
        self.samples.push(*obs);
    }
}

/// Options of one run that are not part of the physics.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Emit a sample every this many seconds (and at the start and end).
    pub sample_every_s: Option<f64>,
    /// Stop the run at the first risk (campaigns that only classify).
    pub stop_at_first_risk: bool,
}

/// Why a run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Numerical(#[from] NumericalFailure),
}

const NCH: usize = 19;
const CH_T: usize = 0;
const CH_TMIN: usize = 1;
const CH_BRIDLE: usize = 2;
const CH_DMIN: usize = 6;
const CH_PSI1: usize = 7;
const CH_PSI2: usize = 8;
const CH_TUG: usize = 9;
const CH_TGT: usize = 12;
const CH_THMAX: usize = 15;
const CH_THMIN: usize = 16;
const CH_PHMAX: usize = 17;
const CH_PHMIN: usize = 18;

/// Channel values to maximise (minima are negated).
fn channels(o: &Observables) -> [f64; NCH] {
    let mut c = [0.0; NCH];
    c[CH_T] = o.tether_tension_n;
    c[CH_TMIN] = -o.tether_tension_n;
    c[CH_BRIDLE..CH_BRIDLE + 4].copy_from_slice(&o.bridle_tension_n);
    c[CH_DMIN] = -o.distance_m;
    c[CH_PSI1] = o.psi1_rad;
    c[CH_PSI2] = o.psi2_rad;
    for i in 0..3 {
        c[CH_TUG + i] = o.tug_euler_rad[i].abs();
        c[CH_TGT + i] = o.target_euler_rad[i].abs();
    }
    c[CH_THMAX] = o.theta_rad;
    c[CH_THMIN] = -o.theta_rad;
    c[CH_PHMAX] = o.phi_rad;
    c[CH_PHMIN] = -o.phi_rad;
    c
}

/// Risk event functions: the risk occurs where g > 0 (rupture and spin
/// where g ≥ 0). Order as [`crate::metrics::RISK_NAMES`].
fn risk_functions(o: &Observables, th: &ResolvedThresholds) -> [f64; 7] {
    let bridle_short = o.bridle_elongation_m.iter().fold(f64::NEG_INFINITY, |a, &x| a.max(-x));
    let t_max = o.bridle_tension_n.iter().fold(o.tether_tension_n, |a, &x| a.max(x));
    let euler_max = o.tug_euler_rad.iter().fold(0.0_f64, |a, &x| a.max(x.abs()));
    [
        -o.tether_elongation_m - th.slack_margin_m,
        bridle_short - th.slack_margin_m,
        th.collision_distance_m - o.distance_m,
        // ≥ F_break counts: nudge so that equality is a crossing.
        t_max - th.rupture_load_n + f64::MIN_POSITIVE,
        o.psi1_rad - th.intertwist_rad,
        euler_max - th.attitude_loss_rad,
        o.theta_rad.abs() - th.spin_rad + f64::MIN_POSITIVE,
    ]
}

#[derive(Debug, Clone)]
struct ResolvedThresholds {
    slack_margin_m: f64,
    collision_distance_m: f64,
    rupture_load_n: f64,
    intertwist_rad: f64,
    attitude_loss_rad: f64,
    spin_rad: f64,
}

/// Running extremes with refinement on the dense output.
struct Monitor {
    best: [f64; NCH],
    prev: [f64; NCH],
    cur: [f64; NCH],
}

/// Time-weighted means over the last 10% of the run.
struct SteadyMeans {
    cum_t: f64,
    cum_dl: f64,
    /// (t, ∫T dt, ∫Δl dt) checkpoints, thinned to keep at most `CAP`.
    checkpoints: Vec<(f64, f64, f64)>,
    stride: u64,
    count: u64,
    /// The exact cumulative values at a known window start, if any.
    pinned: Option<(f64, f64, f64)>,
}

impl SteadyMeans {
    const CAP: usize = 4096;

    fn new() -> Self {
        Self { cum_t: 0.0, cum_dl: 0.0, checkpoints: vec![(0.0, 0.0, 0.0)], stride: 1, count: 0, pinned: None }
    }

    /// Adds ∫T dt and ∫Δl dt over [a, b] by three-point Gauss–Legendre
    /// quadrature (exact for degree 5) of `f` = (T, Δl) on the step's dense
    /// output. A step never straddles a cable switch, so T is smooth on it;
    /// the trapezoidal rule on the step ends left an O(h²) error that no
    /// tolerance of the integrator controls (S1's steady tension 2.6e-5
    /// relative off the tight run at rtol 3e-9, S3's 1.0e-4 with the node
    /// weight at 0.01).
    fn add(&mut self, a: f64, b: f64, mut f: impl FnMut(f64) -> (f64, f64)) {
        const X: f64 = 0.774_596_669_241_483_4; // √(3/5)
        const W_END: f64 = 5.0 / 18.0;
        const W_MID: f64 = 8.0 / 18.0;
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        let (t0, e0) = f(m - r * X);
        let (t1, e1) = f(m);
        let (t2, e2) = f(m + r * X);
        let dt = b - a;
        self.cum_t += dt * (W_END * (t0 + t2) + W_MID * t1);
        self.cum_dl += dt * (W_END * (e0 + e2) + W_MID * e1);
        self.count += 1;
        if self.count % self.stride == 0 {
            self.checkpoints.push((b, self.cum_t, self.cum_dl));
            if self.checkpoints.len() > Self::CAP {
                let thinned: Vec<_> = self.checkpoints.iter().copied().step_by(2).collect();
                self.checkpoints = thinned;
                self.stride *= 2;
            }
        }
    }

    fn pin(&mut self, t: f64) {
        self.pinned = Some((t, self.cum_t, self.cum_dl));
    }

    /// Means over [0.9·t_end, t_end].
    fn means(&self, t_end: f64) -> (f64, f64) {
        let tw = 0.9 * t_end;
        let (t0, i_t, i_dl) = match self.pinned {
            Some(p) if (p.0 - tw).abs() <= 1e-9 * t_end.max(1.0) => p,
            _ => {
                // Linear interpolation of the cumulative integrals.
                let k = self.checkpoints.partition_point(|c| c.0 <= tw);
                if k == 0 {
                    self.checkpoints[0]
                } else if k >= self.checkpoints.len() {
                    *self.checkpoints.last().unwrap()
                } else {
                    let (ta, at, ad) = self.checkpoints[k - 1];
                    let (tb, bt, bd) = self.checkpoints[k];
                    let w = if tb > ta { (tw - ta) / (tb - ta) } else { 0.0 };
                    (tw, at + w * (bt - at), ad + w * (bd - ad))
                }
            }
        };
        let span = t_end - t0;
        if span <= 0.0 {
            return (f64::NAN, f64::NAN);
        }
        ((self.cum_t - i_t) / span, (self.cum_dl - i_dl) / span)
    }
}

/// The model's right-hand side with the cable modes frozen for a step, and
/// its Jacobian for the linearly implicit methods.
struct Frozen<'a> {
    model: &'a Model,
    modes: Modes,
    jac: crate::model::FullJacobian,
}

impl Rhs<{ crate::model::N }> for Frozen<'_> {
    fn eval(&mut self, _t: f64, y: &State, dy: &mut State) {
        self.model.rhs(y, &self.modes, dy);
    }
    fn jacobian(&mut self, _t: f64, y: &State) {
        self.model.jacobian_into(y, &self.modes, &mut self.jac);
    }
    fn solve_shifted(&mut self, a: f64, x: &mut State) {
        self.jac.solve_shifted(a, x);
    }
}

fn state_summary(y: &State) -> String {
    let s: Vec<String> = y.iter().map(|x| format!("{x:.6e}")).collect();
    format!(
        "r=[{}] v=[{}] d=[{}] d_dot=[{}] p=[{}] p_dot=[{}] q1=[{}] w1=[{}] q2=[{}] w2=[{}] m1={}",
        s[0..3].join(","),
        s[3..6].join(","),
        s[6..9].join(","),
        s[9..12].join(","),
        s[12..15].join(","),
        s[15..18].join(","),
        s[18..22].join(","),
        s[22..25].join(","),
        s[25..29].join(","),
        s[29..32].join(","),
        s[32]
    )
}

/// Runs a scenario. Validates it first (an input error names the field);
/// a numerical failure is returned with the time and the state.
pub fn simulate(scenario: &Scenario, opts: &RunOptions, observer: &mut impl Observer) -> Result<Metrics, RunError> {
    scenario.validate()?;
    let tol = &scenario.tolerance;
    const N: usize = crate::model::N;
    match tol.method {
        Method::Dopri5 => drive(scenario, opts, observer, Dopri5::<N>::new(tol.rtol, tol.atol)),
        Method::Ros34pw2 => drive(scenario, opts, observer, RosW::<N>::new(ROS34PW2, tol.rtol, tol.atol)),
        Method::Rodas5p => drive(scenario, opts, observer, RosW::<N>::new(RODAS5P, tol.rtol, tol.atol)),
    }
}

fn drive<S: Stepper<{ crate::model::N }>>(
    scenario: &Scenario,
    opts: &RunOptions,
    observer: &mut impl Observer,
    mut stepper: S,
) -> Result<Metrics, RunError> {
    let model = Model::new(scenario);
    let th = &scenario.thresholds;
    let rth = ResolvedThresholds {
        slack_margin_m: th.slack_margin_m,
        collision_distance_m: th.collision_distance_m,
        rupture_load_n: model.derived.rupture_load,
        intertwist_rad: th.intertwist_deg.to_radians(),
        attitude_loss_rad: th.attitude_loss_deg.to_radians(),
        spin_rad: th.spin_deg.to_radians(),
    };
    let tol = &scenario.tolerance;
    let t_end = scenario.t_end_s();
    let graveyard_radius = scenario.params.a0_m + scenario.params.graveyard_raise_m;
    let graveyard = scenario.end == End::Graveyard;
    let window_start = if graveyard { None } else { Some(0.9 * t_end) };

    let mut y = model.initial_state(scenario);
    let mut modes: Modes = model.consistent_modes(&model.kinematics(&y));
    let mut t = 0.0_f64;
    let mut ctl = Controller::new(stepper.error_order());
    let mut h = tol.initial_step_s.min(tol.max_step_s);
    // The dense outputs of the previous and the current step, swapped by
    // index (each holds several state vectors: no copy per step).
    let mut dense_buf = [S::Dense::default(), S::Dense::default()];
    let mut cur = 0usize;
    let mut have_prev = false;
    let mut mode_switches = 0u64;
    let mut tiny_switches = 0u32;

    let mut obs = model.observe(0.0, &y);
    // Unwrapped θ at the current time, and the wrapped value it came from.
    let mut theta_raw = obs.theta_rad;
    let mut theta_u = theta_raw;
    let mut risks: [Option<f64>; 7] = [None; 7];
    {
        let g0 = risk_functions(&obs, &rth);
        // A risk already present at t = 0 (e.g. a start inside D_safe) counts at 0.
        for (k, g) in g0.iter().enumerate() {
            if *g > 0.0 {
                risks[k] = Some(0.0);
            }
        }
    }
    let c0 = channels(&obs);
    let mut mon = Monitor { best: c0, prev: c0, cur: c0 };
    let mut steady = SteadyMeans::new();
    let sample_dt = opts.sample_every_s.filter(|d| *d > 0.0);
    let mut sample_index = 1u64;
    let mut next_sample = 0.0;
    if let Some(dt) = sample_dt {
        observer.sample(&obs);
        observer.sample_state(0.0, &y);
        next_sample = dt;
    }
    let mut reached_graveyard = graveyard && obs.perigee_radius_m >= graveyard_radius;
    let mut stop = reached_graveyard || (opts.stop_at_first_risk && risks.iter().any(Option::is_some));

    // The node's states weigh `node_error_weight` in the error norm while
    // every cable is taut (see `Tolerance::node_error_weight`), 1 otherwise.
    let node_weights = |modes: &Modes| {
        let mut w = State::from_element(1.0);
        if modes.iter().all(|&taut| taut) {
            for wi in w.iter_mut().take(crate::model::idx::PD + 3).skip(crate::model::idx::P) {
                *wi = tol.node_error_weight;
            }
        }
        w
    };
    stepper.set_error_weights(Some(node_weights(&modes)));
    let mut rhs = Frozen { model: &model, modes, jac: Default::default() };
    // Switching values and risk functions at the current step start, carried
    // over from the previous step's end.
    let switch_values = |kin: &crate::model::Kinematics| {
        let mut v = [0.0; CABLES];
        for (c, x) in v.iter_mut().enumerate() {
            *x = kin.cables[c].switch_value(model.stiffness(c));
        }
        v
    };
    let mut sw_start = switch_values(&model.kinematics(&y));
    let mut g_prev = risk_functions(&obs, &rth);

    let fail = |t: f64, msg: String, y: &State| NumericalFailure { t_s: t, message: msg, state: state_summary(y) };

    while !stop && t < t_end {
        let remaining = t_end - t;
        if remaining <= 4.0 * f64::EPSILON * t_end {
            break;
        }
        h = h.min(tol.max_step_s).min(remaining);
        let h_min = 1e-13 * t.abs().max(1.0);
        if h < h_min {
            return Err(fail(t, format!("step size underflow (h = {h:.3e} s)"), &y).into());
        }
        if stepper.counters().steps >= tol.max_steps {
            return Err(fail(t, format!("more than tolerance.max_steps = {} steps", tol.max_steps), &y).into());
        }
        let attempt = stepper.attempt(&mut rhs, t, &y, h);
        let (ok, h_next) = ctl.next(attempt.err, h);
        stepper.count_step(ok);
        if !ok {
            h = h_next;
            continue;
        }
        stepper.accept(&mut rhs, &mut dense_buf[cur]);
        let (dense_cur, dense_prev) = (&dense_buf[cur], &dense_buf[1 - cur]);
        let t1 = t + h;
        let y1 = attempt.y1;
        if !y1.as_slice().iter().all(|x| x.is_finite()) {
            return Err(fail(t, "state became non-finite".into(), &y).into());
        }
        let ev_tol = 1e-12_f64.max(8.0 * f64::EPSILON * t1.abs());

        // 1. Cable switches.
        let mut t_cut = t1;
        let mut cut_switch = false;
        let kin1 = model.kinematics(&y1);
        for c in 0..CABLES {
            let k = model.stiffness(c);
            let g1 = kin1.cables[c].switch_value(k);
            if (g1 > 0.0) == modes[c] {
                continue;
            }
            let g0 = sw_start[c];
            let g = |s: f64| model.kinematics(&dense_cur.eval(s)).cables[c].switch_value(k);
            let mut ts = brent_root(g, t, t1, g0, g1, ev_tol);
            // Make sure the new mode holds at the restart point.
            if (g(ts) > 0.0) == modes[c] {
                let (mut a, mut b) = (ts, t1);
                while b - a > ev_tol {
                    let m = 0.5 * (a + b);
                    if (g(m) > 0.0) == modes[c] {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                ts = b;
            }
            if ts < t_cut {
                t_cut = ts;
                cut_switch = true;
            }
        }
        // 2. Graveyard.
        let mut cut_terminal = false;
        if graveyard {
            let rp = |yy: &State| {
                let kin = model.kinematics(yy);
                let (a, e) = crate::model::osculating_a_e(model.params.mu_m3_s2, &kin.r, &kin.r_dot);
                a * (1.0 - e) - graveyard_radius
            };
            let g1 = rp(&y1);
            if g1 >= 0.0 {
                let g0 = rp(&y);
                let tg = brent_root(|s| rp(&dense_cur.eval(s)), t, t1, g0, g1, ev_tol);
                if tg <= t_cut {
                    t_cut = tg;
                    cut_terminal = true;
                    cut_switch = false;
                }
            }
        }
        let y_end = if t_cut < t1 { dense_cur.eval(t_cut) } else { y1 };

        // Observables at the segment end, θ unwrapped continuously.
        let unwrap_from = |o: &mut Observables, raw_ref: f64, u_ref: f64| {
            let raw = o.theta_rad;
            o.theta_rad = u_ref + wrap_pi(raw - raw_ref);
            raw
        };
        let observe_at = |s: f64, dense: &S::Dense| -> Observables {
            let mut o = model.observe(s, &dense.eval(s));
            unwrap_from(&mut o, theta_raw, theta_u);
            o
        };
        let kin_end = if t_cut < t1 { model.kinematics(&y_end) } else { kin1 };
        let mut obs_end = model.observe_with(t_cut, &kin_end);
        let raw_end = unwrap_from(&mut obs_end, theta_raw, theta_u);

        // 3. Risks: first crossing, located on the dense output.
        let g_end = risk_functions(&obs_end, &rth);
        let g_start = g_prev;
        for k in 0..7 {
            if risks[k].is_none() && g_end[k] > 0.0 {
                let tk = if g_start[k] > 0.0 {
                    t
                } else {
                    brent_root(
                        |s| risk_functions(&observe_at(s, dense_cur), &rth)[k],
                        t,
                        t_cut,
                        g_start[k],
                        g_end[k],
                        ev_tol,
                    )
                };
                risks[k] = Some(tk);
            }
        }

        // 4. Extremes, refined over the two steps around a sampled peak.
        let c_end = channels(&obs_end);
        for k in 0..NCH {
            let (vp, vc, vn) = (mon.prev[k], mon.cur[k], c_end[k]);
            if have_prev && vc >= vp && vc >= vn {
                let margin = (vc - vp).abs() + (vc - vn).abs();
                if vc + margin > mon.best[k] {
                    let (a, b) = (dense_prev.t0(), t_cut);
                    let val = |s: f64| {
                        let o = if s <= t { observe_at(s, dense_prev) } else { observe_at(s, dense_cur) };
                        channels(&o)[k]
                    };
                    let (_, v) = golden_max(val, a, b, 1e-9 * (b - a).max(1e-6));
                    mon.best[k] = mon.best[k].max(v);
                }
            }
            mon.best[k] = mon.best[k].max(vn).max(vc);
        }
        mon.prev = mon.cur;
        mon.cur = c_end;

        // Steady means, with the window start pinned exactly when known.
        let tether = |s: f64| model.tether_tension_elongation(&dense_cur.eval(s));
        match window_start {
            Some(tw) if tw > t && tw <= t_cut => {
                steady.add(t, tw, tether);
                steady.pin(tw);
                steady.add(tw, t_cut, tether);
            }
            _ => steady.add(t, t_cut, tether),
        }

        // Samples at requested times.
        if let Some(dt) = sample_dt {
            while next_sample <= t_cut && next_sample < t_end {
                observer.sample(&observe_at(next_sample, dense_cur));
                observer.sample_state(next_sample, &dense_cur.eval(next_sample));
                sample_index += 1;
                next_sample = sample_index as f64 * dt;
            }
        }

        // Advance.
        let advanced = t_cut - t;
        t = t_cut;
        y = y_end;
        obs = obs_end;
        g_prev = g_end;
        sw_start = switch_values(&kin_end);
        theta_raw = raw_end;
        theta_u = obs.theta_rad;
        cur = 1 - cur;
        have_prev = true;
        h = h_next;
        if cut_switch || cut_terminal {
            stepper.reset();
        }
        if cut_switch {
            mode_switches += 1;
            modes = model.consistent_modes(&kin_end);
            rhs.modes = modes;
            stepper.set_error_weights(Some(node_weights(&modes)));
            if advanced < 1e-9 {
                tiny_switches += 1;
                if tiny_switches > 10_000 {
                    return Err(fail(t, "cable modes chatter: 10000 switches without progress".into(), &y).into());
                }
            } else {
                tiny_switches = 0;
            }
        }
        if cut_terminal {
            reached_graveyard = true;
            stop = true;
        }
        if opts.stop_at_first_risk && risks.iter().any(Option::is_some) {
            stop = true;
        }
    }

    if sample_dt.is_some() {
        observer.sample(&obs);
        observer.sample_state(t, &y);
    }
    let (steady_t, steady_dl) = steady.means(t);
    let counters = stepper.counters();
    let deg = f64::to_degrees;
    let b = &mon.best;
    Ok(Metrics {
        tether_tension_max_n: b[CH_T],
        tether_tension_min_n: -b[CH_TMIN],
        bridle_tension_max_n: [b[CH_BRIDLE], b[CH_BRIDLE + 1], b[CH_BRIDLE + 2], b[CH_BRIDLE + 3]],
        steady_tension_n: steady_t,
        steady_elongation_m: steady_dl,
        distance_min_m: -b[CH_DMIN],
        psi1_max_deg: deg(b[CH_PSI1]),
        psi2_max_deg: deg(b[CH_PSI2]),
        tug_euler_max_abs_deg: [deg(b[CH_TUG]), deg(b[CH_TUG + 1]), deg(b[CH_TUG + 2])],
        target_euler_max_abs_deg: [deg(b[CH_TGT]), deg(b[CH_TGT + 1]), deg(b[CH_TGT + 2])],
        theta_min_deg: -deg(b[CH_THMIN]),
        theta_max_deg: deg(b[CH_THMAX]),
        phi_min_deg: -deg(b[CH_PHMIN]),
        phi_max_deg: deg(b[CH_PHMAX]),
        risks: Risks::from_array(risks),
        final_state: Final {
            t_s: t,
            tug_mass_kg: obs.tug_mass_kg,
            fuel_used_kg: scenario.params.tug_mass_kg - obs.tug_mass_kg,
            a_m: obs.a_m,
            e: obs.e,
            perigee_radius_m: obs.perigee_radius_m,
            reached_graveyard,
        },
        solver: SolverStats {
            steps: counters.steps,
            rejected: counters.rejected,
            rhs_evaluations: counters.rhs_evaluations,
            jacobians: counters.jacobians,
            mode_switches,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::SteadyMeans;

    /// The steady means' quadrature is three-point Gauss–Legendre: exact
    /// (to rounding) for degree 5 on uneven steps, with the window start
    /// pinned inside a step (closed form: the mean of t⁵ over [0.9, 1] is
    /// (1 − 0.9⁶)/(6·0.1), of t⁴ (1 − 0.9⁵)/(5·0.1)).
    #[test]
    fn steady_means_exact_for_quintics() {
        let f = |t: f64| (t.powi(5), t.powi(4));
        let mut m = SteadyMeans::new();
        let cuts = [0.0, 0.13, 0.5, 0.87, 0.95, 1.0];
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a < 0.9 && 0.9 <= b {
                m.add(a, 0.9, f);
                m.pin(0.9);
                m.add(0.9, b, f);
            } else {
                m.add(a, b, f);
            }
        }
        let (t, dl) = m.means(1.0);
        let exact_t = (1.0 - 0.9f64.powi(6)) / 0.6;
        let exact_dl = (1.0 - 0.9f64.powi(5)) / 0.5;
        assert!((t - exact_t).abs() < 1e-14, "{t} vs {exact_t}");
        assert!((dl - exact_dl).abs() < 1e-14, "{dl} vs {exact_dl}");
    }
}
