//! The thrust: magnitude (profile, length-rate feedback, bounds), direction,
//! mass flow (eq. (13)), and its block of the Jacobian. The design and the
//! closed forms are in [`crate::control`].

use nalgebra::{Matrix3, Vector3};

use crate::control::{Control, Schedule, ThrustDirection, ThrustFeedback};
use crate::frames::{dcm_nh, skew};
use crate::params::Params;

/// The thrust of the tug, as the scenario sets it.
#[derive(Debug, Clone)]
pub struct Thrust {
    /// F0 = `thrust_n`.
    pub f0: f64,
    pub schedule: Schedule,
    pub feedback: Option<ThrustFeedback>,
    pub direction: ThrustDirection,
    /// |ṁ1| per newton, 1/(Isp·g_e).
    pub mass_flow_per_n: f64,
    /// Constant F0 along ŷ_H: the paper's thrust, computed as it always was.
    plain: bool,
}

/// The thrust at one instant.
#[derive(Debug, Clone, Copy, Default)]
pub struct ThrustState {
    /// F0·s(t) − g·l̇, before the bounds.
    pub command: f64,
    /// The magnitude applied (N).
    pub magnitude: f64,
    /// ∂magnitude/∂t at fixed state (F0·ds/dt, zero when held at a bound).
    pub magnitude_dt: f64,
    /// The feedback acts (not held at a bound): ∂magnitude/∂l̇ = −g.
    pub feedback_free: bool,
}

impl Thrust {
    pub fn new(thrust_n: f64, control: &Control, p: &Params, mass_flow_per_n: f64) -> Self {
        let schedule = Schedule::new(&control.thrust_profile, p);
        let plain = schedule.is_constant()
            && control.thrust_feedback.is_none()
            && control.thrust_direction == ThrustDirection::Orbital;
        Self {
            f0: thrust_n,
            plain: plain && schedule.eval(0, 0.0) == (1.0, 0.0),
            schedule,
            feedback: control.thrust_feedback.clone(),
            direction: control.thrust_direction,
            mass_flow_per_n,
        }
    }

    /// The magnitude on profile piece `piece` at time t for tether length
    /// rate `l_dot`; `bounds` = (held at max, held at min) as frozen for a
    /// step, or None for the physical clamp.
    #[inline]
    pub fn state(&self, t: f64, piece: usize, l_dot: f64, bounds: Option<(bool, bool)>) -> ThrustState {
        if self.plain {
            return ThrustState { command: self.f0, magnitude: self.f0, magnitude_dt: 0.0, feedback_free: false };
        }
        self.shaped_state(t, piece, l_dot, bounds)
    }

    /// [`Thrust::state`] off the paper's constant thrust (kept out of line:
    /// the plain case is the right-hand side's hot path).
    #[inline(never)]
    fn shaped_state(&self, t: f64, piece: usize, l_dot: f64, bounds: Option<(bool, bool)>) -> ThrustState {
        let (s, ds) = self.schedule.eval(piece, t);
        let base = self.f0 * s;
        match &self.feedback {
            None => ThrustState { command: base, magnitude: base, magnitude_dt: self.f0 * ds, feedback_free: false },
            Some(fb) => {
                let command = base - fb.damping_n_s_m * l_dot;
                let (hi, lo) = bounds.unwrap_or((command > fb.max_n, command < fb.min_n));
                let held = if hi {
                    Some(fb.max_n)
                } else if lo {
                    Some(fb.min_n)
                } else {
                    None
                };
                match held {
                    Some(m) => ThrustState { command, magnitude: m, magnitude_dt: 0.0, feedback_free: false },
                    None => {
                        ThrustState { command, magnitude: command, magnitude_dt: self.f0 * ds, feedback_free: true }
                    }
                }
            }
        }
    }

    /// The unit direction of the thrust (N): ŷ of H from the centroid's r
    /// and ṙ, or the tug's body +y axis.
    pub fn direction(&self, r: &Vector3<f64>, r_dot: &Vector3<f64>, dcm_n_b1: &Matrix3<f64>) -> Vector3<f64> {
        match self.direction {
            ThrustDirection::Orbital => dcm_nh(r, r_dot).column(1).into_owned(),
            ThrustDirection::TugBody => dcm_n_b1.column(1).into_owned(),
        }
    }

    /// ∂(F ê)/∂q1 for a thrust fixed in the tug's body: −F C1 [ŷ]× Ξ1 is
    /// returned as the 3×3 factor −F C1 [ŷ]× (Ξ1 applied by the caller);
    /// None for the orbital direction (whose dependence on r and ṙ, of
    /// order F/(m·|r|), is left out of the Jacobian).
    pub fn attitude_block(&self, magnitude: f64, dcm_n_b1: &Matrix3<f64>) -> Option<Matrix3<f64>> {
        match self.direction {
            ThrustDirection::Orbital => None,
            ThrustDirection::TugBody => Some(-magnitude * dcm_n_b1 * skew(&Vector3::y())),
        }
    }

    /// The breakpoint that ends profile piece `piece` (+∞ after the last).
    pub fn piece_end(&self, piece: usize) -> f64 {
        self.schedule.end_of(piece)
    }

    /// The profile piece at t.
    pub fn piece_at(&self, t: f64) -> usize {
        self.schedule.piece_at(t)
    }

    /// True when the right-hand side depends on time explicitly.
    pub fn time_dependent(&self) -> bool {
        !self.schedule.is_constant()
    }
}
