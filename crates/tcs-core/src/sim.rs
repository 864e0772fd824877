//! The simulation driver: steps the model, walks the event table after
//! every accepted step and keeps the running extremes.
//!
//! The stepper takes a step and says what happened ([`Step`]: rejected, or
//! accepted with its dense output). For an accepted step [t, t1] (the cable
//! modes frozen, so the right-hand side is smooth on it) the driver walks
//! the events in the order in which they can cut the step:
//!
//! 1. **Cable switches** (one per cable): the switching function
//!    `h = min(k·Δl, k·Δl + c·l̇)` (eqs. (15)–(16): length at natural, and
//!    spring + damper = 0) must keep the sign of the cable's mode over the
//!    step, inside it too: a change of sign at t1, or an interior excursion
//!    that the slopes at both ends reveal (see [`crate::events`]), is
//!    located on the dense output (Brent) and the step is cut there. The
//!    integration restarts with the new modes: no step straddles a switch.
//!    The sign is tested with a hysteresis of ε = k·max(1 nm,
//!    0.2·max(atol, rtol)), 2 nm at the default tolerance (h + ε while
//!    taut, min(k·Δl, k·Δl + c·l̇ − ε) while slack:
//!    [`crate::model::TENSION_BAND_M`]), so that a cable sitting at its
//!    switch is not stepped switch by switch.
//! 2. **End conditions**: the graveyard condition a(1 − e) ≥ a0 + ΔH, and
//!    the mission-ending risks (rupture, collision) whose first crossing
//!    ends the run: the model has no contact and no broken-tether dynamics,
//!    so nothing after them would mean anything.
//! 3. **Channels** ([`crate::events::CHANNELS`]): every tracked quantity's
//!    extremes on the (possibly cut) step, its risk threshold's first
//!    crossing and the slack episodes of each cable.
//! 4. **Steady means**: ∫T dt and ∫Δl dt over the last 10% of the run, by
//!    three-point Gauss–Legendre on each step's dense output.
//!
//! The node's states are weighted `tolerance.node_error_weight` in the
//! error norm while all five cables are taut, 1 otherwise (set at each mode
//! switch).
//!
//! Output goes through [`Observer`], with a no-op default, so that a Monte
//! Carlo run stores no trace.

use crate::error::{InputError, NumericalFailure};
use crate::events::{self, ch, interior_extremum, locate, Feeds, Level, Levels, Piecewise, Segment, SlackTracker, NCH};
use crate::frames::wrap_pi;
use crate::integrator::{
    brent_root, golden_max, Controller, DenseOutput, Dopri5, Rhs, RosW, Stepper, RODAS5P, ROS34PW2,
};
use crate::metrics::{EndReason, Final, Metrics, Risk, RiskSet, Risks, SolverStats};
use crate::model::{Kinematics, Model, Modes, Observables, State, CABLES, SWITCHES};
use crate::params::Method;
use crate::scenario::{AfterRupture, End, Scenario};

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
    /// Stop the run at the end of the step in which the first risk of this
    /// set occurs (campaigns that only classify: later risks stay
    /// unknown).
    pub stop_at_first_of: Option<RiskSet>,
    /// Perturb the initial state before integrating (the accuracy
    /// contract's conditioning ensembles; `None` for every real run).
    pub perturb_initial_state: Option<Perturbation>,
}

/// A relative perturbation of the initial state: component i is
/// multiplied by 1 + `rel`·ξᵢ, ξᵢ ∈ [−1, 1) a hash of (`seed`, i), and
/// both quaternions renormalised. Zero components stay zero, so a
/// symmetry of the initial state (an in-plane case) is kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    pub rel: f64,
    pub seed: u64,
}

impl Perturbation {
    /// ξ ∈ [−1, 1) for component `i` (SplitMix64 of seed and index).
    fn xi(&self, i: usize) -> f64 {
        let mut z = self.seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    pub fn apply(&self, y: &mut State) {
        for i in 0..y.len() {
            y[i] *= 1.0 + self.rel * self.xi(i);
        }
        for q in [crate::model::idx::Q1, crate::model::idx::Q2] {
            let n = (q..q + 4).map(|k| y[k] * y[k]).sum::<f64>().sqrt();
            (q..q + 4).for_each(|k| y[k] /= n);
        }
    }
}

/// Why a run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Numerical(#[from] NumericalFailure),
}

impl crate::Classified for RunError {
    fn kind(&self) -> crate::ErrorKind {
        match self {
            RunError::Input(e) => e.kind(),
            RunError::Numerical(e) => e.kind(),
        }
    }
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
///
/// The kinematics at the last accepted step's end are kept: the next
/// step's Jacobian and the driver's events at that end use them (two
/// kinematics evaluations per step fewer, the same numbers).
struct Frozen<'a> {
    model: &'a Model,
    modes: Modes,
    jac: crate::model::FullJacobian,
    end: Option<End1>,
    /// Right-hand-side evaluations of the orbit drift (one per Jacobian).
    drift_evals: u64,
}

