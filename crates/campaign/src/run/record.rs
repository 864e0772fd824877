//! One line of `runs.jsonl`: a run's index, thrust, applied values, status,
//! end reason, risk first-times and margins.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use tcs_core::sim::Observer;
use tcs_core::sim::{simulate, RunError, RunOptions};
use tcs_core::{DecidingMargins, EndReason, Metrics, NoObserver, PerRisk, RiskSet, Risks, Scenario};

use crate::design::sampling::{RunSpec, Sampler};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    /// A dry run's draw: not simulated.
    Planned,
    /// The integration could not be completed (message gives time and state).
    NumericalFailure,
    /// The sampled values make the scenario non-physical (e.g. a negative mass).
    InvalidSample,
}

impl Status {
    /// The status as `runs.jsonl` writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Planned => "planned",
            Status::NumericalFailure => "numerical_failure",
            Status::InvalidSample => "invalid_sample",
        }
    }
}

/// The margins of a run: how close it came to each threshold. Each risk
/// is flagged exactly when its margin is past its threshold (the rule of
/// [`tcs_core::Risk::rule`]; [`Margins::deciding`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Margins {
    pub tether_tension_max_n: f64,
    /// Max over the four bridles.
    pub bridle_tension_max_n: f64,
    pub distance_min_m: f64,
    pub psi1_max_deg: f64,
    /// Max over α, β, γ of the tug.
    pub tug_euler_max_abs_deg: f64,
    /// max(|θ_min|, |θ_max|), θ unwrapped.
    pub theta_max_abs_deg: f64,
    pub phi_max_abs_deg: f64,
    /// Deepest shortfall below natural length (negative: never short).
    pub tether_slack_depth_max_m: f64,
    pub tether_slack_time_s: f64,
    pub tether_slack_episodes: u64,
    /// ≥ 1 ⇔ tether slack.
    pub tether_slack_severity: f64,
    /// The worst bridle.
    pub bridle_slack_depth_max_m: f64,
    pub bridle_slack_time_s: f64,
    /// Summed over the bridles.
    pub bridle_slack_episodes: u64,
    /// ≥ 1 ⇔ bridle slack.
    pub bridle_slack_severity: f64,
    /// Largest tension jump when a cable (tether or bridle) went taut again.
    pub retaut_jump_max_n: f64,
}

/// One field of [`Margins`], in report order: its name in files (units in
/// the name, the key of `margins` in runs.jsonl, a column of runs.csv) and
/// its value. The one place that names the margins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Margin {
    TetherTensionMax,
    BridleTensionMax,
    DistanceMin,
    Psi1Max,
    TugEulerMaxAbs,
    ThetaMaxAbs,
    PhiMaxAbs,
    TetherSlackDepthMax,
    TetherSlackTime,
    TetherSlackEpisodes,
    TetherSlackSeverity,
    BridleSlackDepthMax,
    BridleSlackTime,
    BridleSlackEpisodes,
    BridleSlackSeverity,
    RetautJumpMax,
}

impl Margin {
    pub const COUNT: usize = 16;
    /// Every margin in report order.
    pub const ALL: [Margin; Margin::COUNT] = [
        Margin::TetherTensionMax,
        Margin::BridleTensionMax,
        Margin::DistanceMin,
        Margin::Psi1Max,
        Margin::TugEulerMaxAbs,
        Margin::ThetaMaxAbs,
        Margin::PhiMaxAbs,
        Margin::TetherSlackDepthMax,
        Margin::TetherSlackTime,
        Margin::TetherSlackEpisodes,
        Margin::TetherSlackSeverity,
        Margin::BridleSlackDepthMax,
        Margin::BridleSlackTime,
        Margin::BridleSlackEpisodes,
        Margin::BridleSlackSeverity,
        Margin::RetautJumpMax,
    ];
    /// Every margin's name in report order.
    pub const NAMES: [&'static str; Margin::COUNT] = {
        let mut a = [""; Margin::COUNT];
        let mut k = 0;
        while k < Margin::COUNT {
            a[k] = Margin::ALL[k].name();
            k += 1;
        }
        a
    };

