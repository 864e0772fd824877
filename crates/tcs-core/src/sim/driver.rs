//! The step loop: one [`Driver`] per run, which takes steps, walks the
//! event table on each accepted one and assembles the metrics at the end.
//!
//! Each accepted step [t, t1] goes through four named parts, in the order
//! in which they can shorten it (see the module doc of [`crate::sim`]):
//! [`Driver::attempt`] (the step itself and the ways a run gives up),
//! [`Driver::switch_cut`] and [`Driver::graveyard_cut`] (the events that
//! end the step early), [`Driver::walk`] (the segment up to the cut, the
//! mission-ending risks on it, then the channels, the steady means and the
//! samples), and [`Driver::advance`] (the next step's start, and the new
//! modes after a cut). [`Driver::metrics`] turns the tracks into
//! [`Metrics`].

use super::probe::{slope_offset, slopes, DenseProbe, Frozen, Step, Stepping};
use super::steady::SteadyMeans;
use super::tracks::{cable_of, levels, mask_cut, Tracks};
use super::{state_summary, Observer, RunOptions, CHATTER_SPAN_S, EXCURSION_M, MAX_MODE_SWITCHES};
use crate::error::{FailureKind, NumericalFailure};
use crate::events::{self, interior_extremum, Feeds, Segment, NCH};
use crate::frames::wrap_pi;
use crate::integrator::{brent_max, brent_root, Controller, DenseOutput, Stepper};
use crate::metrics::{EndReason, Final, Metrics, Risk, SolverStats};
use crate::model::{Kinematics, Model, Modes, Observables, State, CABLES, N, SWITCHES};
use crate::scenario::{AfterRupture, End, Scenario};

/// The tug's mass is exhausted below this fraction of its initial mass:
/// the model has no dry mass, and as m1 → 0 the thrust's acceleration
/// F/m1 drives the step to underflow (5 kg at 10 N: h = 1e-10 s at
/// m1 = 1e-12 kg).
const MASS_EXHAUSTED: f64 = 1e-6;

/// What cut a step short.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cut {
    Switch,
    /// A rupture with `after_rupture: "cut"`: this cable is cut.
    Sever(usize),
    End(EndReason),
}

/// What one trip round the step loop gave.
#[allow(clippy::large_enum_variant)] // one value per attempt, never stored
enum Attempt {
    /// Nothing left to integrate (the end is within rounding).
    Finished,
    Rejected,
    /// Accepted up to `t1` (a thrust breakpoint exactly when `at_break`).
    Accepted {
        y1: State,
        t1: f64,
        at_break: bool,
    },
}

/// Requested output samples: every `dt` seconds, the next at `next`.
struct Sampling {
    dt: Option<f64>,
    index: u64,
    next: f64,
}

/// The end of a segment [t, tc]: state, kinematics (`None` at the step's
/// own end, whose kinematics the caller holds), observables, wrapped θ,
/// channel values and slopes.
struct SegmentEnd {
    y: State,
    kin: Option<Kinematics>,
    obs: Observables,
    theta_raw: f64,
    values: [f64; NCH],
    slopes: [f64; NCH],
}

/// The accepted step's end t1 as the event walk sees it.
struct StepEnd {
    t1: f64,
    y1: State,
    kin: Kinematics,
    obs: Observables,
    theta_raw: f64,
    /// The observables just before t1 (the slopes' probe).
    obs_probe: Observables,
    probe_dt: f64,
    /// Switching values and their slopes at t1.
    sw: [f64; SWITCHES],
    dsw: [f64; SWITCHES],
}

