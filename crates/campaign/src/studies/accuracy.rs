//! The accuracy contract: what "accurate enough" means for a run, in the
//! terms an analyst decides by, checked by `tcs bench`, by the convergence
//! tests and, for verdicts, over a whole campaign (`tcs bench --verdicts`).
//!
//! # The contract
//! A run at the default tolerance is compared with a **tight run** of the
//! same scenario (DOPRI5, an independent explicit method, at 1000× tighter
//! rtol and atol; `tight`). Every metric of `metrics.json` (the solver's
//! work counts aside) must lie within
//!
//! > tol = max(1e-4 · |tight value|, floor of its kind)
//!
//! of the tight value, where the floor is the decision scale of the kind
//! of quantity, read off the unit in the metric's name:
//!
//! | kind | names | floor |
//! |---|---|---|
//! | angle | `…_deg` | 1e-3 ° |
//! | tension | `…_n` | 1e-4 N |
//! | distance | `…_m` | 1e-4 m |
//! | time | `…_s`, risk first-times | 1e-3 s |
//! | mass | `…_kg` | 1e-6 kg |
//! | ratio | slack `severity` (to its thresholds, whose scale is 1), `e` | 1e-4, 1e-6 |
//! | count | `episodes` | exact (0.5) |
//!
//! and every discrete result (end reason, whether a value exists, e.g. a
//! first slack time, graveyard reached) must be the tight run's.
//!
//! **Ill-conditioned metrics.** Some metrics are not decided by the
//! integrator at all: the tug-attitude maximum of a longitudinal bounce is
//! chaotic (a 1e-3° change of the initial pitch moves it by 14°). An
//! ensemble of tight runs whose initial states are perturbed by 1e-9
//! relative ([`tcs_core::sim::Perturbation`]; the tight run is a member)
//! measures that: a metric whose ensemble spread (max − min) exceeds its
//! tol, or whose discrete value differs between members, is
//! **ill-conditioned** — no tolerance can pin it below what a 1e-9 change
//! of the initial state does — and it must then lie within the ensemble's
//! range widened by its tol. `tcs bench` lists them.
//!
//! **Verdicts.** Over a campaign (the nightly one), each run's set of risks
//! at the default tolerance must be the tight run's, apart from runs whose
//! own ensemble shows the verdict itself to be ill-conditioned: for every
//! risk on which they differ, the members disagree on it, or its first
//! time or its deciding margin spreads over more
//! than its tol ([`risk_ill_conditioned`], [`verdict_check`]). Measured:
//! in the nightly campaign the runs whose verdicts move are chaotic ones —
//! run 199's collision comes at 1127–1151 s across 8 members, and
//! rtol 1e-9 and 2e-9 find it where 3e-9, 5e-9 and 1e-8 pass at 23–32 m.

use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;
use tcs_core::params::Method;
use tcs_core::sim::Perturbation;
use tcs_core::{simulate, Metrics, NoObserver, RiskSet, RunError, RunOptions, Scenario};

/// Relative part of every metric's tolerance.
pub const REL_TOL: f64 = 1e-4;
/// Relative size of the initial-state perturbations of the ensemble.
pub const PERTURBATION_REL: f64 = 1e-9;
/// The tight run's tolerance: this many times tighter than the run's.
pub const TIGHTER: f64 = 1000.0;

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

    /// The contract's tolerance for a value of this kind whose tight value
    /// is `reference`: max(1e-4·|reference|, the floor).
    pub fn tol(self, reference: f64) -> f64 {
        (REL_TOL * reference.abs()).max(self.floor())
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

/// One metric's value: a number, or something discrete (text, a flag,
/// null).
#[derive(Debug, Clone, PartialEq)]
enum Val {
    Num(f64),
    Discrete(String),
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Val)>) {
    let key = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match v {
        Value::Object(m) => m.iter().for_each(|(k, x)| flatten(&key(k), x, out)),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| flatten(&format!("{prefix}[{i}]"), x, out)),
        Value::Number(n) => out.push((prefix.to_string(), Val::Num(n.as_f64().unwrap_or(f64::NAN)))),
        other => out.push((prefix.to_string(), Val::Discrete(other.to_string()))),
    }
}