    /// The name in files.
    pub const fn name(self) -> &'static str {
        match self {
            Margin::TetherTensionMax => "tether_tension_max_n",
            Margin::BridleTensionMax => "bridle_tension_max_n",
            Margin::DistanceMin => "distance_min_m",
            Margin::Psi1Max => "psi1_max_deg",
            Margin::TugEulerMaxAbs => "tug_euler_max_abs_deg",
            Margin::ThetaMaxAbs => "theta_max_abs_deg",
            Margin::PhiMaxAbs => "phi_max_abs_deg",
            Margin::TetherSlackDepthMax => "tether_slack_depth_max_m",
            Margin::TetherSlackTime => "tether_slack_time_s",
            Margin::TetherSlackEpisodes => "tether_slack_episodes",
            Margin::TetherSlackSeverity => "tether_slack_severity",
            Margin::BridleSlackDepthMax => "bridle_slack_depth_max_m",
            Margin::BridleSlackTime => "bridle_slack_time_s",
            Margin::BridleSlackEpisodes => "bridle_slack_episodes",
            Margin::BridleSlackSeverity => "bridle_slack_severity",
            Margin::RetautJumpMax => "retaut_jump_max_n",
        }
    }

    /// A count of episodes (an integer in files), not a measured value.
    pub const fn is_count(self) -> bool {
        matches!(self, Margin::TetherSlackEpisodes | Margin::BridleSlackEpisodes)
    }

    /// This margin of `m` (a count as a float).
    pub fn of(self, m: &Margins) -> f64 {
        match self {
            Margin::TetherTensionMax => m.tether_tension_max_n,
            Margin::BridleTensionMax => m.bridle_tension_max_n,
            Margin::DistanceMin => m.distance_min_m,
            Margin::Psi1Max => m.psi1_max_deg,
            Margin::TugEulerMaxAbs => m.tug_euler_max_abs_deg,
            Margin::ThetaMaxAbs => m.theta_max_abs_deg,
            Margin::PhiMaxAbs => m.phi_max_abs_deg,
            Margin::TetherSlackDepthMax => m.tether_slack_depth_max_m,
            Margin::TetherSlackTime => m.tether_slack_time_s,
            Margin::TetherSlackEpisodes => m.tether_slack_episodes as f64,
            Margin::TetherSlackSeverity => m.tether_slack_severity,
            Margin::BridleSlackDepthMax => m.bridle_slack_depth_max_m,
            Margin::BridleSlackTime => m.bridle_slack_time_s,
            Margin::BridleSlackEpisodes => m.bridle_slack_episodes as f64,
            Margin::BridleSlackSeverity => m.bridle_slack_severity,
            Margin::RetautJumpMax => m.retaut_jump_max_n,
        }
    }
}

impl Margins {
    pub fn from_metrics(m: &Metrics) -> Self {
        let (t, b) = (&m.tether_slack, &m.bridle_slack);
        Self {
            tether_tension_max_n: m.tether_tension_max_n,
            bridle_tension_max_n: m.bridle_tension_max_all_n(),
            distance_min_m: m.distance_min_m,
            psi1_max_deg: m.psi1_max_deg,
            tug_euler_max_abs_deg: m.tug_euler_max_all_deg(),
            theta_max_abs_deg: m.theta_max_abs_deg(),
            phi_max_abs_deg: m.phi_max_deg.abs().max(m.phi_min_deg.abs()),
            tether_slack_depth_max_m: t.depth_max_m,
            tether_slack_time_s: t.time_total_s,
            tether_slack_episodes: t.episodes,
            tether_slack_severity: t.severity,
            bridle_slack_depth_max_m: b.depth_max_m,
            bridle_slack_time_s: b.time_total_s,
            bridle_slack_episodes: b.episodes,
            bridle_slack_severity: b.severity,
            retaut_jump_max_n: t.retaut_jump_max_n.max(b.retaut_jump_max_n),
        }
    }