/// One run's driver state between steps.
pub(super) struct Driver<'m, S: Stepper<N>> {
    model: &'m Model,
    scenario: &'m Scenario,
    opts: &'m RunOptions,
    t_end: f64,
    /// The graveyard radius a0 + ΔH, for a run that ends there.
    graveyard: Option<f64>,
    /// The steady means' window start, for a run of fixed duration.
    window_start: Option<f64>,
    cut_on_rupture: bool,
    st: Stepping<S>,
    dense: S::Dense,
    rhs: Frozen<'m>,
    t: f64,
    y: State,
    modes: Modes,
    obs: Observables,
    /// Unwrapped θ at the current time, and the wrapped value it came from.
    theta_raw: f64,
    theta_u: f64,
    /// Channel and switching values at the current step start, with their
    /// slopes where carried over (unknown at t = 0 and after a mode
    /// switch: probed forward then).
    va: [f64; NCH],
    sw_a: [f64; SWITCHES],
    slopes_a: Option<([f64; NCH], [f64; SWITCHES])>,
    tracks: Tracks,
    steady: SteadyMeans,
    sampling: Sampling,
    end_reason: Option<EndReason>,
    mode_switches: u64,
    /// (start of the window, switches in it) for the chatter guard.
    chatter: (f64, u32),
    evals: u64,
}

impl<'m, S: Stepper<N>> Driver<'m, S> {
    /// The state at t = 0: consistent modes, risks already present, cables
    /// already at the rupture load cut (with `after_rupture: "cut"`), the
    /// first sample.
    pub(super) fn new(
        model: &'m Model,
        scenario: &'m Scenario,
        opts: &'m RunOptions,
        stepper: S,
        observer: &mut impl Observer,
    ) -> Self {
        let tol = &scenario.tolerance;
        let t_end = scenario.t_end_s();
        let graveyard =
            (scenario.end == End::Graveyard).then_some(scenario.params.a0_m + scenario.params.graveyard_raise_m);
        let mut y = model.initial_state(scenario);
        if let Some(p) = &opts.perturb_initial_state {
            p.apply(&mut y);
        }
        let kin0 = model.kinematics(0.0, &y, None);
        let mut modes: Modes = model.consistent_modes(0.0, &kin0);
        let order = stepper.error_order();
        let st =
            Stepping { stepper, ctl: Controller::new(order), h: tol.initial_step_s.min(tol.max_step_s), h_next: 0.0 };
        let mut obs = model.observe_with(0.0, &kin0);
        let theta_raw = obs.theta_rad;
        let mut va = events::values(&obs);
        let cut_on_rupture = scenario.after_rupture == AfterRupture::Cut;
        let mut tracks = Tracks::new(levels(scenario, model), &va, cut_on_rupture);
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
        let sw_a = model.switch_values_in(&kin0, &modes);
        let dt = opts.sample_every_s.filter(|d| *d > 0.0);
        let mut sampling = Sampling { dt, index: 1, next: 0.0 };
        if let Some(dt) = dt {
            observer.sample(&obs);
            observer.sample_state(0.0, &y);
            sampling.next = dt;
        }
        let rhs = Frozen { model, modes, jac: Default::default(), end: None, drift_evals: 0 };
        let mut d = Self {
            model,
            scenario,
            opts,
            t_end,
            graveyard,
            window_start: graveyard.is_none().then_some(0.9 * t_end),
            cut_on_rupture,
            st,
            dense: S::Dense::default(),
            rhs,
            t: 0.0,
            y,
            modes,
            obs,
            theta_raw,
            theta_u: theta_raw,
            va,
            sw_a,
            slopes_a: None,
            tracks,
            steady: SteadyMeans::new(),
            sampling,
            end_reason: None,
            mode_switches: 0,
            chatter: (0.0, 0),
            evals: 1,
        };
        if graveyard.is_some_and(|r| d.obs.perigee_radius_m >= r) {
            d.end_reason = Some(EndReason::Graveyard);
        }
        if let Some(r) = Risk::ALL.into_iter().find(|r| d.ends_now(*r) && d.tracks.risks.get(*r).is_some()) {
            d.end_reason = EndReason::of_risk(r);
        }
        if d.stop_now() {
            d.end_reason = d.end_reason.or(Some(EndReason::FirstRisk));
        }
        let w = d.node_weights(&d.modes);
        d.st.stepper.set_error_weights(Some(w));
        d
    }