/// (min, max) of `v`; (∞, −∞) when empty.
fn range(v: impl IntoIterator<Item = f64>) -> (f64, f64) {
    v.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)))
}

fn values(m: &Metrics) -> Vec<(String, Kind, Val)> {
    let mut flat = Vec::new();
    flatten("", &serde_json::to_value(m).expect("metrics serialise"), &mut flat);
    flat.into_iter().filter_map(|(k, v)| Kind::of(&k).map(|kind| (k, kind, v))).collect()
}

/// The check of one metric.
#[derive(Debug, Clone, Serialize)]
pub struct MetricCheck {
    pub metric: String,
    pub kind: Kind,
    /// The run's value (numbers; `null` for a discrete metric).
    pub value: Option<f64>,
    pub tight: Option<f64>,
    /// The tolerance, max(1e-4·|tight|, floor).
    pub tol: Option<f64>,
    /// (min, max) over the ensemble (numbers only; the tight run included).
    pub ensemble_range: Option<(f64, f64)>,
    pub ill_conditioned: bool,
    /// |value − tight| / tol for a well-conditioned metric; the distance
    /// outside the widened ensemble range / tol for an ill-conditioned one
    /// (≤ 1 passes); ∞ for a discrete mismatch.
    pub score: f64,
    pub ok: bool,
}

/// A run checked against the contract.
#[derive(Debug, Clone, Serialize)]
pub struct ContractReport {
    pub ensemble_members: usize,
    pub checks: Vec<MetricCheck>,
}

impl ContractReport {
    pub fn ok(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }

    /// The check with the largest score among the well-conditioned metrics.
    pub fn worst(&self) -> Option<&MetricCheck> {
        self.checks.iter().filter(|c| !c.ill_conditioned).max_by(|a, b| a.score.total_cmp(&b.score))
    }

    pub fn ill_conditioned(&self) -> impl Iterator<Item = &MetricCheck> {
        self.checks.iter().filter(|c| c.ill_conditioned)
    }

    pub fn failures(&self) -> impl Iterator<Item = &MetricCheck> {
        self.checks.iter().filter(|c| !c.ok)
    }
}

/// The tight version of `s`: DOPRI5 at [`TIGHTER`]× tighter rtol and atol,
/// clamped at 1e-13 (round-off: below it DOPRI5's steps stop gaining), so
/// a run at rtol under 1e-10 has a tight run less than 1000× tighter. With
/// `s` itself on DOPRI5 (`tcs bench --method dopri5`) the tight run is the
/// same method, not an independent one.
pub fn tight(s: &Scenario) -> Scenario {
    let mut t = s.clone();
    t.tolerance.method = Method::Dopri5;
    t.tolerance.rtol = (s.tolerance.rtol / TIGHTER).max(1e-13);
    t.tolerance.atol = (s.tolerance.atol / TIGHTER).max(1e-13);
    t
}

/// The ensemble's perturbation `k` (k = 1, 2, …; member 0 is unperturbed).
pub fn perturbation(k: usize) -> Perturbation {
    Perturbation { rel: PERTURBATION_REL, seed: 0x7463_735f_656e_736d ^ k as u64 }
}

/// Runs the tight run of `s` and `members − 1` perturbed tight runs
/// (in parallel), with `opts` (the perturbation set here).
pub fn ensemble(s: &Scenario, members: usize, opts: &RunOptions) -> Result<Vec<Metrics>, RunError> {
    let t = tight(s);
    (0..members.max(1))
        .into_par_iter()
        .map(|k| {
            let o = RunOptions { perturb_initial_state: (k > 0).then(|| perturbation(k)), ..opts.clone() };
            simulate(&t, &o, &mut NoObserver)
        })
        .collect()
}