/// The kinematics at (t, y) in `modes`.
struct End1 {
    t: f64,
    y: State,
    modes: Modes,
    kin: Kinematics,
}

impl End1 {
    fn at(&self, t: f64, y: &State, modes: &Modes) -> bool {
        self.t == t && self.y == *y && self.modes == *modes
    }
}

impl Frozen<'_> {
    /// The kept kinematics, if they are those at (t, y) in the current modes.
    fn kept(&self, t: f64, y: &State) -> Option<&Kinematics> {
        self.end.as_ref().filter(|e| e.at(t, y, &self.modes)).map(|e| &e.kin)
    }
}

impl Rhs<{ crate::model::N }> for Frozen<'_> {
    fn eval(&mut self, t: f64, y: &State, dy: &mut State) {
        self.model.rhs(t, y, &self.modes, dy);
    }
    fn eval_end(&mut self, t: f64, y: &State, dy: &mut State) {
        let kin = self.model.kinematics(t, y, Some(&self.modes));
        self.model.rhs_with(y, &self.modes, &kin, dy);
        self.end = Some(End1 { t, y: *y, modes: self.modes, kin });
    }
    fn jacobian(&mut self, t: f64, y: &State) {
        let Self { model, modes, jac, end, .. } = self;
        match end.as_ref().filter(|e| e.at(t, y, modes)) {
            Some(e) => model.jacobian_with(y, modes, &e.kin, jac),
            None => model.jacobian_into(t, y, modes, jac),
        }
    }
    fn solve_shifted(&mut self, a: f64, x: &mut State) {
        self.jac.solve_shifted(a, x);
    }
    /// The thrust profile's ∂f/∂t plus the orbit drift the structured
    /// Jacobian leaves out ([`Model::add_orbit_drift`]).
    fn time_derivative(&mut self, t: f64, y: &State, f0: &State, ft: &mut State) -> bool {
        if !self.model.time_derivative(t, y, &self.modes, ft) {
            ft.fill(0.0);
        }
        self.model.add_orbit_drift(t, y, &self.modes, f0, ft);
        self.drift_evals += 1;
        true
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

/// What one step attempt gave.
#[allow(clippy::large_enum_variant)] // one value per attempt, never stored
enum Step {
    Rejected,
    /// Accepted: the state at its end; the dense output is filled.
    Accepted(State),
}

/// The stepper with its step-size controller: takes a step and says what
/// happened.
struct Stepping<S> {
    stepper: S,
    ctl: Controller,
    h: f64,
    h_next: f64,
}

impl<S: Stepper<{ crate::model::N }>> Stepping<S> {
    fn step(&mut self, rhs: &mut Frozen<'_>, t: f64, y: &State, dense: &mut S::Dense) -> Step {
        let attempt = self.stepper.attempt(rhs, t, y, self.h);
        let (ok, h_next) = self.ctl.next(attempt.err, self.h);
        self.stepper.count_step(ok);
        self.h_next = h_next;
        if !ok {
            self.h = h_next;
            return Step::Rejected;
        }
        self.stepper.accept(rhs, dense);
        Step::Accepted(attempt.y1)
    }
}

/// Evaluates the model on one step's dense output, θ unwrapped from the
/// step's start, and counts the evaluations.
struct DenseProbe<'a, D> {
    model: &'a Model,
    dense: &'a D,
    theta_raw: f64,
    theta_u: f64,
    evals: u64,
    cut: [bool; CABLES],
    /// The step's frozen modes (thrust bounds, torque limits, profile piece).
    modes: Modes,
}

impl<D: DenseOutput<{ crate::model::N }>> DenseProbe<'_, D> {
    fn unwrap(&self, o: &mut Observables) {
        o.theta_rad = self.theta_u + wrap_pi(o.theta_rad - self.theta_raw);
    }

    /// Kinematics, observables (θ unwrapped) and the wrapped θ at (s, y).
    fn point_raw(&mut self, s: f64, y: &State) -> (Kinematics, Observables, f64) {
        let kin = self.model.kinematics(s, y, Some(&self.modes));
        self.point_kin(s, kin)
    }

    /// [`DenseProbe::point_raw`] from the kinematics at s, already computed.
    fn point_kin(&mut self, s: f64, kin: Kinematics) -> (Kinematics, Observables, f64) {
        self.evals += 1;
        let mut o = self.model.observe_with(s, &kin);
        let raw = o.theta_rad;
        self.unwrap(&mut o);
        mask_cut(&mut o, &self.cut);
        (kin, o, raw)
    }

    fn point_of(&mut self, s: f64, y: &State) -> (Kinematics, Observables) {
        let (kin, o, _) = self.point_raw(s, y);
        (kin, o)
    }

    fn point(&mut self, s: f64) -> (Kinematics, Observables) {
        let y = self.dense.eval(s);
        self.point_of(s, &y)
    }
}