    /// Every margin's value in [`Margin::ALL`] order.
    pub fn as_array(&self) -> [f64; Margin::COUNT] {
        Margin::ALL.map(|k| k.of(self))
    }

    /// The margins that decide the risks ([`tcs_core::Risk::rule`]).
    pub fn deciding(&self) -> DecidingMargins {
        DecidingMargins {
            tether_slack_severity: self.tether_slack_severity,
            bridle_slack_severity: self.bridle_slack_severity,
            distance_min_m: self.distance_min_m,
            tension_max_n: self.tether_tension_max_n.max(self.bridle_tension_max_n),
            psi1_max_deg: self.psi1_max_deg,
            tug_euler_max_abs_deg: self.tug_euler_max_abs_deg,
            theta_max_abs_deg: self.theta_max_abs_deg,
        }
    }
}

/// Each risk's performance value ([`DecidingMargins::performance`]: the
/// normalised distance of its margin past its threshold, ≥ 0 exactly when
/// the risk occurred) and that of "any" counted risk (the largest over the
/// campaign's counted set). The limit-state function of `tcs rare`.
pub type PerformanceValues = PerRisk<f64>;

/// A run's performance values from its margins, its scenario's thresholds
/// and rupture load, "any" over the `counted` risks.
pub fn performance_values(
    m: &Margins,
    th: &tcs_core::params::Thresholds,
    rupture_load_n: f64,
    counted: RiskSet,
) -> PerformanceValues {
    let mut p = PerRisk { risks: m.deciding().performance(th, rupture_load_n), any: 0.0 };
    p.any = p.max_over(counted);
    p
}

/// Integrator work of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Work {
    pub steps: u64,
    pub rhs_evaluations: u64,
}

/// A record that reads as JSON but not as a run (a non-finite value, an
/// `ok` run without its margins, ...): a damaged journal line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DamagedRecord(pub String);

impl tcs_core::Classified for DamagedRecord {
    fn kind(&self) -> tcs_core::ErrorKind {
        tcs_core::ErrorKind::BadInput
    }
}

/// One line of `runs.jsonl`. Unknown members are refused, and so is a
/// key given twice in `values` (serde would keep the last silently): a
/// line that holds either was edited.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    pub index: u64,
    /// The variant's name (absent in a campaign without `variants`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// The campaign this run belongs to (`Campaign::hash`): readers refuse
    /// records of another campaign (`--resume`, `merge`).
    pub campaign_hash: String,
    pub thrust_n: f64,
    pub sample: u64,
    /// Applied value of every dispersed field.
    #[serde(deserialize_with = "unique_keys")]
    pub values: BTreeMap<String, f64>,
    pub status: Status,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// Why the run ended (null for a dry run's draw or an invalid sample).
    pub end_reason: Option<EndReason>,
    /// First time (s) of each risk, null if it did not occur.
    pub risks: Risks,
    /// The earliest risk, if any.
    pub first_risk: Option<String>,
    pub margins: Option<Margins>,
    /// Null where `margins` is.
    pub performance: Option<PerformanceValues>,
    pub solver: Option<Work>,
}

/// A map of numbers that refuses a key given twice.
fn unique_keys<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
    struct Unique;
    impl<'de> serde::de::Visitor<'de> for Unique {
        type Value = BTreeMap<String, f64>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a map of field paths to numbers")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some((k, v)) = map.next_entry::<String, f64>()? {
                if out.contains_key(&k) {
                    return Err(serde::de::Error::custom(format!("values: `{k}` given twice")));
                }
                out.insert(k, v);
            }
            Ok(out)
        }
    }
    d.deserialize_map(Unique)
}

impl RunRecord {
    /// The record as one journal line (compact JSON, no newline), sealed
    /// under its campaign's hash ([`tcs_io::seal`]).
    ///
    /// # Errors
    /// A value serde cannot write (never for a record [`execute`] made
    /// readable).
    pub fn to_line(&self) -> Result<String, serde_json::Error> {
        Ok(tcs_io::seal::seal(&self.campaign_hash, &serde_json::to_string(self)?))
    }