    /// Integrates to the end (the run's duration, the graveyard or a
    /// mission-ending risk) and gives the metrics.
    pub(super) fn run(mut self, observer: &mut impl Observer) -> Result<Metrics, NumericalFailure> {
        while self.end_reason.is_none() && self.t < self.t_end {
            match self.attempt()? {
                Attempt::Finished => break,
                Attempt::Rejected => continue,
                Attempt::Accepted { y1, t1, at_break } => self.walk(y1, t1, at_break, observer)?,
            }
        }
        if self.sampling.dt.is_some() {
            observer.sample(&self.obs);
            observer.sample_state(self.t, &self.y);
        }
        Ok(self.metrics())
    }

    /// A mission-ending risk ends the run where it occurs (a rupture with
    /// `after_rupture: "cut"` cuts its cable instead).
    fn ends_now(&self, r: Risk) -> bool {
        r.ends_mission() && !(r == Risk::Rupture && self.cut_on_rupture)
    }

    /// A classify-only run stops at its first risk of the chosen set.
    fn stop_now(&self) -> bool {
        self.opts.stop_at_first_of.is_some_and(|set| self.tracks.risks.any_in(set))
    }

    /// The node's states weigh `node_error_weight` in the error norm while
    /// every cable is taut (see `Tolerance::node_error_weight`), 1 otherwise.
    fn node_weights(&self, modes: &Modes) -> State {
        let mut w = State::from_element(1.0);
        if modes.cables().iter().all(|&taut| taut) {
            for wi in w.iter_mut().take(crate::model::idx::PD + 3).skip(crate::model::idx::P) {
                *wi = self.scenario.tolerance.node_error_weight;
            }
        }
        w
    }

    fn fail(&self, kind: FailureKind) -> NumericalFailure {
        NumericalFailure { t_s: self.t, kind, state: state_summary(&self.y) }
    }

    /// One step attempt from the current state: the step size bounded by
    /// the end, `max_step_s` and the thrust profile's next breakpoint (a
    /// piece shorter than the smallest step is passed over), and the ways
    /// a run gives up (step underflow, the step limit, a non-finite state,
    /// the tug's mass exhausted).
    fn attempt(&mut self) -> Result<Attempt, NumericalFailure> {
        let (model, tol, t) = (self.model, &self.scenario.tolerance, self.t);
        let remaining = self.t_end - t;
        if remaining <= 4.0 * f64::EPSILON * self.t_end {
            return Ok(Attempt::Finished);
        }
        self.st.h = self.st.h.min(tol.max_step_s).min(remaining);
        let h_min = 1e-13 * t.abs().max(1.0);
        // A profile piece shorter than the smallest step (a 1e-300 s ramp)
        // is a jump: passed over, as at any breakpoint the step restarts.
        if model.thrust.piece_end(self.modes.piece) - t < h_min {
            while model.thrust.piece_end(self.modes.piece) - t < h_min {
                self.modes.piece += 1;
            }
            self.rhs.modes = self.modes;
            self.st.stepper.reset();
            self.slopes_a = None;
            self.sw_a = model.switch_values_in(&model.kinematics(t, &self.y, Some(&self.modes)), &self.modes);
        }
        // A thrust profile's breakpoint ends the step exactly (the profile
        // is one smooth formula per piece, like a cable's mode).
        let piece_end = model.thrust.piece_end(self.modes.piece);
        let at_break = t + self.st.h >= piece_end;
        if at_break {
            self.st.h = piece_end - t;
        }
        if self.st.h < h_min {
            return Err(self.fail(FailureKind::StepUnderflow { h_s: self.st.h }));
        }
        if self.st.stepper.counters().steps >= tol.max_steps {
            return Err(self.fail(FailureKind::StepLimit { max_steps: tol.max_steps }));
        }
        let y1 = match self.st.step(&mut self.rhs, t, &self.y, &mut self.dense) {
            Step::Rejected => return Ok(Attempt::Rejected),
            Step::Accepted(y1) => y1,
        };
        if !y1.as_slice().iter().all(|x| x.is_finite()) {
            return Err(self.fail(FailureKind::NonFinite));
        }
        if y1[crate::model::idx::M1] <= MASS_EXHAUSTED * self.scenario.params.tug_mass_kg {
            return Err(self.fail(FailureKind::MassExhausted));
        }
        let t1 = if at_break { piece_end } else { t + self.st.h };
        Ok(Attempt::Accepted { y1, t1, at_break })
    }

