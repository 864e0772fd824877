//! The step's machinery: the right-hand side with the cable modes frozen
//! (and its Jacobian, with the kinematics kept at the last step's end), the
//! stepper with its step-size controller, and the probe that evaluates the
//! observables on a step's dense output.

use crate::events;
use crate::frames::wrap_pi;
use crate::integrator::{Controller, DenseOutput, Rhs, Stepper};
use crate::model::{Kinematics, Model, Modes, Observables, State, CABLES};

use super::tracks::mask_cut;

/// The model's right-hand side with the cable modes frozen for a step, and
/// its Jacobian for the linearly implicit methods.
///
/// The kinematics at the last accepted step's end are kept: the next
/// step's Jacobian and the driver's events at that end use them (two
/// kinematics evaluations per step fewer, the same numbers).
pub(super) struct Frozen<'a> {
    pub(super) model: &'a Model,
    pub(super) modes: Modes,
    pub(super) jac: crate::model::FullJacobian,
    pub(super) end: Option<End1>,
    /// Right-hand-side evaluations of the orbit drift (one per Jacobian).
    pub(super) drift_evals: u64,
}

/// The kinematics at (t, y) in `modes`.
pub(super) struct End1 {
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
    pub(super) fn kept(&self, t: f64, y: &State) -> Option<&Kinematics> {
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

/// What one step attempt gave.
#[allow(clippy::large_enum_variant)] // one value per attempt, never stored
pub(super) enum Step {
    Rejected,
    /// Accepted: the state at its end; the dense output is filled.
    Accepted(State),
}

/// The stepper with its step-size controller: takes a step and says what
/// happened.
pub(super) struct Stepping<S> {
    pub(super) stepper: S,
    pub(super) ctl: Controller,
    pub(super) h: f64,
    pub(super) h_next: f64,
}

impl<S: Stepper<{ crate::model::N }>> Stepping<S> {
    pub(super) fn step(&mut self, rhs: &mut Frozen<'_>, t: f64, y: &State, dense: &mut S::Dense) -> Step {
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
pub(super) struct DenseProbe<'a, D> {
    pub(super) model: &'a Model,
    pub(super) dense: &'a D,
    pub(super) theta_raw: f64,
    pub(super) theta_u: f64,
    pub(super) evals: u64,
    pub(super) cut: [bool; CABLES],
    /// The step's frozen modes (thrust bounds, torque limits, profile piece).
    pub(super) modes: Modes,
}

impl<D: DenseOutput<{ crate::model::N }>> DenseProbe<'_, D> {
    fn unwrap(&self, o: &mut Observables) {
        o.theta_rad = self.theta_u + wrap_pi(o.theta_rad - self.theta_raw);
    }

    /// Kinematics, observables (θ unwrapped) and the wrapped θ at (s, y).
    pub(super) fn point_raw(&mut self, s: f64, y: &State) -> (Kinematics, Observables, f64) {
        let kin = self.model.kinematics(s, y, Some(&self.modes));
        self.point_kin(s, kin)
    }

    /// [`DenseProbe::point_raw`] from the kinematics at s, already computed.
    pub(super) fn point_kin(&mut self, s: f64, kin: Kinematics) -> (Kinematics, Observables, f64) {
        self.evals += 1;
        let mut o = self.model.observe_with(s, &kin);
        let raw = o.theta_rad;
        self.unwrap(&mut o);
        mask_cut(&mut o, &self.cut);
        (kin, o, raw)
    }

    pub(super) fn point_of(&mut self, s: f64, y: &State) -> (Kinematics, Observables) {
        let (kin, o, _) = self.point_raw(s, y);
        (kin, o)
    }

    pub(super) fn point(&mut self, s: f64) -> (Kinematics, Observables) {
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
pub(super) fn slope_offset(a: f64, b: f64) -> f64 {
    let d = 1e-4 * (b - a);
    if d > 64.0 * f64::EPSILON * b.abs().max(1.0) {
        d
    } else {
        0.5 * (b - a)
    }
}

pub(super) fn slopes<const M: usize>(lo: &[f64; M], hi: &[f64; M], dt: f64) -> [f64; M] {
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