/// Checks `run` against the tight run `ensemble[0]` and the ensemble.
pub fn check(run: &Metrics, ensemble: &[Metrics]) -> ContractReport {
    assert!(!ensemble.is_empty(), "the ensemble holds at least the tight run");
    let mine = values(run);
    let members: Vec<_> = ensemble.iter().map(values).collect();
    let mut checks = Vec::with_capacity(mine.len());
    for (i, (name, kind, v)) in mine.into_iter().enumerate() {
        // The names line up: the same struct serialised.
        let column: Vec<&Val> = members.iter().map(|m| &m[i].2).collect();
        let tight = column[0];
        let all_num: Option<Vec<f64>> = column
            .iter()
            .map(|x| match x {
                Val::Num(f) if f.is_finite() => Some(*f),
                _ => None,
            })
            .collect();
        let c = match (&v, tight, all_num) {
            (Val::Num(x), Val::Num(y), Some(nums)) if x.is_finite() => {
                let tol = kind.tol(*y);
                let (lo, hi) = range(nums);
                let ill = hi - lo > tol;
                let score = if ill { ((lo - tol - x).max(x - hi - tol).max(0.0)) / tol } else { (x - y).abs() / tol };
                let ok = if ill { score == 0.0 } else { score <= 1.0 };
                MetricCheck {
                    metric: name,
                    kind,
                    value: Some(*x),
                    tight: Some(*y),
                    tol: Some(tol),
                    ensemble_range: Some((lo, hi)),
                    ill_conditioned: ill,
                    score,
                    ok,
                }
            }
            _ => {
                // Discrete values, or a number in some members and none
                // (null) in others: ill-conditioned when the members differ
                // in kind or discrete value, or their numbers spread wider
                // than the tolerance; a number of the run then has to lie
                // in the numbers' widened range, a discrete value to be
                // some member's.
                let fin = |x: &Val| match x {
                    Val::Num(f) if f.is_finite() => Some(*f),
                    _ => None,
                };
                let nums: Vec<f64> = column.iter().filter_map(|m| fin(m)).collect();
                let others: Vec<&Val> = column.iter().copied().filter(|m| fin(m).is_none()).collect();
                let scale = fin(tight).or(nums.first().copied()).unwrap_or(0.0);
                let tol = kind.tol(scale);
                let (lo, hi) = range(nums.iter().copied());
                let ill = (!nums.is_empty() && !others.is_empty())
                    || others.iter().any(|m| !same(m, others[0]))
                    || (nums.len() > 1 && hi - lo > tol);
                let ok = match fin(&v) {
                    Some(x) if ill => !nums.is_empty() && x >= lo - tol && x <= hi + tol,
                    Some(x) => fin(tight).is_some_and(|y| (x - y).abs() <= tol),
                    None if ill => others.iter().any(|m| same(m, &v)),
                    None => same(&v, tight),
                };
                let num = |x: &Val| if let Val::Num(f) = x { Some(*f) } else { None };
                MetricCheck {
                    metric: name,
                    kind,
                    value: num(&v),
                    tight: num(tight),
                    tol: (!nums.is_empty()).then_some(tol),
                    ensemble_range: (!nums.is_empty()).then_some((lo, hi)),
                    ill_conditioned: ill,
                    score: if ok { 0.0 } else { f64::INFINITY },
                    ok,
                }
            }
        };
        checks.push(c);
    }
    ContractReport { ensemble_members: ensemble.len(), checks }
}

fn same(a: &Val, b: &Val) -> bool {
    match (a, b) {
        (Val::Num(x), Val::Num(y)) => x == y || (x.is_nan() && y.is_nan()),
        (Val::Discrete(x), Val::Discrete(y)) => x == y,
        _ => false,
    }
}

/// Runs `s` as given and checks it against an ensemble of `members` tight
/// runs: the run's metrics and the report.
pub fn run_and_check(s: &Scenario, members: usize) -> Result<(Metrics, ContractReport), RunError> {
    let m = simulate(s, &RunOptions::default(), &mut NoObserver)?;
    let e = ensemble(s, members, &RunOptions::default())?;
    let r = check(&m, &e);
    Ok((m, r))
}

/// One campaign run whose verdict (the set of risks that occurred)
/// differs between the default and the tight run.
#[derive(Debug, Clone, Serialize)]
pub struct VerdictDifference {
    pub index: u64,
    pub run: Vec<String>,
    pub tight: Vec<String>,
    /// Every risk on which the two differ is ill-conditioned in the
    /// ensemble ([`risk_ill_conditioned`]): allowed by the contract.
    pub ill_conditioned: bool,
    /// Why, per differing risk (e.g. "collision: first time spreads
    /// 1127.0–1150.8 s").
    pub evidence: Vec<String>,
}