    /// The step's end as the walk sees it: the kinematics there (kept from
    /// the stepper's last evaluation where it can), and a probe just
    /// before it for the slopes of the channels and the switches.
    fn step_end(&self, probe: &mut DenseProbe<'_, S::Dense>, y1: State, t1: f64) -> StepEnd {
        let (model, modes) = (self.model, &self.modes);
        let (kin, obs, theta_raw) = match self.rhs.kept(t1, &y1) {
            Some(kin) => probe.point_kin(t1, kin.clone()),
            None => probe.point_raw(t1, &y1),
        };
        let probe_dt = slope_offset(self.t, t1);
        let (kin_p, obs_probe) = probe.point(t1 - probe_dt);
        let sw = model.switch_values_in(&kin, modes);
        let dsw = slopes(&model.switch_values_in(&kin_p, modes), &sw, probe_dt);
        StepEnd { t1, y1, kin, obs, theta_raw, obs_probe, probe_dt, sw, dsw }
    }

    /// Cut 1 of a step: cable switches, and the controller's and the thrust's limits: the
    /// first point in [t, t1] where a switching function leaves its mode's
    /// sign, with the evaluations it took.
    fn switch_cut(&self, end: &StepEnd, dsw_a: &[f64; SWITCHES], ev_tol: f64) -> (Option<f64>, u64) {
        let (model, modes, dense) = (self.model, &self.modes, &self.dense);
        let mut first: Option<f64> = None;
        let mut switch_evals = 0u64;
        for &c in model.active_switches.iter().filter(|c| **c >= CABLES || !self.tracks.cut[**c]) {
            let mut g = |s: f64| {
                switch_evals += 1;
                model.switch_value_in(c, &model.kinematics(s, &dense.eval(s), Some(modes)), modes)
            };
            let excursion = model.switch_excursion(c, EXCURSION_M);
            let (a, b) = ((self.sw_a[c], end.sw[c]), (dsw_a[c], end.dsw[c]));
            if let Some(ts) = cable_switch(&mut g, modes[c], (self.t, end.t1), a, b, ev_tol, excursion) {
                if first.is_none_or(|f| ts < f) {
                    first = Some(ts);
                }
            }
        }
        (first, switch_evals)
    }

    /// Cut 2 of a step: the graveyard condition a(1 − e) ≥ a0 + ΔH, located on the step.
    fn graveyard_cut(&self, end: &StepEnd, ev_tol: f64) -> Option<f64> {
        let radius = self.graveyard?;
        let (model, modes, dense) = (self.model, &self.modes, &self.dense);
        let rp = |s: f64, yy: &State| {
            let kin = model.kinematics(s, yy, Some(modes));
            let (a, e) = crate::model::osculating_a_e(model.params.mu_m3_s2, &kin.r, &kin.r_dot);
            a * (1.0 - e) - radius
        };
        let g1 = rp(end.t1, &end.y1);
        (g1 >= 0.0).then(|| brent_root(|s| rp(s, &dense.eval(s)), self.t, end.t1, rp(self.t, &self.y), g1, ev_tol))
    }

    /// Cut 3 of a step: the tug's mass m1 down to its dry mass, located on
    /// the step (m1 falls monotonically: the mass flow is |F|/(Isp·g), eq.
    /// (13)).
    fn propellant_cut(&self, end: &StepEnd, ev_tol: f64) -> Option<f64> {
        let dry = self.scenario.params.dry_mass_kg();
        let m1 = |yy: &State| yy[crate::model::idx::M1] - dry;
        let g1 = m1(&end.y1);
        (g1 <= 0.0).then(|| brent_root(|s| m1(&self.dense.eval(s)), self.t, end.t1, m1(&self.y), g1, ev_tol))
    }