impl<D: DenseOutput<{ crate::model::N }>> events::Probe for DenseProbe<'_, D> {
    fn observe(&mut self, s: f64) -> Observables {
        self.point(s).1
    }
}

/// The offset of the one-sided slope probes on a step [a, b]: 10⁻⁴ of the
/// step, or half of it where that would be lost in rounding.
fn slope_offset(a: f64, b: f64) -> f64 {
    let d = 1e-4 * (b - a);
    if d > 64.0 * f64::EPSILON * b.abs().max(1.0) {
        d
    } else {
        0.5 * (b - a)
    }
}

fn slopes<const M: usize>(lo: &[f64; M], hi: &[f64; M], dt: f64) -> [f64; M] {
    let mut d = [0.0; M];
    // A zero-length segment (two events at one instant) has no slope.
    if dt <= 0.0 {
        return d;
    }
    for i in 0..M {
        d[i] = (hi[i] - lo[i]) / dt;
    }
    d
}

/// An interior excursion of a cable's switching function counts as a switch
/// when it passes 0 by more than k times this length (1 nm: a thousandth of
/// the 1 µm slack margin).
const EXCURSION_M: f64 = 1e-9;

/// 10 000 cable switches within this span of simulated time are a stall.
const CHATTER_SPAN_S: f64 = 1e-4;
/// At most this many cable switches in one run (a reorbit's rebounds and
/// node bounces make hundreds to tens of thousands).
pub const MAX_MODE_SWITCHES: u64 = 1_000_000;

/// What cut a step short.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cut {
    Switch,
    /// A rupture with `after_rupture: "cut"`: this cable is cut.
    Sever(usize),
    End(EndReason),
}

/// The cable of a tension or shortfall channel.
fn cable_of(k: usize) -> Option<usize> {
    match k {
        ch::TETHER_T | ch::TETHER_SHORT => Some(0),
        _ if (ch::BRIDLE_T..ch::BRIDLE_T + 4).contains(&k) => Some(k - ch::BRIDLE_T + 1),
        _ if (ch::BRIDLE_SHORT..ch::BRIDLE_SHORT + 4).contains(&k) => Some(k - ch::BRIDLE_SHORT + 1),
        _ => None,
    }
}

/// Zero tension in cut cables.
fn mask_cut(o: &mut Observables, cut: &[bool; CABLES]) {
    if cut[0] {
        o.tether_tension_n = 0.0;
    }
    for j in 0..4 {
        if cut[j + 1] {
            o.bridle_tension_n[j] = 0.0;
        }
    }
}

/// The risk levels of a run in channel units.
fn levels(scenario: &Scenario, model: &Model) -> Levels {
    let th = &scenario.thresholds;
    let rupture = model.derived.rupture_load;
    let risk_level = |r: Risk| match r {
        Risk::Rupture => Level { value: rupture, inclusive: true },
        Risk::Collision => Level { value: -th.collision_distance_m, inclusive: false },
        Risk::Intertwist => Level { value: th.intertwist_deg, inclusive: false },
        Risk::AttitudeLoss => Level { value: th.attitude_loss_deg, inclusive: false },
        Risk::Spin => Level { value: th.spin_deg, inclusive: true },
        // Slack is decided by its episodes, not by a channel threshold.
        Risk::TetherSlack | Risk::BridleSlack => Level { value: f64::INFINITY, inclusive: false },
    };
    Levels::new(risk_level, th.slack_margin_m, th.slack_depth_m, th.slack_duration_s)
}

/// The running state of the channels: extremes, risks, slack episodes.
struct Tracks {
    lv: Levels,
    best: [f64; NCH],
    risks: Risks,
    slack: [SlackTracker; CABLES],
    /// `after_rupture: "cut"`: a rupture cuts its cable instead of ending
    /// the run; every cable can break once.
    cut_on_rupture: bool,
    cut: [bool; CABLES],
}

impl Tracks {
    fn new(lv: Levels, v0: &[f64; NCH], cut_on_rupture: bool) -> Self {
        let mut t = Self {
            lv,
            best: *v0,
            risks: Risks::default(),
            slack: Default::default(),
            cut_on_rupture,
            cut: [false; CABLES],
        };
        // A risk already present at t = 0 (e.g. a start inside D_safe)
        // counts at 0; so does a cable already short at the start.
        for k in 0..NCH {
            match events::CHANNELS[k].feeds {
                Feeds::Risk(r) => {
                    if t.lv.risk[k].is_some_and(|l| l.passes(v0[k])) {
                        t.risks.set(r, Some(0.0));
                    }
                }
                Feeds::Slack(c) => {
                    if t.lv.episode.passes(v0[k]) {
                        t.slack[c].start_at(0.0, v0[k], &t.lv);
                    }
                }
                Feeds::Extreme => {}
            }
        }
        t
    }