    /// Reads one journal line (without its newline): its seal under the
    /// campaign hash it names, its syntax, then [`RunRecord::check`]. What
    /// every reader that believes a line uses (resume, merge, reports,
    /// tables, rerun).
    ///
    /// # Errors
    /// A [`DamagedRecord`] saying which of the three failed.
    pub fn from_line(line: &[u8]) -> Result<RunRecord, DamagedRecord> {
        let (object, _) = tcs_io::seal::split(line).map_err(|e| match serde_json::from_slice::<RunRecord>(line) {
            // Not JSON, or not a record: say that, not that the seal is missing.
            Err(syntax) if !syntax.to_string().contains("unknown field `check`") => DamagedRecord(syntax.to_string()),
            Err(_) => DamagedRecord(e.to_string()),
            Ok(_) => DamagedRecord(e.to_string()),
        })?;
        let r: RunRecord = serde_json::from_slice(&object).map_err(|e| DamagedRecord(e.to_string()))?;
        tcs_io::seal::open(&r.campaign_hash, line).map_err(|e| DamagedRecord(e.to_string()))?;
        r.check()?;
        Ok(r)
    }

    /// What every reader of a journal requires beyond its syntax: finite
    /// drawn values, and an `ok` run's end reason, margins, performance
    /// values and solver work present (the statistics, studies and reports
    /// read them). A record that fails is a damaged line.
    pub fn check(&self) -> Result<(), DamagedRecord> {
        if let Some((k, v)) = self.values.iter().find(|(_, v)| !v.is_finite()) {
            return Err(DamagedRecord(format!("values.{k} is {v}, not a finite number")));
        }
        if !self.thrust_n.is_finite() {
            return Err(DamagedRecord(format!("thrust_n is {}, not a finite number", self.thrust_n)));
        }
        if self.status == Status::Ok {
            let missing = [
                ("end_reason", self.end_reason.is_none()),
                ("margins", self.margins.is_none()),
                ("performance", self.performance.is_none()),
                ("solver", self.solver.is_none()),
            ];
            if let Some((name, _)) = missing.iter().find(|(_, m)| *m) {
                return Err(DamagedRecord(format!("an ok run without {name}")));
            }
        }
        self.check_consistent()?;
        // The tables hold the counts as signed 64-bit integers (Parquet's INT64).
        if let Some(w) = &self.solver {
            for (name, n) in [("solver.steps", w.steps), ("solver.rhs_evaluations", w.rhs_evaluations)] {
                if n > i64::MAX as u64 {
                    return Err(DamagedRecord(format!("{name} = {n} is beyond any run (above 2^63 − 1)")));
                }
            }
            if self.status == Status::Ok && (w.steps == 0 || w.rhs_evaluations < w.steps) {
                return Err(DamagedRecord(format!(
                    "solver: {} steps and {} RHS evaluations (a run takes at least one step, each at least one evaluation)",
                    w.steps, w.rhs_evaluations
                )));
            }
        }
        Ok(())
    }

