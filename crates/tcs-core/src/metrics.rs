//! The result of a run: extremes, steady values, risk first-times, final
//! orbit and solver work. Key names are stable: users script against them
//! (`metrics.json`).

use serde::{Deserialize, Serialize};

/// First time (s) each risk occurred, or `None`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Risks {
    pub tether_slack: Option<f64>,
    pub bridle_slack: Option<f64>,
    pub collision: Option<f64>,
    pub rupture: Option<f64>,
    pub intertwist: Option<f64>,
    pub attitude_loss: Option<f64>,
    pub spin: Option<f64>,
}

/// Risk names in a fixed order, as they appear in reports.
pub const RISK_NAMES: [&str; 7] =
    ["tether_slack", "bridle_slack", "collision", "rupture", "intertwist", "attitude_loss", "spin"];

impl Risks {
    pub fn as_array(&self) -> [Option<f64>; 7] {
        [
            self.tether_slack,
            self.bridle_slack,
            self.collision,
            self.rupture,
            self.intertwist,
            self.attitude_loss,
            self.spin,
        ]
    }

    pub fn from_array(a: [Option<f64>; 7]) -> Self {
        Self {
            tether_slack: a[0],
            bridle_slack: a[1],
            collision: a[2],
            rupture: a[3],
            intertwist: a[4],
            attitude_loss: a[5],
            spin: a[6],
        }
    }

    /// The earliest risk, if any: (name, time).
    pub fn first(&self) -> Option<(&'static str, f64)> {
        self.as_array().iter().zip(RISK_NAMES).filter_map(|(t, n)| t.map(|t| (n, t))).min_by(|a, b| a.1.total_cmp(&b.1))
    }

    pub fn any(&self) -> bool {
        self.as_array().iter().any(Option::is_some)
    }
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
    /// Jacobian approximations (W-methods: the node's stiff block, analytic).
    pub jacobians: u64,
    /// Located cable slack/taut switches (each restarts the integration).
    pub mode_switches: u64,
}

/// `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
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
    pub risks: Risks,
    #[serde(rename = "final")]
    pub final_state: Final,
    pub solver: SolverStats,
}