/// The kind of risk `r`'s deciding margin ([`tcs_core::DecidingMargins::of`]).
fn deciding_kind(r: tcs_core::Risk) -> Kind {
    use tcs_core::Risk::*;
    match r {
        TetherSlack | BridleSlack => Kind::Ratio,
        Collision => Kind::Distance,
        Rupture => Kind::Tension,
        Intertwist | AttitudeLoss | Spin => Kind::Angle,
    }
}

/// Is the verdict on risk `r` ill-conditioned in `ensemble` (tight runs
/// with 1e-9 relative initial-state perturbations)? Yes when the members
/// disagree on it, when its first time spreads over more than the
/// contract's tolerance for it (max(1e-4 relative, 1e-3 s)) among the
/// members (the trajectory is chaotic there: e.g. a collision whose time
/// moves by 20 s), or when its deciding margin spreads wider than its
/// tolerance. The evidence, if so.
pub fn risk_ill_conditioned(ensemble: &[Metrics], r: tcs_core::Risk) -> Option<String> {
    let name = r.name();
    let have = ensemble.iter().filter(|m| m.risks.get(r).is_some()).count();
    if have > 0 && have < ensemble.len() {
        return Some(format!("{name}: {have} of {} ensemble members have it", ensemble.len()));
    }
    let times: Vec<f64> = ensemble.iter().filter_map(|m| m.risks.get(r)).collect();
    let (lo, hi) = range(times.iter().copied());
    if let Some(&t0) = times.first() {
        if hi - lo > Kind::Time.tol(t0) {
            return Some(format!("{name}: its first time spreads {lo:.3}–{hi:.3} s over the ensemble"));
        }
    }
    let (lo, hi) = range(ensemble.iter().map(|m| m.deciding().of(r)));
    let tol = deciding_kind(r).tol(ensemble[0].deciding().of(r));
    (hi - lo > tol).then(|| format!("{name}: its deciding margin spreads {lo:.6}–{hi:.6} (tol {tol:.1e})"))
}

/// The verdict part of the contract over a campaign.
#[derive(Debug, Clone, Serialize)]
pub struct VerdictReport {
    pub runs: u64,
    /// Runs that could not be compared (an invalid sample, or a numerical
    /// failure of both the run and its tight run), by index.
    pub not_compared: Vec<u64>,
    pub differences: Vec<VerdictDifference>,
    pub ensemble_members: usize,
}

impl VerdictReport {
    pub fn violations(&self) -> usize {
        self.differences.iter().filter(|d| !d.ill_conditioned).count()
    }
}

fn verdict(m: &Metrics) -> Vec<String> {
    m.risks.iter().filter(|(_, t)| t.is_some()).map(|(r, _)| r.name().to_string()).collect()
}

/// The largest campaign [`verdict_check`] takes (runs, all thrust levels):
/// each run costs a default and a tight run, ~0.2 core-s for the nightly
/// campaign's, so 100 000 runs are hours on a workstation.
pub const MAX_VERDICT_RUNS: u64 = 100_000;

/// What one run of the verdict check gave.
enum Outcome {
    Same,
    /// Not comparable: an invalid sample (the campaign refuses it too), or
    /// a numerical failure in both the run and its tight run.
    Skipped,
    Differs(VerdictDifference),
}