    /// The record agrees with itself: its status with its end reason and
    /// with what it holds (only an `ok` run has margins, performance values
    /// and risk times), each risk's first time with the sign of its
    /// performance value (≥ 0 exactly when it occurred), `first_risk` with
    /// the earliest of the times, a run that ended at a collision or a
    /// rupture with that risk and no risk after it. A line edited in one place and not the
    /// others (a collision time added to a run whose margins never came
    /// near) is a damaged line, not a result.
    fn check_consistent(&self) -> Result<(), DamagedRecord> {
        let bad = |m: String| Err(DamagedRecord(m));
        let status = self.status.name();
        let failed_end = self.end_reason == Some(EndReason::NumericalFailure);
        match self.status {
            Status::Ok if failed_end => return bad("status ok with end_reason numerical_failure".into()),
            Status::NumericalFailure if !failed_end => {
                return bad("status numerical_failure without end_reason numerical_failure".into())
            }
            Status::InvalidSample | Status::Planned if self.end_reason.is_some() => {
                return bad(format!("status {status} with an end_reason"));
            }
            _ => {}
        }
        if self.status != Status::Ok {
            let held = [
                ("margins", self.margins.is_some()),
                ("performance", self.performance.is_some()),
                ("risks", self.risks.first().is_some()),
                ("first_risk", self.first_risk.is_some()),
            ];
            if let Some((name, _)) = held.iter().find(|(_, h)| *h) {
                return bad(format!("status {status} with {name} (only an ok run has them)"));
            }
            return Ok(());
        }
        for (r, t) in self.risks.iter() {
            if let Some(t) = t {
                if !(t.is_finite() && t >= 0.0) {
                    return bad(format!("risks.{} = {t} is not a time in the run", r.name()));
                }
            }
        }
        if self.message.is_some() {
            return bad("an ok run with a message (only a failed or invalid run has one)".into());
        }
        if let Some(m) = &self.margins {
            self.check_margins(m)?;
        }
        let first = self.risks.first().map(|(r, _)| r.name());
        if self.first_risk.as_deref() != first {
            return bad(format!(
                "first_risk is {} but the earliest risk time is {}",
                self.first_risk.as_deref().map_or("null".into(), |n| format!("`{n}`")),
                first.map_or("none".into(), |n| format!("`{n}`'s"))
            ));
        }
        if let Some(p) = &self.performance {
            for r in tcs_core::Risk::ALL {
                let (v, occurred) = (p.get(r), self.risks.get(r).is_some());
                if !v.is_finite() {
                    return bad(format!("performance.{} is {v}, not a finite number", r.name()));
                }
                if occurred != (v >= 0.0) {
                    return bad(format!(
                        "risks.{name} is {} but performance.{name} = {v} says it {}",
                        if occurred { "a time" } else { "null" },
                        if v >= 0.0 { "occurred" } else { "did not occur" },
                        name = r.name()
                    ));
                }
            }
        }
        for (end, r) in
            [(EndReason::Collision, tcs_core::Risk::Collision), (EndReason::Rupture, tcs_core::Risk::Rupture)]
        {
            if self.end_reason != Some(end) {
                continue;
            }
            let Some(t_end) = self.risks.get(r) else {
                return bad(format!("end_reason {} without a {} time", r.name(), r.name()));
            };
            // The run stopped there: nothing happened after it.
            if let Some((late, t)) = self.risks.iter().find_map(|(q, t)| t.filter(|&t| t > t_end).map(|t| (q, t))) {
                return bad(format!(
                    "risks.{} = {t} s is after the run's end at its {} ({t_end} s)",
                    late.name(),
                    r.name()
                ));
            }
        }
        Ok(())
    }

    /// The margins agree with what they measure: tensions, distances,
    /// absolute angles, slack times and severities are ≥ 0 (and finite),
    /// and a cable with no slack episode has no slack time, severity or
    /// slack risk.
    fn check_margins(&self, m: &Margins) -> Result<(), DamagedRecord> {
        for (name, v) in Margin::NAMES.iter().zip(m.as_array()) {
            if !v.is_finite() {
                return Err(DamagedRecord(format!("margins.{name} = {v} is not a finite number")));
            }
        }
        let non_negative = [
            ("tether_tension_max_n", m.tether_tension_max_n),
            ("bridle_tension_max_n", m.bridle_tension_max_n),
            ("retaut_jump_max_n", m.retaut_jump_max_n),
            ("distance_min_m", m.distance_min_m),
            ("psi1_max_deg", m.psi1_max_deg),
            ("tug_euler_max_abs_deg", m.tug_euler_max_abs_deg),
            ("theta_max_abs_deg", m.theta_max_abs_deg),
            ("phi_max_abs_deg", m.phi_max_abs_deg),
            ("tether_slack_time_s", m.tether_slack_time_s),
            ("tether_slack_severity", m.tether_slack_severity),
            ("bridle_slack_time_s", m.bridle_slack_time_s),
            ("bridle_slack_severity", m.bridle_slack_severity),
        ];
        if let Some((name, v)) = non_negative.iter().find(|(_, v)| *v < 0.0) {
            return Err(DamagedRecord(format!(
                "margins.{name} = {} is negative: it measures a size",
                tcs_core::Num(*v)
            )));
        }
        for (cable, episodes, time, severity, risk) in [
            (
                "tether",
                m.tether_slack_episodes,
                m.tether_slack_time_s,
                m.tether_slack_severity,
                tcs_core::Risk::TetherSlack,
            ),
            (
                "bridle",
                m.bridle_slack_episodes,
                m.bridle_slack_time_s,
                m.bridle_slack_severity,
                tcs_core::Risk::BridleSlack,
            ),
        ] {
            if episodes == 0 && (time != 0.0 || severity != 0.0 || self.risks.get(risk).is_some()) {
                return Err(DamagedRecord(format!(
                    "margins.{cable}_slack_episodes is 0, yet its slack time is {time} s, its severity {severity}{}",
                    if self.risks.get(risk).is_some() { " and the run has its slack risk" } else { "" }
                )));
            }
        }
        Ok(())
    }

