//! The accuracy contract: what "accurate enough" means for a run and for a
//! campaign, in the terms an analyst decides by, checked by `tcs bench`, by
//! the convergence tests and, for verdicts, over a whole campaign
//! (`tcs bench --verdicts`).
//!
//! # The contract
//! A run at the default tolerance is compared with a **tight run** of the
//! same scenario (DOPRI5, an independent explicit method, at 1000× tighter
//! rtol and atol; [`tight`]). Every metric of `metrics.json` (the solver's
//! work counts aside) must lie within
//!
//! > tol = max(rel · |tight value|, floor of its kind)
//!
//! of the tight value. The relative part `rel` is the class of what the
//! metric is for ([`Class`]):
//!
//! | class | metrics | rel |
//! |---|---|---|
//! | physical extremes | the tensions, distances, angles and final state a designer reads (`tether_tension_max_n`, `distance_min_m`, `psi1_max_deg`, a slack's depth and re-tautening jump, …) | 1e-4 |
//! | decisions | each risk's deciding margin not already an extreme (the slack severities) and the risks' first times | 1e-3 |
//! | operations | the slack episodes' summed and longest durations, their first time and their counts | 1e-2 |
//!
//! and the floor is the decision scale of the kind of quantity, read off
//! the unit in the metric's name:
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
//! Every discrete result (end reason, whether a value exists, e.g. a first
//! slack time, graveyard reached) must be the tight run's.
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
//! **A campaign** ([`verdict_check`]): every run at the campaign's own
//! tolerance and tight.
//! - *Verdicts*: a run whose set of risks differs from the tight run's is
//!   allowed when its own ensemble shows the verdict ill-conditioned (for
//!   every risk on which they differ, the members disagree on it, or its
//!   first time or its deciding margin spreads over more than its tol:
//!   [`risk_ill_conditioned`]); the others, *violations*, are at most 1 per
//!   1 000 runs ([`MAX_VIOLATIONS_PER_RUN`]).
//! - *Decisions*: each counted risk's deciding margin where the risk did
//!   not occur (how close the run came), and its first time where it did
//!   (when), within max(1e-3 relative, its unit floor) of the tight run's,
//!   or else ill-conditioned in the run's ensemble (a wider spread); the
//!   others are violations too. A margin far past its threshold (a
//!   tumbling tug's attitude, a slack's severity of 300) decides nothing
//!   the verdict does not, and is chaotic: it is not compared.
//! - *Probabilities*: every risk's probability at every thrust level (and
//!   variant) within 0.1 of its Wilson 95% half-width of the tight
//!   campaign's, once the runs whose flip is ill-conditioned are set aside
//!   (they flip between members of one tight ensemble too: a rare risk's
//!   half-width at 150 runs is 2–3 runs' worth, and one chaotic collision
//!   would use it all).
//!
//! Measured: in the nightly campaign the runs whose verdicts move are
//! chaotic ones — run 199's collision comes at 1127–1151 s across 8
//! members.

use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;
use tcs_core::params::Method;
use tcs_core::sim::Perturbation;
use tcs_core::{simulate, Metrics, NoObserver, RiskSet, RunError, RunOptions, Scenario};

pub use crate::outputs::tolerance::{margin_tol, Class, Kind, DECISION_REL_TOL, OPERATIONAL_REL_TOL, REL_TOL};

/// Verdict and margin violations allowed per run of a campaign (1 per 1 000).
pub const MAX_VIOLATIONS_PER_RUN: f64 = 1e-3;
/// A risk probability may differ from the tight campaign's by this
/// fraction of its Wilson 95% half-width.
pub const PROBABILITY_HALF_WIDTHS: f64 = 0.1;

