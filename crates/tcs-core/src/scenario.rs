//! The scenario: one run's thrust, end condition, initial deviations from the
//! reference state (Table 2), parameters, thresholds and tolerances.
//!
//! Every field is optional and defaults to the paper's reference state at
//! F = 0.5 N for 3000 s. Unknown fields are rejected by serde
//! (`deny_unknown_fields`); [`Scenario::validate`] rejects non-physical
//! values by field path. Parsing files is the caller's business.

use serde::{Deserialize, Serialize};

use crate::control::Control;
use crate::error::{InputError, Num};
use crate::params::{Params, Thresholds, Tolerance};

/// When a run stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// At `duration_s` (default 3000 s).
    #[default]
    Duration,
    /// When the centroid's osculating perigee radius reaches a0 + ΔH
    /// (Table 3); `duration_s`, when given, caps the run.
    Graveyard,
}

/// What a rupture does to a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AfterRupture {
    /// The run ends at the first rupture (mission-ending).
    #[default]
    End,
    /// The broken cable is cut (no tension from then on) and the run goes
    /// on: what the tug and the debris do after the tether breaks.
    Cut,
}

impl AfterRupture {
    fn is_end(&self) -> bool {
        *self == AfterRupture::End
    }
}

/// Initial deviations from the reference state (docs/model.md,
/// "How deviations build the initial state"). Rates are relative to H, in
/// the body's own frame; Euler angles are 3-1-2 `[α, β, γ]` relative to H.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Deviation {
    pub target_rate_deg_s: [f64; 3],
    pub tug_rate_deg_s: [f64; 3],
    pub target_euler_deg: [f64; 3],
    pub tug_euler_deg: [f64; 3],
    /// ḋ0 = relative velocity of target with respect to tug, in H.
    pub rel_velocity_m_s: [f64; 3],
    /// Δl0: initial tether length minus its natural length.
    pub tether_elongation_m: f64,
    /// [θ0, φ0]: in- and out-of-plane swing angles of the tether, eq. (1).
    pub swing_deg: [f64; 2],
}

/// One simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Free text, for the user.
    pub name: Option<String>,
    /// Free text, for the user.
    pub description: Option<String>,
    /// Constant thrust F along +ŷ of H, through the tug's centroid.
    pub thrust_n: f64,
    pub end: End,
    /// Run length (End::Duration) or cap (End::Graveyard).
    pub duration_s: Option<f64>,
    /// `"end"` (default) or `"cut"`: see [`AfterRupture`].
    #[serde(skip_serializing_if = "AfterRupture::is_end")]
    pub after_rupture: AfterRupture,
    pub deviation: Deviation,
    /// Mitigations (thrust profile and feedback, thrust direction, tug
    /// attitude control): all off by default, and then not written out, so
    /// that files and hashes of uncontrolled scenarios stay as they were.
    #[serde(skip_serializing_if = "Control::is_off", deserialize_with = "crate::control::object_only")]
    pub control: Control,
    pub params: Params,
    pub thresholds: Thresholds,
    pub tolerance: Tolerance,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: None,
            description: None,
            thrust_n: 0.5,
            end: End::Duration,
            duration_s: None,
            after_rupture: AfterRupture::End,
            deviation: Deviation::default(),
            control: Control::default(),
            params: Params::default(),
            thresholds: Thresholds::default(),
            tolerance: Tolerance::default(),
        }
    }
}

/// Default duration of an `End::Duration` run.
pub const DEFAULT_DURATION_S: f64 = 3000.0;
/// Default cap of an `End::Graveyard` run: 30 days.
pub const DEFAULT_GRAVEYARD_CAP_S: f64 = 30.0 * 86_400.0;

/// The shortest `duration_s`: a microsecond, far above the smallest step
/// the driver takes (1e-13 s); a 1e-14 s run could not take one step and
/// failed numerically.
pub const MIN_DURATION_S: f64 = 1e-6;

impl Scenario {
    /// The time at which the run stops at the latest.
    pub fn t_end_s(&self) -> f64 {
        match (self.end, self.duration_s) {
            (_, Some(d)) => d,
            (End::Duration, None) => DEFAULT_DURATION_S,
            (End::Graveyard, None) => DEFAULT_GRAVEYARD_CAP_S,
        }
    }

    /// Rejects non-physical values, naming the field.
    pub fn validate(&self) -> Result<(), InputError> {
        self.params.validate()?;
        self.thresholds.validate()?;
        self.tolerance.validate()?;
        self.control.validate()?;
        if !(self.thrust_n.is_finite() && self.thrust_n >= 0.0) {
            return Err(InputError::field(
                "thrust_n",
                format!("must be a finite number ≥ 0, got {}", Num(self.thrust_n)),
            ));
        }
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(InputError::field("duration_s", format!("must be positive and finite, got {}", Num(d))));
            }
            if d < MIN_DURATION_S {
                return Err(InputError::field(
                    "duration_s",
                    format!(
                        "must be at least {} s (shorter than the smallest step), got {}",
                        Num(MIN_DURATION_S),
                        Num(d)
                    ),
                ));
            }
        }
        // A run that needs more steps than it may take is certain to fail,
        // after hours: refused up front.
        let tol = &self.tolerance;
        let fewest = self.t_end_s() / tol.max_step_s;
        if fewest > tol.max_steps as f64 {
            return Err(InputError::field(
                "tolerance.max_step_s",
                format!(
                    "{:e} s steps over {:e} s need at least {fewest:.3e} steps, more than tolerance.max_steps = {}",
                    tol.max_step_s,
                    self.t_end_s(),
                    tol.max_steps
                ),
            ));
        }
        if self.end == End::Graveyard && self.thrust_n == 0.0 {
            return Err(InputError::field("end", "\"graveyard\" needs a positive thrust_n"));
        }
        let dv = &self.deviation;
        let arrays: [(&str, &[f64]); 7] = [
            ("target_rate_deg_s", &dv.target_rate_deg_s),
            ("tug_rate_deg_s", &dv.tug_rate_deg_s),
            ("target_euler_deg", &dv.target_euler_deg),
            ("tug_euler_deg", &dv.tug_euler_deg),
            ("rel_velocity_m_s", &dv.rel_velocity_m_s),
            ("swing_deg", &dv.swing_deg),
            ("tether_elongation_m", std::slice::from_ref(&dv.tether_elongation_m)),
        ];
        for (name, xs) in arrays {
            for (i, x) in xs.iter().enumerate() {
                if !x.is_finite() {
                    return Err(InputError::field(
                        &format!("deviation.{name}[{i}]"),
                        format!("must be finite, got {}", Num(*x)),
                    ));
                }
            }
        }
        if dv.tether_elongation_m <= -self.params.tether_length_m {
            return Err(InputError::field(
                "deviation.tether_elongation_m",
                format!(
                    "{} m would make the tether length non-positive (natural length {} m)",
                    Num(dv.tether_elongation_m),
                    Num(self.params.tether_length_m)
                ),
            ));
        }
        for (i, name) in ["tug_euler_deg", "target_euler_deg"].iter().enumerate() {
            let beta = if i == 0 { dv.tug_euler_deg[1] } else { dv.target_euler_deg[1] };
            if beta.abs() >= 90.0 {
                return Err(InputError::field(
                    &format!("deviation.{name}[1]"),
                    format!("yaw β = {beta}° is at or beyond the 3-1-2 singularity (|β| < 90° required)"),
                ));
            }
        }
        Ok(())
    }
}