    /// The record of a dry run: the draws, no simulation.
    pub fn planned(spec: &RunSpec) -> Self {
        Self {
            index: spec.index,
            variant: None,
            campaign_hash: String::new(),
            thrust_n: spec.thrust_n,
            sample: spec.sample,
            values: spec.values.iter().cloned().collect(),
            status: Status::Ok,
            message: None,
            end_reason: None,
            risks: Risks::default(),
            first_risk: None,
            margins: None,
            performance: None,
            solver: None,
        }
    }
}

/// Builds the scenario of run `index` and simulates it.
pub fn execute(sampler: &Sampler, index: u64, stop_at_first_risk: bool) -> RunRecord {
    let spec = sampler.run(index);
    let stop = stop_at_first_risk.then_some(sampler.counted());
    execute_spec(sampler, &spec, stop)
}

/// Simulates the run `spec` (its thrust and values applied to the
/// campaign's base), stopping at the first risk of `stop_at_first_of`.
pub fn execute_spec(sampler: &Sampler, spec: &RunSpec, stop_at_first_of: Option<RiskSet>) -> RunRecord {
    execute_spec_observed(sampler, spec, stop_at_first_of, None, &mut NoObserver).record
}

/// What [`execute_observed`] made: the record, and the scenario and metrics
/// behind it (`None` for an invalid sample, resp. a failed run).
#[derive(Debug, Clone)]
pub struct Executed {
    pub record: RunRecord,
    pub scenario: Option<Scenario>,
    pub metrics: Option<Metrics>,
}

/// [`execute`] with an observer that gets a sample every `sample_every_s`
/// (read off the dense output: the steps, and so the record, are the same
/// as without it).
pub fn execute_observed(
    sampler: &Sampler,
    index: u64,
    stop_at_first_risk: bool,
    sample_every_s: Option<f64>,
    observer: &mut impl Observer,
) -> Executed {
    let spec = sampler.run(index);
    let stop = stop_at_first_risk.then_some(sampler.counted());
    execute_spec_observed(sampler, &spec, stop, sample_every_s, observer)
}

/// [`execute`] with every component of the run's initial state perturbed
/// by `p` (the accuracy contract's conditioning ensembles, applied to a
/// campaign: `tcs regress --calibrate`).
pub fn execute_perturbed(
    sampler: &Sampler,
    index: u64,
    stop_at_first_risk: bool,
    p: tcs_core::sim::Perturbation,
) -> RunRecord {
    let spec = sampler.run(index);
    let stop = stop_at_first_risk.then_some(sampler.counted());
    let opts = RunOptions { stop_at_first_of: stop, perturb_initial_state: Some(p), ..RunOptions::default() };
    execute_with(sampler, &spec, opts, &mut NoObserver).record
}