    /// The end of the segment [t, tc] (tc ≤ t1) with its slopes.
    fn segment_end(&self, probe: &mut DenseProbe<'_, S::Dense>, end: &StepEnd, tc: f64) -> SegmentEnd {
        if tc < end.t1 {
            let ye = self.dense.eval(tc);
            let (kin, obs, theta_raw) = probe.point_raw(tc, &ye);
            let d = slope_offset(self.t, tc);
            let (_, op) = probe.point(tc - d);
            let values = events::values(&obs);
            let slopes = slopes(&events::values(&op), &values, d);
            SegmentEnd { y: ye, kin: Some(kin), obs, theta_raw, values, slopes }
        } else {
            let values = events::values(&end.obs);
            let slopes = slopes(&events::values(&end.obs_probe), &values, end.probe_dt);
            SegmentEnd { y: end.y1, kin: None, obs: end.obs, theta_raw: end.theta_raw, values, slopes }
        }
    }

    /// Slopes at the step start, probed forward over the segment [t, tc].
    fn start_slopes(&self, probe: &mut DenseProbe<'_, S::Dense>, tc: f64) -> ([f64; NCH], [f64; SWITCHES]) {
        let (t, model, modes) = (self.t, self.model, &self.modes);
        let d = slope_offset(t, tc);
        let (kin, o) = probe.point(t + d);
        (slopes(&self.va, &events::values(&o), d), slopes(&self.sw_a, &model.switch_values_in(&kin, modes), d))
    }

    /// The event walk of one accepted step: where it is cut (a cable
    /// switch, the graveyard, a mission-ending risk, a rupture that cuts a
    /// cable), then the channels, the steady means and the samples on the
    /// segment up to the cut, and the next step's start.
    fn walk(
        &mut self,
        y1: State,
        t1: f64,
        at_break: bool,
        observer: &mut impl Observer,
    ) -> Result<(), NumericalFailure> {
        let t = self.t;
        let ev_tol = 1e-12_f64.max(8.0 * f64::EPSILON * t1.abs());
        let mut probe = DenseProbe {
            model: self.model,
            dense: &self.dense,
            theta_raw: self.theta_raw,
            theta_u: self.theta_u,
            evals: 0,
            cut: self.tracks.cut,
            modes: self.modes,
        };
        // Slopes at the step start, probed forward where not carried over
        // (and probed again inside a segment that an event shortens).
        let forward = self.slopes_a.is_none();
        let (mut da, dsw_a) = match self.slopes_a {
            Some(s) => s,
            None => self.start_slopes(&mut probe, t1),
        };
        let end = self.step_end(&mut probe, y1, t1);

        let mut t_cut = t1;
        let mut cut = at_break.then_some(Cut::Switch);
        let (switch_at, switch_evals) = self.switch_cut(&end, &dsw_a, ev_tol);
        if let Some(ts) = switch_at.filter(|ts| *ts < t_cut) {
            t_cut = ts;
            cut = Some(Cut::Switch);
        }
        if let Some(tg) = self.graveyard_cut(&end, ev_tol).filter(|tg| *tg <= t_cut) {
            t_cut = tg;
            cut = Some(Cut::End(EndReason::Graveyard));
        }
        if let Some(tp) = self.propellant_cut(&end, ev_tol).filter(|tp| *tp < t_cut) {
            t_cut = tp;
            cut = Some(Cut::End(EndReason::PropellantExhausted));
        }
        let mut seg_end = self.segment_end(&mut probe, &end, t_cut);
        if forward && t_cut < t1 {
            da = self.start_slopes(&mut probe, t_cut).0;
        }
        let mut seg = Segment { a: t, b: t_cut, va: self.va, da, vb: seg_end.values, db: seg_end.slopes };
        // 3. The mission-ending risks, which end the run where they first
        // cross (a rupture cuts its cable instead with `after_rupture: "cut"`).
        let mut cache = [None; NCH];
        let mut event_risk = None;
        if let Some((tm, r, k)) = self.tracks.cutting_event(&seg, &mut probe, &mut cache) {
            let tie = tm >= t_cut;
            if !tie {
                t_cut = tm;
                seg_end = self.segment_end(&mut probe, &end, tm);
                if forward {
                    da = self.start_slopes(&mut probe, tm).0;
                }
                seg = Segment { a: t, b: tm, va: self.va, da, vb: seg_end.values, db: seg_end.slopes };
                cache = [None; NCH];
            }
            event_risk = Some(r);
            let this = match cable_of(k) {
                Some(c) if r == Risk::Rupture && self.cut_on_rupture => Cut::Sever(c),
                _ => Cut::End(EndReason::of_risk(r).expect("mission-ending")),
            };
            // At a tie an end (the graveyard) stays an end.
            if !(tie && matches!(cut, Some(Cut::End(_))) && matches!(this, Cut::Sever(_))) {
                cut = Some(this);
            }
        }

        // 4. Channels: extremes, risk crossings, slack episodes.
        self.tracks.commit(&seg, &mut probe, &cache);
        if let Some(r) = event_risk {
            // The cut is the crossing itself, located to the event tolerance.
            if self.tracks.risks.get(r).is_none() {
                self.tracks.risks.set(r, Some(t_cut));
            }
        }
        self.evals += probe.evals + switch_evals;
        self.integrate_steady(t_cut);
        self.emit_samples(t_cut, observer);
        let kin_end = seg_end.kin.take().unwrap_or(end.kin);
        self.advance(seg_end, &seg, end.dsw, &kin_end, cut)
    }