    /// The level below which an interior maximum of channel k cannot
    /// matter, and the level above which an interior minimum cannot.
    fn triggers(&self, seg: &Segment, k: usize) -> (f64, Option<f64>) {
        match events::CHANNELS[k].feeds {
            Feeds::Slack(_) => {
                let ep = self.lv.episode;
                let inside = ep.passes(seg.va[k]) && ep.passes(seg.vb[k]);
                (self.best[k].min(ep.value), inside.then_some(ep.value))
            }
            _ => (self.best[k], None),
        }
    }

    fn piecewise(&self, seg: &Segment, k: usize, probe: &mut impl events::Probe) -> Piecewise {
        let (max_t, min_t) = self.triggers(seg, k);
        events::piecewise(seg, k, max_t, min_t, probe)
    }

    /// The first crossing of channel k's risk level on the segment, if the
    /// risk has not occurred yet (or `again`) and the channel passes it there.
    fn crossing(&self, k: usize, pw: &Piecewise, probe: &mut impl events::Probe, again: bool) -> Option<f64> {
        let Feeds::Risk(r) = events::CHANNELS[k].feeds else { return None };
        let level = self.lv.risk[k]?;
        if self.risks.get(r).is_some() && !again {
            return None;
        }
        let i = (0..pw.n).find(|&i| level.passes(pw.v[i]))?;
        if i == 0 {
            return Some(pw.t[0]);
        }
        Some(locate(k, level, (pw.t[i - 1], pw.v[i - 1]), (pw.t[i], pw.v[i]), true, probe))
    }

    /// The first crossing on the segment of a risk that cuts the step: a
    /// mission-ending one, or with `cut_on_rupture` a rupture of a cable
    /// not cut yet. Returns (time, risk, channel); the channels' pieces are
    /// kept for [`Tracks::commit`].
    fn cutting_event(
        &self,
        seg: &Segment,
        probe: &mut impl events::Probe,
        cache: &mut [Option<Piecewise>; NCH],
    ) -> Option<(f64, Risk, usize)> {
        let mut first: Option<(f64, Risk, usize)> = None;
        for k in 0..NCH {
            let Feeds::Risk(r) = events::CHANNELS[k].feeds else { continue };
            let again = r == Risk::Rupture && self.cut_on_rupture;
            if !r.ends_mission() || (self.risks.get(r).is_some() && !again) {
                continue;
            }
            if again && cable_of(k).is_some_and(|c| self.cut[c]) {
                continue;
            }
            let pw = self.piecewise(seg, k, probe);
            cache[k] = Some(pw);
            if let Some(t) = self.crossing(k, &pw, probe, again) {
                if first.is_none_or(|f| t < f.0) {
                    first = Some((t, r, k));
                }
            }
        }
        first
    }

    /// Cuts cable c at t: its tension is zero from then on and its slack no
    /// longer means anything.
    fn sever(&mut self, c: usize, t: f64) {
        self.cut[c] = true;
        self.slack[c].close(t, &self.lv);
    }

    /// Takes in the segment: extremes, risk crossings, slack episodes.
    fn commit(&mut self, seg: &Segment, probe: &mut impl events::Probe, cache: &[Option<Piecewise>; NCH]) {
        let mut cand: [Option<f64>; Risk::COUNT] = [None; Risk::COUNT];
        for k in 0..NCH {
            let pw = cache[k].unwrap_or_else(|| self.piecewise(seg, k, probe));
            match events::CHANNELS[k].feeds {
                Feeds::Risk(r) => {
                    if let Some(t) = self.crossing(k, &pw, probe, false) {
                        let c = &mut cand[r.index()];
                        *c = Some(c.map_or(t, |x: f64| x.min(t)));
                    }
                }
                Feeds::Slack(c) if !self.cut[c] => self.slack[c].advance(k, &pw, &self.lv, probe),
                Feeds::Slack(_) => {}
                Feeds::Extreme => {}
            }
            // A cut cable's shortfall is no longer a slack.
            if !matches!(events::CHANNELS[k].feeds, Feeds::Slack(c) if self.cut[c]) {
                self.best[k] = self.best[k].max(pw.max());
            }
        }
        for r in Risk::ALL {
            if let Some(t) = cand[r.index()] {
                self.risks.set(r, Some(t));
            }
        }
        self.slack_risks();
    }

    fn slack_risks(&mut self) {
        let min_t = |s: &[SlackTracker]| s.iter().filter_map(|x| x.risk_t).reduce(f64::min);
        if let Some(t) = self.slack[0].risk_t {
            self.risks.set(Risk::TetherSlack, Some(t));
        }
        if let Some(t) = min_t(&self.slack[1..]) {
            self.risks.set(Risk::BridleSlack, Some(t));
        }
    }

    /// Closes open slack episodes at the end of the run.
    fn finish(&mut self, t_end: f64) {
        for (c, s) in self.slack.iter_mut().enumerate() {
            s.close(t_end, &self.lv);
            let k = if c == 0 { ch::TETHER_SHORT } else { ch::BRIDLE_SHORT + c - 1 };
            s.summary.depth_max_m = self.best[k];
        }
        self.slack_risks();
    }
}

