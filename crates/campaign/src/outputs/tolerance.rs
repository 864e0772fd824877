//! The accuracy contract's tolerances: how far apart two values of one
//! metric may lie, from the kind of quantity (its unit: a floor at the
//! decision scale) and the class of what it is for (the relative part).
//! The contract itself is `studies::accuracy`; the regression gate's
//! paired tests use the same tolerances (`outputs::regress`).

use serde::Serialize;

/// Relative part of a physical extreme's tolerance ([`Class::Extreme`]).
pub const REL_TOL: f64 = 1e-4;
/// Relative part of a decision's tolerance ([`Class::Decision`]).
pub const DECISION_REL_TOL: f64 = 1e-3;
/// Relative part of an operational quantity's tolerance ([`Class::Operational`]).
pub const OPERATIONAL_REL_TOL: f64 = 1e-2;
/// What a metric is for, which sets the relative part of its tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// A physical extreme or end state a designer reads (1e-4).
    Extreme,
    /// A deciding margin that is not an extreme (slack severity) or a
    /// risk's first time (1e-3).
    Decision,
    /// The slack episodes' durations, first time and counts (1e-2).
    Operational,
}

impl Class {
    pub fn rel(self) -> f64 {
        match self {
            Class::Extreme => REL_TOL,
            Class::Decision => DECISION_REL_TOL,
            Class::Operational => OPERATIONAL_REL_TOL,
        }
    }

    /// The class of the flattened metric `name`.
    pub fn of(name: &str) -> Class {
        if name.starts_with("risks.") {
            return Class::Decision;
        }
        let slack = name.starts_with("tether_slack.") || name.starts_with("bridle_slack.");
        let leaf = name.rsplit('.').next().unwrap_or(name);
        match leaf {
            "severity" if slack => Class::Decision,
            "time_total_s" | "duration_max_s" | "first_episode_t_s" | "episodes" if slack => Class::Operational,
            _ => Class::Extreme,
        }
    }
}
/// The kind of a metric, from the unit in its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Angle,
    Tension,
    Distance,
    Time,
    Mass,
    Ratio,
    Count,
    /// Dimensionless orbit quantities (eccentricity).
    Dimensionless,
}

impl Kind {
    /// The decision-scale floor of the tolerance (SI, degrees for angles).
    pub fn floor(self) -> f64 {
        match self {
            Kind::Angle => 1e-3,
            Kind::Tension => 1e-4,
            Kind::Distance => 1e-4,
            Kind::Time => 1e-3,
            Kind::Mass => 1e-6,
            Kind::Ratio => 1e-4,
            Kind::Count => 0.5,
            Kind::Dimensionless => 1e-6,
        }
    }

    /// The contract's tolerance for a value of this kind and `class` whose
    /// tight value is `reference`: max(rel·|reference|, the floor).
    pub fn tol(self, class: Class, reference: f64) -> f64 {
        (class.rel() * reference.abs()).max(self.floor())
    }

    /// The kind of the flattened metric `name` (e.g. `tether_slack.depth_max_m`,
    /// `tug_euler_max_abs_deg[1]`, `risks.collision`), or `None` for one
    /// outside the contract (the solver's counts).
    pub fn of(name: &str) -> Option<Kind> {
        if name.starts_with("solver.") {
            return None;
        }
        if name.starts_with("risks.") {
            return Some(Kind::Time);
        }
        let base = name.split('[').next().unwrap_or(name);
        let leaf = base.rsplit('.').next().unwrap_or(base);
        Some(if leaf.ends_with("_deg") {
            Kind::Angle
        } else if leaf.ends_with("_n") {
            Kind::Tension
        } else if leaf.ends_with("_m") {
            Kind::Distance
        } else if leaf.ends_with("_s") {
            Kind::Time
        } else if leaf.ends_with("_kg") {
            Kind::Mass
        } else if leaf == "severity" {
            Kind::Ratio
        } else if leaf == "episodes" {
            Kind::Count
        } else {
            Kind::Dimensionless
        })
    }
}

/// The contract's tolerance on a run record's margin whose value is about
/// `reference`: its kind's floor and its class's relative part (the
/// extremes 1e-4, the slack severities 1e-3, the slack times and episode
/// counts 1e-2), as for the `metrics.json` field it comes from.
pub fn margin_tol(m: crate::run::record::Margin, reference: f64) -> f64 {
    use crate::run::record::Margin::*;
    let (kind, class) = match m {
        TetherTensionMax | BridleTensionMax | RetautJumpMax => (Kind::Tension, Class::Extreme),
        DistanceMin | TetherSlackDepthMax | BridleSlackDepthMax => (Kind::Distance, Class::Extreme),
        Psi1Max | TugEulerMaxAbs | ThetaMaxAbs | PhiMaxAbs => (Kind::Angle, Class::Extreme),
        TetherSlackSeverity | BridleSlackSeverity => (Kind::Ratio, Class::Decision),
        TetherSlackTime | BridleSlackTime => (Kind::Time, Class::Operational),
        TetherSlackEpisodes | BridleSlackEpisodes => (Kind::Count, Class::Operational),
    };
    kind.tol(class, reference)
}