    /// Steady means on [t, t_cut], with the window start pinned exactly
    /// when it falls in the segment.
    fn integrate_steady(&mut self, t_cut: f64) {
        let (model, dense, t) = (self.model, &self.dense, self.t);
        // (A cut tether carries nothing and has no length of its own.)
        let tether_cut = self.tracks.cut[0];
        let tether = |s: f64| {
            let (t, dl) = model.tether_tension_elongation(&dense.eval(s));
            if tether_cut {
                (0.0, 0.0)
            } else {
                (t, dl)
            }
        };
        match self.window_start {
            Some(tw) if tw > t && tw <= t_cut => {
                self.steady.add(t, tw, tether);
                self.steady.pin(tw);
                self.steady.add(tw, t_cut, tether);
            }
            _ => self.steady.add(t, t_cut, tether),
        }
    }

    /// Samples at the requested times up to t_cut.
    fn emit_samples(&mut self, t_cut: f64, observer: &mut impl Observer) {
        let Some(dt) = self.sampling.dt else { return };
        while self.sampling.next <= t_cut && self.sampling.next < self.t_end {
            let s = self.sampling.next;
            let mut o = self.model.observe(s, &self.dense.eval(s));
            o.theta_rad = self.theta_u + wrap_pi(o.theta_rad - self.theta_raw);
            mask_cut(&mut o, &self.tracks.cut);
            observer.sample(&o);
            observer.sample_state(s, &self.dense.eval(s));
            self.sampling.index += 1;
            self.sampling.next = self.sampling.index as f64 * dt;
        }
    }

    /// The next step's start at the segment's end; after a cut, the modes
    /// that hold from there on, and the chatter guard.
    fn advance(
        &mut self,
        end: SegmentEnd,
        seg: &Segment,
        dsw1: [f64; SWITCHES],
        kin_end: &Kinematics,
        cut: Option<Cut>,
    ) -> Result<(), NumericalFailure> {
        let model = self.model;
        self.t = seg.b;
        self.y = end.y;
        self.theta_raw = end.theta_raw;
        self.theta_u = end.obs.theta_rad;
        self.obs = end.obs;
        self.va = seg.vb;
        self.sw_a = model.switch_values_in(kin_end, &self.modes);
        self.slopes_a = None;
        self.st.h = self.st.h_next;
        match cut {
            // The slope at the end from the probe serves the next start.
            None => self.slopes_a = Some((seg.db, dsw1)),
            Some(Cut::Switch | Cut::Sever(_)) => self.switch_modes(kin_end, cut)?,
            Some(Cut::End(r)) => self.end_reason = Some(r),
        }
        if self.stop_now() {
            self.end_reason = self.end_reason.or(Some(EndReason::FirstRisk));
        }
        Ok(())
    }