/// Locates a cable switch on [t, t1]: a change of the sign of h from the
/// cable's mode at t1, or an interior excursion the slopes reveal that
/// passes 0 by more than `excursion_n`. Returns the first point where the
/// new mode holds.
#[allow(clippy::too_many_arguments)]
fn cable_switch(
    g: &mut impl FnMut(f64) -> f64,
    taut: bool,
    (t, t1): (f64, f64),
    (h0, h1): (f64, f64),
    (d0, d1): (f64, f64),
    tol: f64,
    excursion_n: f64,
) -> Option<f64> {
    let wrong = |h: f64| (h > 0.0) != taut;
    let mut end = (t1, h1);
    if !wrong(h1) {
        // An excursion inside the step: a taut cable's h dipping to ≤ 0, a
        // slack cable's rising above 0.
        let sign = if taut { -1.0 } else { 1.0 };
        if !interior_extremum(h0, h1, d0, d1, t1 - t, sign, 0.0) {
            return None;
        }
        let (te, ve) = golden_max(|s| sign * g(s), t, t1, 1e-9 * (t1 - t));
        let he = sign * ve;
        // An excursion of a nanometre's spring force is no switch: a cable
        // just switched sits at h = 0, and the dense output's error alone
        // would make it ping-pong between its modes.
        if !wrong(he) || he.abs() < excursion_n {
            return None;
        }
        end = (te, he);
    }
    let mut ts = brent_root(&mut *g, t, end.0, h0, end.1, tol);
    // Make sure the new mode holds at the restart point.
    if !wrong(g(ts)) {
        let (mut a, mut b) = (ts, end.0);
        while b - a > tol {
            let m = 0.5 * (a + b);
            if !wrong(g(m)) {
                a = m;
            } else {
                b = m;
            }
        }
        ts = b;
    }
    Some(ts)
}