/// Relative size of the initial-state perturbations of the ensemble.
pub const PERTURBATION_REL: f64 = 1e-9;
/// The tight run's tolerance: this many times tighter than the run's.
pub const TIGHTER: f64 = 1000.0;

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
    pub class: Class,
    /// The run's value (numbers; `null` for a discrete metric).
    pub value: Option<f64>,
    pub tight: Option<f64>,
    /// The tolerance, max(rel·|tight|, floor).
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
        let class = Class::of(&name);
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
                let tol = kind.tol(class, *y);
                let (lo, hi) = range(nums);
                let ill = hi - lo > tol;
                let score = if ill { ((lo - tol - x).max(x - hi - tol).max(0.0)) / tol } else { (x - y).abs() / tol };
                let ok = if ill { score == 0.0 } else { score <= 1.0 };
                MetricCheck {
                    metric: name,
                    kind,
                    class,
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
                let tol = kind.tol(class, scale);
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
                    class,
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
/// contract's tolerance for it (max(1e-3 relative, 1e-3 s)) among the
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
        if hi - lo > Kind::Time.tol(Class::Decision, t0) {
            return Some(format!("{name}: its first time spreads {lo:.3}–{hi:.3} s over the ensemble"));
        }
    }
    let (lo, hi) = range(ensemble.iter().map(|m| m.deciding().of(r)));
    let tol = deciding_kind(r).tol(Class::Decision, ensemble[0].deciding().of(r));
    (hi - lo > tol).then(|| format!("{name}: its deciding margin spreads {lo:.6}–{hi:.6} (tol {tol:.1e})"))
}

/// One campaign run on which a counted risk's deciding margin (where the
/// risk did not occur) or its first time (where it did) differs from the
/// tight run's by more than its tol.
#[derive(Debug, Clone, Serialize)]
pub struct MarginDifference {
    pub index: u64,
    pub risk: String,
    /// `margin` (the risk absent on both sides) or `first_time_s` (present
    /// on both).
    pub quantity: String,
    pub run: f64,
    pub tight: f64,
    /// max(1e-3·|tight|, the unit floor).
    pub tol: f64,
    /// The margin spreads wider than its tol over the run's ensemble.
    pub ill_conditioned: bool,
    pub evidence: Option<String>,
}

/// One risk's probability at one thrust level (and variant) at the run's
/// tolerance and tight.
#[derive(Debug, Clone, Serialize)]
pub struct ProbabilityCheck {
    pub variant: usize,
    pub thrust_n: f64,
    pub risk: String,
    pub runs: u64,
    pub count: u64,
    pub tight_count: u64,
    /// Runs of this risk and level whose flip is ill-conditioned.
    pub ill_conditioned_flips: u64,
    /// The tight count's Wilson 95% half-width, as a probability.
    pub half_width: f64,
    /// (|count − tight count| − ill-conditioned flips)⁺ / runs, over the
    /// half-width: ≤ [`PROBABILITY_HALF_WIDTHS`] passes.
    pub score: f64,
    pub ok: bool,
}

/// The campaign part of the contract.
#[derive(Debug, Clone, Serialize)]
pub struct VerdictReport {
    pub runs: u64,
    /// Runs that could not be compared (an invalid sample, or a numerical
    /// failure of both the run and its tight run), by index.
    pub not_compared: Vec<u64>,
    pub differences: Vec<VerdictDifference>,
    pub margin_differences: Vec<MarginDifference>,
    pub probabilities: Vec<ProbabilityCheck>,
    pub ensemble_members: usize,
}

impl VerdictReport {
    /// Verdict differences that are not ill-conditioned.
    pub fn violations(&self) -> usize {
        self.differences.iter().filter(|d| !d.ill_conditioned).count()
    }

    /// Deciding-margin differences that are not ill-conditioned.
    pub fn margin_violations(&self) -> usize {
        self.margin_differences.iter().filter(|d| !d.ill_conditioned).count()
    }

    /// The violations the contract allows: 1 per 1 000 runs.
    pub fn allowed_violations(&self) -> usize {
        (self.runs as f64 * MAX_VIOLATIONS_PER_RUN).floor() as usize
    }

    /// Probabilities off by more than [`PROBABILITY_HALF_WIDTHS`] of their half-width.
    pub fn probability_failures(&self) -> impl Iterator<Item = &ProbabilityCheck> {
        self.probabilities.iter().filter(|p| !p.ok)
    }