    /// The modes after a located switch (or a cable cut) at the current
    /// time, and the chatter guard.
    fn switch_modes(&mut self, kin_end: &Kinematics, cut: Option<Cut>) -> Result<(), NumericalFailure> {
        let (model, t) = (self.model, self.t);
        self.st.stepper.reset();
        self.mode_switches += 1;
        if let Some(Cut::Sever(c)) = cut {
            self.tracks.sever(c, t);
            // From here on the cut cable carries nothing.
            mask_cut(&mut self.obs, &self.tracks.cut);
            self.va = events::values(&self.obs);
        }
        // The modes that hold from t on: the physical state (at a profile
        // breakpoint the next piece's thrust).
        let kin_now = model.kinematics(t, &self.y, None);
        let mut new = model.modes_after(t, &kin_now, &self.modes);
        for c in 0..CABLES {
            new[c] &= !self.tracks.cut[c];
        }
        for c in 0..CABLES {
            if new[c] && !self.modes[c] {
                self.tracks.slack[c].retaut(kin_end.cables[c].spring_damper);
            }
        }
        self.modes = new;
        self.rhs.modes = new;
        // (The kinematics do not depend on the cable modes: the physical
        // ones give the next start's switching values, taken in the new
        // modes.)
        self.sw_a = model.switch_values_in(&kin_now, &new);
        let w = self.node_weights(&new);
        self.st.stepper.set_error_weights(Some(w));
        // Chatter: the 1 kg node between stiff, damped bridles can bounce
        // thousands of times in milliseconds and settle (a result, if a
        // slow one); a cable hovering at its switch can also switch without
        // end. Stalled: 10 000 switches within CHATTER_SPAN_S of simulated
        // time; and a run makes at most MAX_MODE_SWITCHES.
        if t - self.chatter.0 > CHATTER_SPAN_S {
            self.chatter = (t, 0);
        }
        self.chatter.1 += 1;
        if self.chatter.1 > 10_000 {
            return Err(self.fail(FailureKind::Chatter { switches: 10_000, span_s: t - self.chatter.0 }));
        }
        if self.mode_switches > MAX_MODE_SWITCHES {
            return Err(self.fail(FailureKind::SwitchLimit { max_switches: MAX_MODE_SWITCHES }));
        }
        Ok(())
    }

    /// The run's metrics from its tracks, at its end.
    fn metrics(mut self) -> Metrics {
        let t = self.t;
        self.tracks.finish(t);
        let (steady_t, steady_dl) = self.steady.means(t);
        let counters = self.st.stepper.counters();
        let tracks = &self.tracks;
        let b = &tracks.best;
        let obs = &self.obs;
        use events::ch;
        Metrics {
            end_reason: self.end_reason.unwrap_or(EndReason::Duration),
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
            bridle_slack: events::worst_of(&tracks.slack[1..]),
            risks: tracks.risks,
            final_state: Final {
                t_s: t,
                tug_mass_kg: obs.tug_mass_kg,
                fuel_used_kg: self.scenario.params.tug_mass_kg - obs.tug_mass_kg,
                a_m: obs.a_m,
                e: obs.e,
                perigee_radius_m: obs.perigee_radius_m,
                reached_graveyard: self.end_reason == Some(EndReason::Graveyard),
            },
            solver: SolverStats {
                steps: counters.steps,
                rejected: counters.rejected,
                rhs_evaluations: counters.rhs_evaluations + self.rhs.drift_evals,
                jacobians: counters.jacobians,
                mode_switches: self.mode_switches,
                event_evaluations: self.evals,
            },
        }
    }
}

/// Locates a cable switch on [t, t1]: a change of the sign of h from the
/// cable's mode at t1, or an interior excursion the slopes reveal that
/// passes 0 by more than `excursion_n`. Returns the first point where the
/// new mode holds.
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
        let (te, ve) = brent_max(|s| sign * g(s), t, t1, 1e-9 * (t1 - t));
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
