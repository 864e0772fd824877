//! The result of a run: extremes, steady values, slack severity, risk
//! first-times, why it ended, final orbit and solver work. Key names are
//! stable: users script against them (`metrics.json`).

use serde::{Deserialize, Serialize};

pub use crate::risk::{DecidingMargins, Risk, RiskClass, RiskSet, Risks};

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// It reached its `duration_s`.
    Duration,
    /// The centroid's perigee reached the graveyard orbit.
    Graveyard,
    /// A cable's tension reached the rupture load (mission-ending).
    Rupture,
    /// The centroid distance fell below the collision distance
    /// (mission-ending).
    Collision,
    /// `stop_at_first_risk`: stopped at the end of the step with the first
    /// counted risk.
    FirstRisk,
    /// The tug's mass reached its dry mass (`params.tug_dry_mass_kg`): no
    /// propellant left to thrust with.
    PropellantExhausted,
    /// The integration could not go on (campaign records only; `simulate`
    /// returns the failure as an error with the time and the state).
    NumericalFailure,
}

impl EndReason {
    pub fn name(self) -> &'static str {
        match self {
            Self::Duration => "duration",
            Self::Graveyard => "graveyard",
            Self::Rupture => "rupture",
            Self::Collision => "collision",
            Self::FirstRisk => "first_risk",
            Self::PropellantExhausted => "propellant_exhausted",
            Self::NumericalFailure => "numerical_failure",
        }
    }

    /// The end reason of a mission-ending risk.
    pub fn of_risk(r: Risk) -> Option<Self> {
        match r {
            Risk::Rupture => Some(Self::Rupture),
            Risk::Collision => Some(Self::Collision),
            _ => None,
        }
    }
}

/// How severe the slack of a cable (or the worst of the four bridles) was.
///
/// A slack *episode* is an interval where the cable is shorter than its
/// natural length by more than `thresholds.slack_margin_m`. Its depth is the
/// largest shortfall in it, its duration its length; its severity is
/// min(depth / slack_depth_m, duration / slack_duration_s), and slack is a
/// risk when one episode has severity ≥ 1.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SlackSummary {
    /// Start of the first episode (s).
    pub first_episode_t_s: Option<f64>,
    /// Largest shortfall below natural length over the run (m); negative
    /// when the cable was stretched throughout (then minus its smallest
    /// elongation).
    pub depth_max_m: f64,
    /// Summed duration of the episodes (s).
    pub time_total_s: f64,
    /// The longest episode (s).
    pub duration_max_s: f64,
    pub episodes: u64,
    /// Largest tension jump when the cable went taut again after an episode
    /// (N): the spring-damper value at the slack→taut switch, c·l̇ when it
    /// comes taut at natural length with rate l̇.
    pub retaut_jump_max_n: f64,
    /// The largest episode severity (0 without an episode); ≥ 1 ⇔ the
    /// slack risk.
    pub severity: f64,
}

/// State at the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Final {
    pub t_s: f64,
    pub tug_mass_kg: f64,
    pub fuel_used_kg: f64,
    pub a_m: f64,
    pub e: f64,
    pub perigee_radius_m: f64,
    pub reached_graveyard: bool,
}

/// Work done by the integrator (machine-independent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SolverStats {
    pub steps: u64,
    pub rejected: u64,
    pub rhs_evaluations: u64,
    /// Jacobian evaluations (Rosenbrock methods: the whole model, analytic).
    pub jacobians: u64,
    /// Located cable slack/taut switches (each restarts the integration).
    pub mode_switches: u64,
    /// Evaluations of the observables on the dense output for event
    /// location and extrema (step ends, slope probes, refinements, roots).
    pub event_evaluations: u64,
}

/// `metrics.json`. Every extreme covers the run up to `final.t_s`, which is
/// the first mission-ending event when there is one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub end_reason: EndReason,
    pub tether_tension_max_n: f64,
    pub tether_tension_min_n: f64,
    pub bridle_tension_max_n: [f64; 4],
    /// Mean tether tension over the last 10% of the run.
    pub steady_tension_n: f64,
    /// Mean tether elongation over the last 10% of the run.
    pub steady_elongation_m: f64,
    pub distance_min_m: f64,
    pub psi1_max_deg: f64,
    pub psi2_max_deg: f64,
    /// Max |α|, |β|, |γ| of the tug relative to H.
    pub tug_euler_max_abs_deg: [f64; 3],
    pub target_euler_max_abs_deg: [f64; 3],
    /// Extremes of the unwrapped in-plane swing angle θ.
    pub theta_min_deg: f64,
    pub theta_max_deg: f64,
    pub phi_min_deg: f64,
    pub phi_max_deg: f64,
    pub tether_slack: SlackSummary,
    /// The worst of the four bridles for each field (episodes: their sum).
    pub bridle_slack: SlackSummary,
    pub risks: Risks,
    #[serde(rename = "final")]
    pub final_state: Final,
    pub solver: SolverStats,
}

impl Metrics {
    pub fn bridle_tension_max_all_n(&self) -> f64 {
        self.bridle_tension_max_n.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    pub fn tug_euler_max_all_deg(&self) -> f64 {
        self.tug_euler_max_abs_deg.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    pub fn theta_max_abs_deg(&self) -> f64 {
        self.theta_max_deg.abs().max(self.theta_min_deg.abs())
    }

    /// The margins that decide the risks.
    pub fn deciding(&self) -> DecidingMargins {
        DecidingMargins {
            tether_slack_severity: self.tether_slack.severity,
            bridle_slack_severity: self.bridle_slack.severity,
            distance_min_m: self.distance_min_m,
            tension_max_n: self.tether_tension_max_n.max(self.bridle_tension_max_all_n()),
            psi1_max_deg: self.psi1_max_deg,
            tug_euler_max_abs_deg: self.tug_euler_max_all_deg(),
            theta_max_abs_deg: self.theta_max_abs_deg(),
        }
    }
}