#[expect(
    clippy::too_many_lines,
    reason = "the driver's step loop and event walk; carved into named parts by the decisions issue"
)]
fn drive<S: Stepper<{ crate::model::N }>>(
    scenario: &Scenario,
    opts: &RunOptions,
    observer: &mut impl Observer,
    stepper: S,
) -> Result<Metrics, RunError> {
    let model = Model::new(scenario);
    let tol = &scenario.tolerance;
    let t_end = scenario.t_end_s();
    let graveyard_radius = scenario.params.a0_m + scenario.params.graveyard_raise_m;
    let graveyard = scenario.end == End::Graveyard;
    let window_start = if graveyard { None } else { Some(0.9 * t_end) };
    let mut evals = 1u64;

    let mut y = model.initial_state(scenario);
    if let Some(p) = &opts.perturb_initial_state {
        p.apply(&mut y);
    }
    let kin0 = model.kinematics(0.0, &y, None);
    let mut modes: Modes = model.consistent_modes(0.0, &kin0);
    let mut t = 0.0_f64;
    let order = stepper.error_order();
    let mut st =
        Stepping { stepper, ctl: Controller::new(order), h: tol.initial_step_s.min(tol.max_step_s), h_next: 0.0 };
    let mut dense = S::Dense::default();
    let mut mode_switches = 0u64;
    // (start of the window, switches in it) for the chatter guard.
    let mut chatter = (0.0_f64, 0u32);

    let mut obs = model.observe_with(0.0, &kin0);
    // Unwrapped θ at the current time, and the wrapped value it came from.
    let mut theta_raw = obs.theta_rad;
    let mut theta_u = theta_raw;
    let mut va = events::values(&obs);
    let cut_on_rupture = scenario.after_rupture == AfterRupture::Cut;
    let mut tracks = Tracks::new(levels(scenario, &model), &va, cut_on_rupture);
    if cut_on_rupture && tracks.risks.get(Risk::Rupture).is_some() {
        // Cables already at the rupture load at the start are cut there.
        for k in (0..NCH).filter(|k| events::CHANNELS[*k].feeds == Feeds::Risk(Risk::Rupture)) {
            if tracks.lv.risk[k].is_some_and(|l| l.passes(va[k])) {
                let c = cable_of(k).expect("a tension channel");
                tracks.sever(c, 0.0);
                modes[c] = false;
            }
        }
        mask_cut(&mut obs, &tracks.cut);
        va = events::values(&obs);
    }
    let mut sw_a = model.switch_values_in(&kin0, &modes);
    // Slopes at the current step start: channels and switch functions
    // (unknown at t = 0 and after a mode switch: probed forward then).
    let mut slopes_a: Option<([f64; NCH], [f64; SWITCHES])> = None;
    let mut steady = SteadyMeans::new();
    let sample_dt = opts.sample_every_s.filter(|d| *d > 0.0);
    let mut sample_index = 1u64;
    let mut next_sample = 0.0;
    if let Some(dt) = sample_dt {
        observer.sample(&obs);
        observer.sample_state(0.0, &y);
        next_sample = dt;
    }
    let mut end_reason = None;
    if graveyard && obs.perigee_radius_m >= graveyard_radius {
        end_reason = Some(EndReason::Graveyard);
    }
    let ends_now = |r: Risk| r.ends_mission() && !(r == Risk::Rupture && cut_on_rupture);
    if let Some(r) = Risk::ALL.into_iter().find(|r| ends_now(*r) && tracks.risks.get(*r).is_some()) {
        end_reason = EndReason::of_risk(r);
    }
    let stop_now = |risks: &Risks| opts.stop_at_first_of.is_some_and(|set| risks.any_in(set));
    if stop_now(&tracks.risks) {
        end_reason = end_reason.or(Some(EndReason::FirstRisk));
    }

    // The node's states weigh `node_error_weight` in the error norm while
    // every cable is taut (see `Tolerance::node_error_weight`), 1 otherwise.
    let node_weights = |modes: &Modes| {
        let mut w = State::from_element(1.0);
        if modes.cables().iter().all(|&taut| taut) {
            for wi in w.iter_mut().take(crate::model::idx::PD + 3).skip(crate::model::idx::P) {
                *wi = tol.node_error_weight;
            }
        }
        w
    };
    st.stepper.set_error_weights(Some(node_weights(&modes)));
    let mut rhs = Frozen { model: &model, modes, jac: Default::default(), end: None, drift_evals: 0 };

    let fail = |t: f64, msg: String, y: &State| NumericalFailure { t_s: t, message: msg, state: state_summary(y) };

    while end_reason.is_none() && t < t_end {
        let remaining = t_end - t;
        if remaining <= 4.0 * f64::EPSILON * t_end {
            break;
        }
        st.h = st.h.min(tol.max_step_s).min(remaining);
        let h_min = 1e-13 * t.abs().max(1.0);
        // A profile piece shorter than the smallest step (a 1e-300 s ramp)
        // is a jump: passed over, as at any breakpoint the step restarts.
        if model.thrust.piece_end(modes.piece) - t < h_min {
            while model.thrust.piece_end(modes.piece) - t < h_min {
                modes.piece += 1;
            }
            rhs.modes = modes;
            st.stepper.reset();
            slopes_a = None;
            sw_a = model.switch_values_in(&model.kinematics(t, &y, Some(&modes)), &modes);
        }
        // A thrust profile's breakpoint ends the step exactly (the profile
        // is one smooth formula per piece, like a cable's mode).
        let piece_end = model.thrust.piece_end(modes.piece);
        let at_break = t + st.h >= piece_end;
        if at_break {
            st.h = piece_end - t;
        }
        if st.h < h_min {
            return Err(fail(t, format!("step size underflow (h = {:.3e} s)", st.h), &y).into());
        }
        if st.stepper.counters().steps >= tol.max_steps {
            return Err(fail(t, format!("more than tolerance.max_steps = {} steps", tol.max_steps), &y).into());
        }
        let y1 = match st.step(&mut rhs, t, &y, &mut dense) {
            Step::Rejected => continue,
            Step::Accepted(y1) => y1,
        };
        if !y1.as_slice().iter().all(|x| x.is_finite()) {
            return Err(fail(t, "state became non-finite".into(), &y).into());
        }
        let t1 = if at_break { piece_end } else { t + st.h };
        let ev_tol = 1e-12_f64.max(8.0 * f64::EPSILON * t1.abs());
        let mut probe =
            DenseProbe { model: &model, dense: &dense, theta_raw, theta_u, evals: 0, cut: tracks.cut, modes };

        // Slopes at the step start, probed forward where not carried over
        // (and probed again inside a segment that an event shortens).
        let forward = slopes_a.is_none();
        let start_slopes = |probe: &mut DenseProbe<'_, S::Dense>, tc: f64| {
            let d = slope_offset(t, tc);
            let (kin, o) = probe.point(t + d);
            (slopes(&va, &events::values(&o), d), slopes(&sw_a, &model.switch_values_in(&kin, &modes), d))
        };
        let (mut da, dsw_a) = match slopes_a {
            Some(s) => s,
            None => start_slopes(&mut probe, t1),
        };
        let (kin1, obs1, raw1) = match rhs.kept(t1, &y1) {
            Some(kin) => probe.point_kin(t1, kin.clone()),
            None => probe.point_raw(t1, &y1),
        };
        let d1 = slope_offset(t, t1);
        let (kin_p, obs_p) = probe.point(t1 - d1);
        let sw1 = model.switch_values_in(&kin1, &modes);
        let dsw1 = slopes(&model.switch_values_in(&kin_p, &modes), &sw1, d1);

        // 1. Cable switches, and the controller's and the thrust's limits.
        let mut t_cut = t1;
        let mut cut = if at_break { Some(Cut::Switch) } else { None };
        let mut switch_evals = 0u64;
        for &c in model.active_switches.iter().filter(|c| **c >= CABLES || !tracks.cut[**c]) {
            let mut g = |s: f64| {
                switch_evals += 1;
                model.switch_value_in(c, &model.kinematics(s, &dense.eval(s), Some(&modes)), &modes)
            };
            let excursion = model.switch_excursion(c, EXCURSION_M);
            let found =
                cable_switch(&mut g, modes[c], (t, t1), (sw_a[c], sw1[c]), (dsw_a[c], dsw1[c]), ev_tol, excursion);
            if let Some(ts) = found {
                if ts < t_cut {
                    t_cut = ts;
                    cut = Some(Cut::Switch);
                }
            }
        }
        // 2. End conditions: the graveyard...
        if graveyard {
            let rp = |s: f64, yy: &State| {
                let kin = model.kinematics(s, yy, Some(&modes));
                let (a, e) = crate::model::osculating_a_e(model.params.mu_m3_s2, &kin.r, &kin.r_dot);
                a * (1.0 - e) - graveyard_radius
            };
            let g1 = rp(t1, &y1);
            if g1 >= 0.0 {
                let g0 = rp(t, &y);
                let tg = brent_root(|s| rp(s, &dense.eval(s)), t, t1, g0, g1, ev_tol);
                if tg <= t_cut {
                    t_cut = tg;
                    cut = Some(Cut::End(EndReason::Graveyard));
                }
            }
        }
        // The segment [t, t_cut] with its end point and slopes.
        // (The kinematics at a cut end; at t1 they are kin1.)
        let at_end = |probe: &mut DenseProbe<'_, S::Dense>, tc: f64| {
            if tc < t1 {
                let ye = dense.eval(tc);
                let (kin, o, raw) = probe.point_raw(tc, &ye);
                let d = slope_offset(t, tc);
                let (_, op) = probe.point(tc - d);
                let vb = events::values(&o);
                let db = slopes(&events::values(&op), &vb, d);
                (ye, Some(kin), o, raw, vb, db)
            } else {
                let vb = events::values(&obs1);
                let db = slopes(&events::values(&obs_p), &vb, d1);
                (y1, None, obs1, raw1, vb, db)
            }
        };
        let (mut y_end, mut kin_cut, mut obs_end, mut raw_end, vb, db) = at_end(&mut probe, t_cut);
        if forward && t_cut < t1 {
            da = start_slopes(&mut probe, t_cut).0;
        }
        let mut seg = Segment { a: t, b: t_cut, va, da, vb, db };
        // ... and the mission-ending risks, which end the run where they
        // first cross (a rupture cuts its cable instead with
        // `after_rupture: "cut"`).
        let mut cache = [None; NCH];
        let mut event_risk = None;
        if let Some((tm, r, k)) = tracks.cutting_event(&seg, &mut probe, &mut cache) {
            let tie = tm >= t_cut;
            if !tie {
                t_cut = tm;
                let e = at_end(&mut probe, tm);
                (y_end, kin_cut, obs_end, raw_end) = (e.0, e.1, e.2, e.3);
                if forward {
                    da = start_slopes(&mut probe, tm).0;
                }
                seg = Segment { a: t, b: tm, va, da, vb: e.4, db: e.5 };
                cache = [None; NCH];
            }
            event_risk = Some(r);
            let this = match cable_of(k) {
                Some(c) if r == Risk::Rupture && cut_on_rupture => Cut::Sever(c),
                _ => Cut::End(EndReason::of_risk(r).expect("mission-ending")),
            };
            // At a tie an end (the graveyard) stays an end.
            if !(tie && matches!(cut, Some(Cut::End(_))) && matches!(this, Cut::Sever(_))) {
                cut = Some(this);
            }
        }

        // 3. Channels: extremes, risk crossings, slack episodes.
        tracks.commit(&seg, &mut probe, &cache);
        if let Some(r) = event_risk {
            // The cut is the crossing itself, located to the event tolerance.
            if tracks.risks.get(r).is_none() {
                tracks.risks.set(r, Some(t_cut));
            }
        }

        // 4. Steady means, with the window start pinned exactly when known.
        let tether_cut = tracks.cut[0];
        // (A cut tether carries nothing and has no length of its own.)
        let tether = |s: f64| {
            let (t, dl) = model.tether_tension_elongation(&dense.eval(s));
            if tether_cut {
                (0.0, 0.0)
            } else {
                (t, dl)
            }
        };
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
                let mut o = model.observe(next_sample, &dense.eval(next_sample));
                o.theta_rad = theta_u + wrap_pi(o.theta_rad - theta_raw);
                mask_cut(&mut o, &tracks.cut);
                observer.sample(&o);
                observer.sample_state(next_sample, &dense.eval(next_sample));
                sample_index += 1;
                next_sample = sample_index as f64 * dt;
            }
        }

        // Advance.
        evals += probe.evals + switch_evals;
        let kin_end = kin_cut.as_ref().unwrap_or(&kin1);
        t = t_cut;
        y = y_end;
        theta_raw = raw_end;
        theta_u = obs_end.theta_rad;
        obs = obs_end;
        va = seg.vb;
        sw_a = model.switch_values_in(kin_end, &modes);
        slopes_a = None;
        st.h = st.h_next;
        match cut {
            None => {
                // The slope at the end from the probe serves the next start.
                slopes_a = Some((seg.db, dsw1));
            }
            Some(Cut::Switch | Cut::Sever(_)) => {
                st.stepper.reset();
                mode_switches += 1;
                if let Some(Cut::Sever(c)) = cut {
                    tracks.sever(c, t);
                    // From here on the cut cable carries nothing.
                    mask_cut(&mut obs, &tracks.cut);
                    va = events::values(&obs);
                }
                // The modes that hold from t on: the physical state (at a
                // profile breakpoint the next piece's thrust).
                let kin_now = model.kinematics(t, &y, None);
                let mut new = model.modes_after(t, &kin_now, &modes);
                for c in 0..CABLES {
                    new[c] &= !tracks.cut[c];
                }
                for c in 0..CABLES {
                    if new[c] && !modes[c] {
                        tracks.slack[c].retaut(kin_end.cables[c].spring_damper);
                    }
                }
                modes = new;
                rhs.modes = modes;
                // (The kinematics do not depend on the cable modes: the
                // physical ones give the next start's switching values,
                // taken in the new modes.)
                sw_a = model.switch_values_in(&kin_now, &modes);
                st.stepper.set_error_weights(Some(node_weights(&modes)));
                // Chatter: the 1 kg node between stiff, damped bridles can
                // bounce thousands of times in milliseconds and settle (a
                // result, if a slow one); a cable hovering at its switch
                // can also switch without end. Stalled: 10 000 switches
                // within CHATTER_SPAN_S of simulated time; and a run makes at
                // most MAX_MODE_SWITCHES.
                if t - chatter.0 > CHATTER_SPAN_S {
                    chatter = (t, 0);
                }
                chatter.1 += 1;
                if chatter.1 > 10_000 {
                    return Err(fail(
                        t,
                        format!("cable modes chatter: 10000 switches in {:.3e} s of simulated time", t - chatter.0),
                        &y,
                    )
                    .into());
                }
                if mode_switches > MAX_MODE_SWITCHES {
                    return Err(fail(t, format!("more than {MAX_MODE_SWITCHES} cable switches"), &y).into());
                }
            }
            Some(Cut::End(r)) => end_reason = Some(r),
        }
        if stop_now(&tracks.risks) {
            end_reason = end_reason.or(Some(EndReason::FirstRisk));
        }
    }

    if sample_dt.is_some() {
        observer.sample(&obs);
        observer.sample_state(t, &y);
    }
    tracks.finish(t);
    let (steady_t, steady_dl) = steady.means(t);
    let counters = st.stepper.counters();
    let b = &tracks.best;
    let bridle_slack = events::worst_of(&tracks.slack[1..]);
    Ok(Metrics {
        end_reason: end_reason.unwrap_or(EndReason::Duration),
        tether_tension_max_n: b[ch::TETHER_T],
        tether_tension_min_n: -b[ch::TETHER_T_NEG],
        bridle_tension_max_n: std::array::from_fn(|j| b[ch::BRIDLE_T + j]),
        steady_tension_n: steady_t,
        steady_elongation_m: steady_dl,
        distance_min_m: -b[ch::DIST_NEG],
        psi1_max_deg: b[ch::PSI1],
        psi2_max_deg: b[ch::PSI2],
        tug_euler_max_abs_deg: std::array::from_fn(|i| b[ch::TUG_EULER + 2 * i].max(b[ch::TUG_EULER + 2 * i + 1])),
        target_euler_max_abs_deg: std::array::from_fn(|i| {
            b[ch::TARGET_EULER + 2 * i].max(b[ch::TARGET_EULER + 2 * i + 1])
        }),
        theta_min_deg: -b[ch::THETA_NEG],
        theta_max_deg: b[ch::THETA],
        phi_min_deg: -b[ch::PHI_NEG],
        phi_max_deg: b[ch::PHI],
        tether_slack: tracks.slack[0].summary,
        bridle_slack,
        risks: tracks.risks,
        final_state: Final {
            t_s: t,
            tug_mass_kg: obs.tug_mass_kg,
            fuel_used_kg: scenario.params.tug_mass_kg - obs.tug_mass_kg,
            a_m: obs.a_m,
            e: obs.e,
            perigee_radius_m: obs.perigee_radius_m,
            reached_graveyard: end_reason == Some(EndReason::Graveyard),
        },
        solver: SolverStats {
            steps: counters.steps,
            rejected: counters.rejected,
            rhs_evaluations: counters.rhs_evaluations + rhs.drift_evals,
            jacobians: counters.jacobians,
            mode_switches,
            event_evaluations: evals,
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