/// Runs every run of `c` at its own tolerance and tight, and for each run
/// whose risk set differs, an ensemble of `members` tight runs. A run that
/// stops at its first risk (`stop_at_first_risk`) is compared on the risks
/// found up to there. A run that fails numerically on one side only, or
/// whose ensemble fails, is a violation (its verdict is `numerical_failure`
/// on that side). Only the differences are kept in memory.
pub fn verdict_check(c: &crate::Campaign, members: usize, on_run: &(dyn Fn(u64) + Sync)) -> VerdictReport {
    let sampler = crate::design::sampling::Sampler::new(c);
    let stop: Option<RiskSet> = c.file.stop_at_first_risk.then_some(sampler.counted());
    let opts = RunOptions { stop_at_first_of: stop, ..RunOptions::default() };
    let failed = || vec!["numerical_failure".to_string()];
    let compare = |i: u64| -> Outcome {
        let spec = sampler.run(i);
        let Ok(s) = sampler.scenario(&spec) else { return Outcome::Skipped };
        let m = simulate(&s, &opts, &mut NoObserver);
        let t = simulate(&tight(&s), &opts, &mut NoObserver);
        let (m, t) = match (m, t) {
            (Ok(m), Ok(t)) => (m, t),
            (Err(_), Err(_)) => return Outcome::Skipped,
            (m, t) => {
                let side = |r: &Result<Metrics, RunError>| r.as_ref().map_or_else(|_| failed(), verdict);
                let why = match (&m, &t) {
                    (Err(e), _) => format!("the run failed numerically: {e}"),
                    (_, Err(e)) => format!("the tight run failed numerically: {e}"),
                    _ => unreachable!(),
                };
                return Outcome::Differs(VerdictDifference {
                    index: i,
                    run: side(&m),
                    tight: side(&t),
                    ill_conditioned: false,
                    evidence: vec![why],
                });
            }
        };
        let (a, b) = (verdict(&m), verdict(&t));
        if a == b {
            return Outcome::Same;
        }
        let (ill, evidence) = match ensemble(&s, members, &opts) {
            Err(e) => (false, vec![format!("an ensemble member failed numerically: {e}")]),
            Ok(e) => {
                let differing =
                    tcs_core::Risk::ALL.into_iter().filter(|&r| m.risks.get(r).is_some() != t.risks.get(r).is_some());
                let evidence: Vec<Option<String>> = differing.map(|r| risk_ill_conditioned(&e, r)).collect();
                (evidence.iter().all(Option::is_some), evidence.into_iter().flatten().collect())
            }
        };
        Outcome::Differs(VerdictDifference { index: i, run: a, tight: b, ill_conditioned: ill, evidence })
    };
    let kept: Vec<(u64, Outcome)> = (0..c.total_runs())
        .into_par_iter()
        .filter_map(|i| {
            let r = compare(i);
            on_run(i);
            (!matches!(r, Outcome::Same)).then_some((i, r))
        })
        .collect();
    let mut rep = VerdictReport {
        runs: c.total_runs(),
        not_compared: Vec::new(),
        differences: Vec::new(),
        ensemble_members: members,
    };
    for (i, r) in kept {
        match r {
            Outcome::Skipped => rep.not_compared.push(i),
            Outcome::Differs(d) => rep.differences.push(d),
            Outcome::Same => {}
        }
    }
    rep
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_come_from_the_units_in_the_names() {
        assert_eq!(Kind::of("psi1_max_deg"), Some(Kind::Angle));
        assert_eq!(Kind::of("tug_euler_max_abs_deg[2]"), Some(Kind::Angle));
        assert_eq!(Kind::of("bridle_tension_max_n[0]"), Some(Kind::Tension));
        assert_eq!(Kind::of("tether_slack.depth_max_m"), Some(Kind::Distance));
        assert_eq!(Kind::of("tether_slack.retaut_jump_max_n"), Some(Kind::Tension));
        assert_eq!(Kind::of("bridle_slack.first_episode_t_s"), Some(Kind::Time));
        assert_eq!(Kind::of("risks.collision"), Some(Kind::Time));
        assert_eq!(Kind::of("final.fuel_used_kg"), Some(Kind::Mass));
        assert_eq!(Kind::of("tether_slack.severity"), Some(Kind::Ratio));
        assert_eq!(Kind::of("tether_slack.episodes"), Some(Kind::Count));
        assert_eq!(Kind::of("final.e"), Some(Kind::Dimensionless));
        assert_eq!(Kind::of("solver.steps"), None);
    }

    fn metrics() -> Metrics {
        let s = Scenario { duration_s: Some(20.0), ..Default::default() };
        simulate(&s, &RunOptions::default(), &mut NoObserver).unwrap()
    }

    #[test]
    fn a_metric_within_tol_passes_and_one_past_it_fails() {
        let tight = metrics();
        let mut run = tight.clone();
        // psi1 at 0.9 and 1.1 of its tolerance (floor 1e-3° or 1e-4 rel).
        let tol = (REL_TOL * tight.psi1_max_deg.abs()).max(1e-3);
        run.psi1_max_deg = tight.psi1_max_deg + 0.9 * tol;
        let r = check(&run, std::slice::from_ref(&tight));
        assert!(r.ok(), "{:?}", r.failures().collect::<Vec<_>>());
        run.psi1_max_deg = tight.psi1_max_deg + 1.1 * tol;
        let r = check(&run, std::slice::from_ref(&tight));
        let f: Vec<_> = r.failures().map(|c| c.metric.as_str()).collect();
        assert_eq!(f, ["psi1_max_deg"]);
    }

    #[test]
    fn an_ill_conditioned_metric_must_lie_in_the_widened_range() {
        let tight = metrics();
        let mut wide = tight.clone();
        wide.distance_min_m += 0.5; // ensemble spread 0.5 m ≫ 1e-4·d or 1e-4 m
        let ensemble = [tight.clone(), wide];
        let mut run = tight.clone();
        run.distance_min_m += 0.3;
        let r = check(&run, &ensemble);
        let c = r.checks.iter().find(|c| c.metric == "distance_min_m").unwrap();
        assert!(c.ill_conditioned && c.ok, "{c:?}");
        run.distance_min_m = tight.distance_min_m + 0.6;
        let r = check(&run, &ensemble);
        let c = r.checks.iter().find(|c| c.metric == "distance_min_m").unwrap();
        assert!(c.ill_conditioned && !c.ok, "{c:?}");
    }

    #[test]
    fn a_discrete_difference_fails_unless_the_ensemble_shows_it() {
        let tight = metrics();
        let mut run = tight.clone();
        run.tether_slack.first_episode_t_s = Some(3.0);
        let r = check(&run, std::slice::from_ref(&tight));
        assert!(!r.ok());
        let mut other = tight.clone();
        other.tether_slack.first_episode_t_s = Some(3.0);
        let r = check(&run, &[tight.clone(), other]);
        assert!(r.ok(), "{:?}", r.failures().collect::<Vec<_>>());
    }

    #[test]
    fn a_value_present_in_some_members_only_is_checked_against_their_range() {
        let mut tight = metrics();
        tight.tether_slack.first_episode_t_s = Some(123.4561);
        let mut absent = tight.clone();
        absent.tether_slack.first_episode_t_s = None;
        let ensemble = [tight.clone(), absent];
        let mut run = tight.clone();
        // 0.6 ms off the tight run's, within its tolerance (1e-4 relative:
        // 12 ms); 44 ms off is beyond it.
        run.tether_slack.first_episode_t_s = Some(123.4567);
        let c = |r: &ContractReport| {
            r.checks.iter().find(|c| c.metric == "tether_slack.first_episode_t_s").cloned().unwrap()
        };
        let r = check(&run, &ensemble);
        assert!(c(&r).ill_conditioned && c(&r).ok, "{:?}", c(&r));
        run.tether_slack.first_episode_t_s = Some(123.5);
        assert!(!c(&check(&run, &ensemble)).ok);
        run.tether_slack.first_episode_t_s = None;
        assert!(c(&check(&run, &ensemble)).ok, "null is some member's value");
        // A null where every member has a number fails, not ill-conditioned.
        let r = check(&run, std::slice::from_ref(&tight));
        assert!(!c(&r).ok && !c(&r).ill_conditioned, "{:?}", c(&r));
    }

    #[test]
    fn the_perturbation_is_relative_and_keeps_unit_quaternions() {
        let s = Scenario::default();
        let m = tcs_core::Model::new(&s);
        let y0 = m.initial_state(&s);
        let mut y = y0;
        perturbation(3).apply(&mut y);
        for i in 0..y.len() {
            assert!((y[i] - y0[i]).abs() <= 2e-9 * y0[i].abs() + 1e-15, "component {i}");
        }
        for q in [tcs_core::model::idx::Q1, tcs_core::model::idx::Q2] {
            let n: f64 = (q..q + 4).map(|k| y[k] * y[k]).sum();
            assert!((n - 1.0).abs() < 1e-15);
        }
        assert_ne!(y, y0);
    }
}