/// [`execute_spec`] with an observer (see [`execute_observed`]).
pub fn execute_spec_observed(
    sampler: &Sampler,
    spec: &RunSpec,
    stop_at_first_of: Option<RiskSet>,
    sample_every_s: Option<f64>,
    observer: &mut impl Observer,
) -> Executed {
    // A classify-only campaign stops at its first counted risk: stopping at
    // an uncounted one (an early slack) would hide the counted ones.
    let opts = RunOptions { stop_at_first_of, sample_every_s, ..RunOptions::default() };
    execute_with(sampler, spec, opts, observer)
}

fn execute_with(sampler: &Sampler, spec: &RunSpec, opts: RunOptions, observer: &mut impl Observer) -> Executed {
    let mut rec = RunRecord::planned(spec);
    rec.campaign_hash = sampler.campaign_hash().to_string();
    rec.variant = sampler.variant_name(spec.variant);
    let scenario = match sampler.scenario(spec) {
        Ok(s) => s,
        Err(e) => {
            rec.status = Status::InvalidSample;
            rec.message = Some(e.to_string());
            return Executed { record: rec, scenario: None, metrics: None };
        }
    };
    // A panic inside one run (a bug reached by some hostile value) is that
    // run's failure, not the campaign's end.
    let result = match tcs_io::guard::catch_panic(|| simulate(&scenario, &opts, observer)) {
        Ok(r) => r,
        Err(what) => {
            rec.status = Status::NumericalFailure;
            rec.end_reason = Some(EndReason::NumericalFailure);
            rec.message = Some(what.to_string());
            return Executed { record: rec, scenario: Some(scenario), metrics: None };
        }
    };
    let mut metrics = None;
    match result {
        Ok(m) => {
            rec.end_reason = Some(m.end_reason);
            rec.risks = m.risks;
            rec.first_risk = m.risks.first().map(|(r, _)| r.name().to_string());
            let margins = Margins::from_metrics(&m);
            let load = tcs_core::params::Derived::new(&scenario.params, &scenario.thresholds).rupture_load;
            rec.performance = Some(performance_values(&margins, &scenario.thresholds, load, sampler.counted()));
            rec.margins = Some(margins);
            rec.solver = Some(Work { steps: m.solver.steps, rhs_evaluations: m.solver.rhs_evaluations });
            metrics = Some(m);
        }
        Err(RunError::Numerical(e)) => {
            rec.status = Status::NumericalFailure;
            rec.end_reason = Some(EndReason::NumericalFailure);
            rec.message = Some(e.to_string());
        }
        Err(RunError::Input(e)) => {
            rec.status = Status::InvalidSample;
            rec.message = Some(e.to_string());
        }
    }
    Executed { record: rec, scenario: Some(scenario), metrics }
}

#[cfg(test)]
mod margin_tests {
    use super::*;

    /// A status's name in messages is the one serde writes.
    #[test]
    fn status_names_are_the_journals() {
        for st in [Status::Ok, Status::Planned, Status::NumericalFailure, Status::InvalidSample] {
            assert_eq!(serde_json::to_value(st).unwrap(), st.name());
        }
    }

    /// [`Margin::NAMES`] are exactly the keys [`Margins`] is read and
    /// written with (a missing or unknown key is refused), in order, and
    /// [`Margin::of`] reads the field of that name.
    #[test]
    fn margin_names_are_the_file_keys_in_order() {
        // Counts are integers in files, the rest floats (written as `1.0`).
        let fields: Vec<String> = Margin::ALL
            .iter()
            .enumerate()
            .map(|(i, k)| format!("\"{}\": {}{}", k.name(), i + 1, if k.is_count() { "" } else { ".0" }))
            .collect();
        let text = format!("{{{}}}", fields.join(", "));
        let m: Margins = serde_json::from_str(&text).unwrap();
        assert_eq!(m.as_array(), std::array::from_fn(|i| (i + 1) as f64));
        let written = serde_json::to_string(&m).unwrap();
        assert_eq!(written, text.replace(": ", ":").replace(", ", ","));
        for k in Margin::ALL {
            assert_eq!(k.is_count(), k.name().ends_with("_episodes"), "{k:?}");
        }
    }
}