    pub fn ok(&self) -> bool {
        self.violations() + self.margin_violations() <= self.allowed_violations()
            && self.probability_failures().next().is_none()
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
struct Outcome {
    /// (variant, thrust index, risks at the run's tolerance, tight risks,
    /// risks whose flip is ill-conditioned) as bit sets; `None`: not
    /// comparable (an invalid sample, which the campaign refuses too, or a
    /// numerical failure in both the run and its tight run).
    sets: Option<(usize, usize, u8, u8, u8)>,
    difference: Option<VerdictDifference>,
    margins: Vec<MarginDifference>,
}

fn bits(m: &Metrics) -> u8 {
    tcs_core::Risk::ALL.into_iter().filter(|&r| m.risks.get(r).is_some()).fold(0, |b, r| b | 1 << r.index())
}

/// What decides a counted risk: where it did not occur, how close its
/// margin came; where it occurred, when (its first time). A margin far past
/// its threshold decides nothing more.
fn decision_quantity(r: tcs_core::Risk, x: &Metrics) -> f64 {
    match x.risks.get(r) {
        Some(t) => t,
        None => x.deciding().of(r),
    }
}

/// The tolerance of [`decision_quantity`] (decision class, 1e-3).
fn decision_tol(r: tcs_core::Risk, occurred: bool, reference: f64) -> f64 {
    if occurred {
        Kind::Time.tol(Class::Decision, reference)
    } else {
        deciding_kind(r).tol(Class::Decision, reference)
    }
}

/// The counted risks with the same verdict in the run and its tight run
/// whose deciding quantity differs by more than its tolerance (a NaN
/// difference counts), each with whether it occurred.
fn decisions_off(counted: RiskSet, m: &Metrics, t: &Metrics) -> Vec<(tcs_core::Risk, bool)> {
    tcs_core::Risk::ALL
        .into_iter()
        .filter(|&r| counted.contains(r) && m.risks.get(r).is_some() == t.risks.get(r).is_some())
        .map(|r| (r, t.risks.get(r).is_some()))
        .filter(|&(r, occurred)| {
            let (a, b) = (decision_quantity(r, m), decision_quantity(r, t));
            let within = (a - b).abs().partial_cmp(&decision_tol(r, occurred, b)).is_some_and(|o| o.is_le());
            (a.is_finite() || b.is_finite()) && !within
        })
        .collect()
}

/// The decision differences of run `i`, each judged ill-conditioned or not
/// by the tight run's ensemble.
fn margin_differences(
    i: u64,
    off: &[(tcs_core::Risk, bool)],
    m: &Metrics,
    t: &Metrics,
    ens: &Result<Vec<Metrics>, RunError>,
) -> Vec<MarginDifference> {
    let mut margins = Vec::new();
    for &(r, occurred) in off {
        let (a, b) = (decision_quantity(r, m), decision_quantity(r, t));
        let tol = decision_tol(r, occurred, b);
        let what = if occurred { "first time" } else { "deciding margin" };
        let evidence = match ens {
            Err(e) => Some(format!("an ensemble member failed numerically: {e}")),
            Ok(e) => {
                let (lo, hi) = range(e.iter().map(|x| decision_quantity(r, x)));
                let present = e.iter().filter(|x| x.risks.get(r).is_some()).count();
                if present != 0 && present != e.len() {
                    Some(format!("{}: {present} of {} ensemble members have it", r.name(), e.len()))
                } else {
                    (hi - lo > tol).then(|| format!("{}: its {what} spreads {lo:.6}–{hi:.6}", r.name()))
                }
            }
        };
        let ill = ens.is_ok() && evidence.is_some();
        margins.push(MarginDifference {
            index: i,
            risk: r.name().into(),
            quantity: if occurred { "first_time_s" } else { "margin" }.into(),
            run: a,
            tight: b,
            tol,
            ill_conditioned: ill,
            evidence,
        });
    }
    margins
}

/// Compares one run with its tight run (and, where they differ, with the
/// tight run's ensemble).
fn compare(sampler: &crate::design::sampling::Sampler<'_>, i: u64, opts: &RunOptions, members: usize) -> Outcome {
    let none = Outcome { sets: None, difference: None, margins: Vec::new() };
    let failed = || vec!["numerical_failure".to_string()];
    let spec = sampler.run(i);
    let Ok(s) = sampler.scenario(&spec) else { return none };
    let m = simulate(&s, opts, &mut NoObserver);
    let t = simulate(&tight(&s), opts, &mut NoObserver);
    let (m, t) = match (m, t) {
        (Ok(m), Ok(t)) => (m, t),
        (Err(_), Err(_)) => return none,
        (m, t) => {
            let side = |r: &Result<Metrics, RunError>| r.as_ref().map_or_else(|_| failed(), verdict);
            let why = match (&m, &t) {
                (Err(e), _) => format!("the run failed numerically: {e}"),
                (_, Err(e)) => format!("the tight run failed numerically: {e}"),
                _ => unreachable!(),
            };
            let sets = |r: &Result<Metrics, RunError>| r.as_ref().map_or(0, bits);
            return Outcome {
                sets: Some((spec.variant, spec.thrust_index, sets(&m), sets(&t), 0)),
                difference: Some(VerdictDifference {
                    index: i,
                    run: side(&m),
                    tight: side(&t),
                    ill_conditioned: false,
                    evidence: vec![why],
                }),
                margins: Vec::new(),
            };
        }
    };
    let off = decisions_off(sampler.counted(), &m, &t);
    let differs = bits(&m) != bits(&t);
    if !differs && off.is_empty() {
        return Outcome { sets: Some((spec.variant, spec.thrust_index, bits(&m), bits(&t), 0)), ..none };
    }
    let ens = ensemble(&s, members, opts);
    let margins = margin_differences(i, &off, &m, &t, &ens);
    let mut ill_bits = 0u8;
    let difference = differs.then(|| {
        let (ill, evidence) = match &ens {
            Err(e) => (false, vec![format!("an ensemble member failed numerically: {e}")]),
            Ok(e) => {
                let differing: Vec<tcs_core::Risk> = tcs_core::Risk::ALL
                    .into_iter()
                    .filter(|&r| m.risks.get(r).is_some() != t.risks.get(r).is_some())
                    .collect();
                let evidence: Vec<Option<String>> = differing.iter().map(|&r| risk_ill_conditioned(e, r)).collect();
                for (r, ev) in differing.iter().zip(&evidence) {
                    if ev.is_some() {
                        ill_bits |= 1 << r.index();
                    }
                }
                (evidence.iter().all(Option::is_some), evidence.into_iter().flatten().collect())
            }
        };
        VerdictDifference { index: i, run: verdict(&m), tight: verdict(&t), ill_conditioned: ill, evidence }
    });
    Outcome { sets: Some((spec.variant, spec.thrust_index, bits(&m), bits(&t), ill_bits)), difference, margins }
}

/// Each risk's probability per variant and thrust level, at the run's
/// tolerance and tight, from the runs' risk sets.
fn probabilities(c: &crate::Campaign, sets: &[(usize, usize, u8, u8, u8)]) -> Vec<ProbabilityCheck> {
    let levels = &c.file.thrust_n;
    let variants = sets.iter().map(|s| s.0 + 1).max().unwrap_or(0);
    let mut out = Vec::new();
    for v in 0..variants {
        for (li, &thrust_n) in levels.iter().enumerate() {
            let here: Vec<_> = sets.iter().filter(|s| s.0 == v && s.1 == li).collect();
            let n = here.len() as u64;
            if n == 0 {
                continue;
            }
            for r in tcs_core::Risk::ALL {
                let bit = 1u8 << r.index();
                let count = here.iter().filter(|s| s.2 & bit != 0).count() as u64;
                let tight_count = here.iter().filter(|s| s.3 & bit != 0).count() as u64;
                let ill = here.iter().filter(|s| s.4 & bit != 0).count() as u64;
                let [lo, hi] = crate::outputs::stats::wilson(tight_count, n, 1.96).expect("n > 0");
                let half_width = 0.5 * (hi - lo);
                let excess = (count.abs_diff(tight_count).saturating_sub(ill)) as f64 / n as f64;
                let score = excess / half_width;
                out.push(ProbabilityCheck {
                    variant: v,
                    thrust_n,
                    risk: r.name().into(),
                    runs: n,
                    count,
                    tight_count,
                    ill_conditioned_flips: ill,
                    half_width,
                    score,
                    ok: score <= PROBABILITY_HALF_WIDTHS,
                });
            }
        }
    }
    out
}

/// Runs every run of `c` at its own tolerance and tight; for each run
/// whose risk set or a counted risk's deciding margin differs, an
/// ensemble of `members` tight runs. A run that stops at its first risk
/// (`stop_at_first_risk`) is compared on the risks found up to there. A
/// run that fails numerically on one side only, or whose ensemble fails,
/// is a violation (its verdict is `numerical_failure` on that side). Only
/// the differences and a byte of risks per run are kept in memory.
pub fn verdict_check(c: &crate::Campaign, members: usize, on_run: &(dyn Fn(u64) + Sync)) -> VerdictReport {
    let sampler = crate::design::sampling::Sampler::new(c);
    let stop: Option<RiskSet> = c.file.stop_at_first_risk.then_some(sampler.counted());
    let opts = RunOptions { stop_at_first_of: stop, ..RunOptions::default() };
    let outcomes: Vec<(u64, Outcome)> = (0..c.total_runs())
        .into_par_iter()
        .map(|i| {
            let r = compare(&sampler, i, &opts, members);
            on_run(i);
            (i, r)
        })
        .collect();
    let mut rep = VerdictReport {
        runs: c.total_runs(),
        not_compared: Vec::new(),
        differences: Vec::new(),
        margin_differences: Vec::new(),
        probabilities: Vec::new(),
        ensemble_members: members,
    };
    let mut sets = Vec::with_capacity(outcomes.len());
    for (i, o) in outcomes {
        match o.sets {
            None => rep.not_compared.push(i),
            Some(s) => sets.push(s),
        }
        rep.differences.extend(o.difference);
        rep.margin_differences.extend(o.margins);
    }
    rep.probabilities = probabilities(c, &sets);
    rep
}

/// The chaos calibration of a campaign's output (`tcs regress
/// --calibrate`): `members` replicas of every run of `c` with its initial
/// state perturbed by [`PERTURBATION_REL`] (member k by the ensemble's
/// perturbation k), and each margin quantile's largest distance from
/// `base`, the output's own summary. `on_run` is called once per run done.
pub fn chaos_calibration(
    c: &crate::Campaign,
    base: &crate::outputs::report::Summary,
    members: usize,
    on_run: &(dyn Fn() + Sync),
) -> crate::outputs::regress::Chaos {
    let sampler = crate::design::sampling::Sampler::new(c);
    let summaries: Vec<crate::outputs::report::Summary> = (1..=members.max(1))
        .map(|k| {
            let records: Vec<crate::run::record::RunRecord> = (0..c.total_runs())
                .into_par_iter()
                .map(|i| {
                    let r =
                        crate::run::record::execute_perturbed(&sampler, i, c.file.stop_at_first_risk, perturbation(k));
                    on_run();
                    r
                })
                .collect();
            crate::outputs::report::build(c, records).1
        })
        .collect();
    crate::outputs::regress::Chaos::from_summaries(base, &summaries, PERTURBATION_REL)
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
        // 0.6 ms off the tight run's, within its tolerance (an operational
        // time: 1e-2 relative, 1.23 s); 1.54 s off is beyond it.
        run.tether_slack.first_episode_t_s = Some(123.4567);
        let c = |r: &ContractReport| {
            r.checks.iter().find(|c| c.metric == "tether_slack.first_episode_t_s").cloned().unwrap()
        };
        let r = check(&run, &ensemble);
        assert!(c(&r).ill_conditioned && c(&r).ok, "{:?}", c(&r));
        run.tether_slack.first_episode_t_s = Some(125.0);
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
