//! Rare-event and sensitivity studies on the engine: `tcs rare` and
//! `tcs sensitivity`.
//!
//! A study file is a campaign file (name, seed, thrust levels, base,
//! dispersions, thresholds, counted risks) with one more block, `rare` or
//! `sensitivity`, and without the campaign's own sampling fields
//! (`samples`, `sampler`, `risk_map`, `stop_at_first_risk`), which the
//! study's method replaces.
//!
//! - **Rare** ([`RareBlock`]): per thrust level, the probability of one
//!   risk (or of "any" counted risk) by subset simulation or importance
//!   sampling ([`crate::studies::rare`]). The limit-state function of a run is its
//!   performance value ([`crate::run::record::PerformanceValues`]: ≥ 0 exactly
//!   when the risk occurred); each dispersion maps from a standard normal
//!   u by x = F⁻¹(Φ(u)) ([`standard_to_value`]; a normal directly as
//!   mean + std·u, exact in the far tails). A run stops at the first of the
//!   estimated risks: beyond it only the sign of g matters, and it is known.
//! - **Sensitivity** ([`SensitivityBlock`]): per thrust level, Saltelli's
//!   design of N(d + 2) runs ([`crate::studies::sensitivity`]) and the first-order
//!   and total Sobol' indices of every margin, every performance value and
//!   every risk indicator (0/1) with respect to every dispersed input.
//!
//! Both journal every run to `evaluations.jsonl` (one line per run: its
//! thrust level, key, standard or unit coordinates and the full run
//! record), append-only as the campaign runner does. The methods ask for
//! the same keys with the same coordinates whatever the thread count, so
//! `--resume` replays the journal (checking each coordinate bit for bit)
//! and simulates only what is missing: an interrupted study ends with the
//! same bytes as an uninterrupted one. When a study completes the journal
//! is rewritten in key order.
//!
//! A run that fails numerically (or a sample that makes the scenario
//! non-physical) stops the study with an error that names the run and its
//! values; the run stays in the journal, and the study's thrust levels
//! already done stay in `rare.json` / `sensitivity.json` only once all are
//! done (the journal keeps every run).

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use tcs_core::{Risk, RiskSet};

use crate::design::normal::{normal_cdf, normal_quantile};
use crate::design::sampling::{quantile, RunSpec, Sampler};
use crate::design::spec::{Campaign, CampaignFile, Distribution, NormalSpec, SpecError};
use crate::error::RunnerError;
use crate::run::record::{execute_spec, Margin, RunRecord, Status};
use crate::run::runner::{readable, short_hash, SCHEMA_VERSION, TCS_VERSION};
use crate::studies::rare::{self, ImportanceOptions, Key, Mcmc, SubsetLevel, SubsetOptions, FORM_LEVEL, IS_LEVEL};
use crate::studies::sensitivity::{self, MAX_INPUTS};
use crate::studies::EstimateError;
use tcs_io::fsio::{self, FsError};
use tcs_io::limits::MAX_RUNS;

/// The journal of a study's runs.
pub const EVALUATIONS: &str = "evaluations.jsonl";
pub const STUDY_MANIFEST: &str = "study.json";
pub const RARE_JSON: &str = "rare.json";
pub const SENSITIVITY_JSON: &str = "sensitivity.json";
/// Scenario files of failure samples, ready for `tcs simulate`.
pub const FAILURES_DIR: &str = "failures";
/// Every file name a study writes in its folder.
pub const STUDY_OUTPUT_NAMES: [&str; 5] = [EVALUATIONS, STUDY_MANIFEST, RARE_JSON, SENSITIVITY_JSON, "study_file.json"];

/// At most this many samples per subset level.
pub const MAX_SAMPLES_PER_LEVEL: usize = 100_000;
/// At most this many intermediate levels.
pub const MAX_LEVELS: usize = 50;
/// At most this many design-point iterations.
pub const MAX_FORM_ITERATIONS: usize = 1_000;
/// At most this many failure scenario files per thrust level.
pub const MAX_FAILURE_SCENARIOS: usize = 1_000;

fn err(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError { field: field.into(), message: message.into() }
}

/// Estimation method of a rare study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RareMethod {
    #[default]
    SubsetSimulation,
    ImportanceSampling,
}

/// Subset simulation settings (the seed is the study's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubsetSettings {
    pub samples_per_level: usize,
    pub p0: f64,
    pub mcmc: Mcmc,
    pub proposal_std: f64,
    pub max_levels: usize,
}

impl Default for SubsetSettings {
    fn default() -> Self {
        let o = SubsetOptions::default();
        Self {
            // 1100, not the library's 1000: the smallest N that meets
            // P ≈ 1e-4 at CoV ≤ 0.3 within 5 000 runs (rare.rs,
            // `performance_target`).
            samples_per_level: 1100,
            p0: o.p0,
            mcmc: o.mcmc,
            proposal_std: o.proposal_std,
            max_levels: 12,
        }
    }
}

/// Importance sampling settings (the seed is the study's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportanceSettings {
    pub samples: usize,
    pub max_iter: usize,
    /// Central-difference step of the design-point search in standard
    /// normal units (relative to 1 + ‖u‖); larger than the function-level
    /// default because a run's margin is smooth only to the integrator's
    /// tolerance.
    pub fd_step: f64,
    /// Longest step of the design-point search (standard normal units).
    pub max_step: f64,
    /// Convergence tolerance of the design-point search (standard normal
    /// units; 1e-4 moves P by about β·1e-4 relative).
    pub tol: f64,
}

impl Default for ImportanceSettings {
    fn default() -> Self {
        Self { samples: 2000, max_iter: 50, fd_step: 1e-3, max_step: 1.0, tol: 1e-4 }
    }
}

/// The `rare` block of a study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RareBlock {
    /// A risk name, or `any` for any of the file's counted `risks`.
    pub risk: String,
    #[serde(default)]
    pub method: RareMethod,
    #[serde(default)]
    pub subset: SubsetSettings,
    #[serde(default)]
    pub importance: ImportanceSettings,
    /// Failure samples written as scenario files, per thrust level.
    #[serde(default = "default_failure_scenarios")]
    pub failure_scenarios: usize,
}

fn default_failure_scenarios() -> usize {
    10
}

/// The `sensitivity` block of a study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensitivityBlock {
    /// Base points N: each thrust level costs N(d + 2) runs.
    pub samples: usize,
    /// Bootstrap resamples for the 95% intervals.
    #[serde(default = "default_bootstrap")]
    pub bootstrap: usize,
    /// `none` (default): indices of the outputs themselves; `rank`: of
    /// their ranks over the level's runs (robust to heavy tails; they say
    /// which inputs order an output, not which carry its variance).
    #[serde(default)]
    pub transform: OutputTransform,
}

/// How a sensitivity study transforms each output before its indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputTransform {
    #[default]
    None,
    Rank,
}

fn default_bootstrap() -> usize {
    200
}

/// What a study computes.
#[derive(Debug, Clone, PartialEq)]
pub enum StudyKind {
    Rare(RareBlock),
    Sensitivity(SensitivityBlock),
}

impl StudyKind {
    pub fn block_name(&self) -> &'static str {
        match self {
            Self::Rare(_) => "rare",
            Self::Sensitivity(_) => "sensitivity",
        }
    }
}

/// A validated study.
#[derive(Debug, Clone)]
pub struct Study {
    pub campaign: Campaign,
    pub kind: StudyKind,
    /// The estimated risks of a rare study (`any`: the counted set).
    pub risks: RiskSet,
    /// `rare.risk` as written (`any` or a risk name).
    pub risk_name: String,
    /// SHA-256 of the campaign hash and the block.
    pub hash: String,
    /// The file as parsed, for the folder's copy.
    pub value: Value,
}

/// Fields of a campaign file that a study does not use.
const CAMPAIGN_ONLY: [&str; 4] = ["samples", "sampler", "risk_map", "stop_at_first_risk"];

impl Study {
    /// Validates a study file (parsed JSON) with its block `rare` or
    /// `sensitivity`; errors name the field.
    #[expect(clippy::too_many_lines, reason = "every field's check of both study blocks, each naming its field")]
    pub fn from_value(mut v: Value, block: &str) -> Result<Self, SpecError> {
        let value = v.clone();
        let obj = v.as_object_mut().ok_or_else(|| err("", "a study file is a JSON object"))?;
        for k in CAMPAIGN_ONLY {
            if obj.contains_key(k) {
                return Err(err(
                    k,
                    format!("a {block} study does not use the campaign field `{k}` (its method makes the samples)"),
                ));
            }
        }
        let other = if block == "rare" { "sensitivity" } else { "rare" };
        if obj.contains_key(other) {
            return Err(err(
                other,
                format!("a {block} study file has no `{other}` block (run `tcs {other}` on its own file)"),
            ));
        }
        let b =
            obj.remove(block).ok_or_else(|| err(block, format!("missing: a {block} study needs a `{block}` block")))?;
        obj.insert("samples".into(), Value::from(1));
        let file: CampaignFile = serde_path_to_error::deserialize(Value::Object(obj.clone()))
            .map_err(|e| err(e.path().to_string(), e.into_inner().to_string()))?;
        if file.variants.is_some() {
            return Err(err("variants", "a study analyses one design: run the variants as a campaign"));
        }
        let campaign = Campaign::new(file)?;
        let named = |e: serde_path_to_error::Error<serde_json::Error>| {
            let p = e.path().to_string();
            err(if p == "." { block.to_string() } else { format!("{block}.{p}") }, e.into_inner().to_string())
        };
        let d = campaign.dims.len();
        if d == 0 {
            return Err(err("dispersions", "a study needs at least one dispersed (non-fixed) field"));
        }
        let runs_limit = |runs: u128, what: &str| {
            if runs > MAX_RUNS as u128 {
                Err(err(what, format!("at most {runs} runs exceed the limit of {MAX_RUNS}")))
            } else {
                Ok(())
            }
        };
        let levels = campaign.file.thrust_n.len() as u128;
        let (kind, risks, risk_name) = if block == "rare" {
            let r: RareBlock = serde_path_to_error::deserialize(b.clone()).map_err(named)?;
            let risks = if r.risk == "any" {
                campaign.counted
            } else {
                let risk = Risk::from_name(&r.risk).ok_or_else(|| {
                    let all: Vec<&str> = Risk::ALL.iter().map(|r| r.name()).collect();
                    err("rare.risk", format!("unknown risk `{}`; `any` or one of: {}", r.risk, all.join(", ")))
                })?;
                [risk].into_iter().collect()
            };
            for dim in &campaign.dims {
                if let Distribution::Grid(_) = dim.dist {
                    return Err(err(
                        format!("dispersions.{}", dim.path),
                        "a rare study needs continuous distributions (uniform, normal, log_uniform), not a grid",
                    ));
                }
            }
            let s = r.subset;
            let o = SubsetOptions {
                samples_per_level: s.samples_per_level,
                p0: s.p0,
                mcmc: s.mcmc,
                proposal_std: s.proposal_std,
                max_levels: s.max_levels,
                seed: 0,
            };
            o.chains().map_err(|m| err("rare.subset", m.to_string()))?;
            if s.samples_per_level > MAX_SAMPLES_PER_LEVEL {
                return Err(err("rare.subset.samples_per_level", format!("at most {MAX_SAMPLES_PER_LEVEL}")));
            }
            if s.max_levels > MAX_LEVELS {
                return Err(err("rare.subset.max_levels", format!("at most {MAX_LEVELS}")));
            }
            runs_limit(s.samples_per_level as u128 * (s.max_levels as u128 + 1) * levels, "rare.subset")?;
            let i = r.importance;
            if i.samples < 2 {
                return Err(err("rare.importance.samples", format!("at least 2, got {}", i.samples)));
            }
            if i.max_iter == 0 || i.max_iter > MAX_FORM_ITERATIONS {
                return Err(err(
                    "rare.importance.max_iter",
                    format!("in 1..={MAX_FORM_ITERATIONS}, got {}", i.max_iter),
                ));
            }
            if !(i.fd_step.is_finite() && i.fd_step > 0.0 && i.fd_step < 1.0) {
                return Err(err("rare.importance.fd_step", format!("in (0, 1), got {}", tcs_core::Num(i.fd_step))));
            }
            if !(i.tol.is_finite() && i.tol > 0.0 && i.tol < 1.0) {
                return Err(err("rare.importance.tol", format!("in (0, 1), got {}", tcs_core::Num(i.tol))));
            }
            if !(i.max_step.is_finite() && i.max_step > 0.0 && i.max_step <= 10.0) {
                return Err(err("rare.importance.max_step", format!("in (0, 10], got {}", tcs_core::Num(i.max_step))));
            }
            let form = i.max_iter as u128 * (2 * d as u128 + 24) + 1;
            runs_limit((i.samples as u128 + form) * levels, "rare.importance")?;
            if r.failure_scenarios > MAX_FAILURE_SCENARIOS {
                return Err(err("rare.failure_scenarios", format!("at most {MAX_FAILURE_SCENARIOS}")));
            }
            let name = r.risk.clone();
            (StudyKind::Rare(r), risks, name)
        } else {
            let s: SensitivityBlock = serde_path_to_error::deserialize(b.clone()).map_err(named)?;
            if campaign.correlation.is_some() {
                return Err(err(
                    "correlation",
                    "a sensitivity study needs independent inputs: Saltelli's estimators of Sobol' indices assume them, and under dependence neither the first-order nor the total indices keep their meaning; leave `correlation` out here (a campaign and a rare-event study honour it)",
                ));
            }
            if d > MAX_INPUTS {
                return Err(err(
                    "dispersions",
                    format!("a sensitivity study takes at most {MAX_INPUTS} dispersed fields, got {d}"),
                ));
            }
            if s.samples < 2 {
                return Err(err("sensitivity.samples", format!("at least 2, got {}", s.samples)));
            }
            runs_limit(s.samples as u128 * (d as u128 + 2) * levels, "sensitivity.samples")?;
            if s.bootstrap > 100_000 {
                return Err(err("sensitivity.bootstrap", "at most 100000"));
            }
            (StudyKind::Sensitivity(s), campaign.counted, "any".to_string())
        };
        let text = serde_json::json!({ "campaign": campaign.hash, block: b }).to_string();
        let hash = hex(&Sha256::digest(text.as_bytes()));
        Ok(Self { campaign, kind, risks, risk_name, hash, value })
    }

    /// Runs of the whole study at most.
    pub fn max_runs(&self) -> u64 {
        self.max_runs_per_level().saturating_mul(self.campaign.file.thrust_n.len() as u64)
    }

    /// Runs per thrust level at most (for progress bars).
    pub fn max_runs_per_level(&self) -> u64 {
        let d = self.campaign.dims.len() as u64;
        match &self.kind {
            StudyKind::Rare(r) => match r.method {
                RareMethod::SubsetSimulation => r.subset.samples_per_level as u64 * (r.subset.max_levels as u64 + 1),
                RareMethod::ImportanceSampling => {
                    r.importance.samples as u64 + r.importance.max_iter as u64 * (2 * d + 24) + 1
                }
            },
            StudyKind::Sensitivity(s) => s.samples as u64 * (d + 2),
        }
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// The value of a dispersion at the standard normal coordinate u:
/// x = F⁻¹(Φ(u)). A normal is mean + std·u (exact in the far tails); for
/// the others Φ(u) is taken on the side of its smaller tail, so that u = 8
/// does not round to the upper bound.
pub fn standard_to_value(d: &Distribution, u: f64) -> f64 {
    match d {
        Distribution::Normal(NormalSpec { mean, std, truncate: None }) => mean + std * u,
        Distribution::Normal(NormalSpec { mean, std, truncate: Some(_) }) if u > 0.0 => {
            // The mirror: the lower tail of the reflected distribution.
            let m = match d {
                Distribution::Normal(NormalSpec { truncate: Some([lo, hi]), .. }) => {
                    Distribution::Normal(NormalSpec { mean: -mean, std: *std, truncate: Some([-hi, -lo]) })
                }
                _ => unreachable!(),
            };
            -quantile(&m, normal_cdf(-u))
        }
        // (exp∘ln can land an ulp outside the bounds: clamped.)
        Distribution::Uniform([lo, hi]) if u > 0.0 => (hi - normal_cdf(-u) * (hi - lo)).clamp(*lo, *hi),
        Distribution::LogUniform([lo, hi]) if u > 0.0 => {
            (hi.ln() - normal_cdf(-u) * (hi.ln() - lo.ln())).exp().clamp(*lo, *hi)
        }
        Distribution::Uniform([lo, hi]) | Distribution::LogUniform([lo, hi]) => {
            quantile(d, normal_cdf(u)).clamp(*lo, *hi)
        }
        d => quantile(d, normal_cdf(u)),
    }
}

/// One line of `evaluations.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Evaluation {
    pub thrust_index: usize,
    pub key: Key,
    /// Standard normal coordinates (rare) or unit-cube coordinates
    /// (sensitivity), one per dispersed field in path order.
    pub u: Vec<f64>,
    /// The limit-state value (rare studies; null for a failed run).
    pub g: Option<f64>,
    pub record: RunRecord,
}

/// How every line of `evaluations.jsonl` begins.
const EVALUATION_START: &str = "{\"thrust_index\":";

/// Why a journal line is not an evaluation of this study.
#[derive(Debug, thiserror::Error)]
enum EvaluationError {
    /// Not a whole JSON evaluation (a torn write, when it is the last line).
    #[error("{0}")]
    Syntax(String),
    /// Whole, but its seal or its record does not hold: edited or damaged.
    #[error("{0}")]
    Damaged(String),
}

impl Evaluation {
    /// Reads one sealed journal line of the study whose hash is `key`.
    fn from_line(line: &[u8], key: &str) -> Result<Self, EvaluationError> {
        let object = match tcs_io::seal::split(line) {
            Ok((object, _)) => object,
            // Whole JSON without a seal is an edit; anything else a tear
            // (named by its syntax error).
            Err(e) => {
                return Err(match serde_json::from_slice::<Evaluation>(line) {
                    Err(syntax) if tcs_io::seal::is_torn(line) => EvaluationError::Syntax(syntax.to_string()),
                    Err(other) => EvaluationError::Damaged(other.to_string()),
                    Ok(_) => EvaluationError::Damaged(e.to_string()),
                })
            }
        };
        let e: Evaluation = serde_json::from_slice(&object).map_err(|e| EvaluationError::Syntax(e.to_string()))?;
        tcs_io::seal::open(key, line).map_err(|e| EvaluationError::Damaged(e.to_string()))?;
        e.record.check().map_err(|e| EvaluationError::Damaged(e.to_string()))?;
        Ok(e)
    }
}

/// The study folder's `study.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyManifest {
    pub schema_version: u32,
    pub kind: String,
    pub study: String,
    pub study_hash: String,
    pub seed: u64,
    pub tcs_version: String,
    pub runs_done: u64,
    pub complete: bool,
}

fn io(path: &Path, e: std::io::Error) -> RunnerError {
    RunnerError::Io { path: path.to_path_buf(), source: e }
}

/// The journal: what was run (read on resume) and the appender.
struct Journal {
    path: PathBuf,
    /// The study's hash: the key of every line's seal ([`tcs_io::seal`]).
    key: String,
    /// Each evaluation read back, with its line number.
    cache: HashMap<(usize, Key), (Evaluation, u64)>,
    /// The risk first-times of each run made by this process.
    made: Mutex<HashMap<(usize, Key), tcs_core::Risks>>,
    file: Mutex<fs::File>,
    error: Mutex<Option<RunnerError>>,
    new_runs: AtomicU64,
    /// Runs this process took from the journal.
    replayed: AtomicU64,
}

impl Journal {
    /// Reads the journal at `path` (at most `max_runs` lines of at most
    /// [`fsio::MAX_LINE_BYTES`] each: a planted or damaged file cannot
    /// exhaust memory) and opens it for appending.
    fn open(path: &Path, max_runs: u64, key: &str, levels: usize) -> Result<Self, RunnerError> {
        let mut cache = HashMap::new();
        let mut good_len = None;
        if let Some(mut lines) = fsio::JournalLines::open(path)? {
            let mut len = 0u64;
            while let Some(line) = lines.next_line()? {
                let no = line.no;
                if no > max_runs {
                    return Err(RunnerError::Conflict(format!(
                        "{}: more than the {max_runs} runs this study can make: not this study's journal",
                        path.display()
                    )));
                }
                // Only the beginning of an evaluation line is a torn write
                // (a user's file of the name is refused, not truncated).
                let ours = tcs_io::seal::is_cut_from(line.bytes, EVALUATION_START);
                if !line.complete && ours {
                    break; // a torn last line: dropped, its run made again
                }
                let e = match Evaluation::from_line(line.bytes, key) {
                    Ok(e) if line.complete => e,
                    // A damaged last line is a torn write too (as a
                    // campaign's journal: dropped, its run made again);
                    // an edited one (whole JSON, wrong seal) is not.
                    Err(EvaluationError::Syntax(_)) if ours && lines.rest_is_blank()? => break,
                    Ok(_) => {
                        return Err(RunnerError::Conflict(format!(
                            "{}:{no}: not a study evaluation, nor the beginning of one cut off",
                            path.display()
                        )))
                    }
                    Err(e) => {
                        return Err(RunnerError::Conflict(format!(
                            "{}:{no}: not a study evaluation: {e}",
                            path.display()
                        )))
                    }
                };
                len += line.bytes.len() as u64;
                if e.thrust_index >= levels {
                    return Err(RunnerError::Conflict(format!(
                        "{}:{no}: thrust level {} of a study with {levels}: not this study's journal",
                        path.display(),
                        e.thrust_index
                    )));
                }
                // One run, one result: a second line for it must repeat it.
                if cache.get(&(e.thrust_index, e.key)).is_some_and(|(first, _): &(Evaluation, u64)| *first != e) {
                    return Err(RunnerError::Conflict(format!(
                        "{}:{no}: evaluation {:?} at level {} is also an earlier line, with other content",
                        path.display(),
                        e.key,
                        e.thrust_index
                    )));
                }
                cache.entry((e.thrust_index, e.key)).or_insert((e, no));
            }
            good_len = Some(len);
        }
        let file = fsio::open_append(path)?;
        if let Some(len) = good_len {
            // Drop a torn tail so that appends start on a fresh line.
            file.set_len(len).map_err(|e| io(path, e))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            key: key.to_string(),
            cache,
            made: Mutex::new(HashMap::new()),
            file: Mutex::new(file),
            error: Mutex::new(None),
            new_runs: AtomicU64::new(0),
            replayed: AtomicU64::new(0),
        })
    }

    fn append(&self, e: &Evaluation) -> Result<(), EstimateError> {
        let line = match serde_json::to_string(e) {
            Ok(l) => tcs_io::seal::seal(&self.key, &l) + "\n",
            Err(x) => {
                let m = self.fail(RunnerError::Record { index: e.record.index, message: x.to_string() });
                return Err(EstimateError::Stopped(m));
            }
        };
        let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
        if let Err(x) = f.write_all(line.as_bytes()) {
            return Err(EstimateError::Stopped(self.fail(io(&self.path, x))));
        }
        self.new_runs.fetch_add(1, Ordering::Relaxed);
        drop(f);
        self.made.lock().unwrap_or_else(|p| p.into_inner()).insert((e.thrust_index, e.key), e.record.risks);
        Ok(())
    }

    /// The earliest risk of `set` in run `key` at thrust level `ti`,
    /// replayed or made.
    fn first_of(&self, ti: usize, key: Key, set: RiskSet) -> Option<String> {
        let risks = match self.cache.get(&(ti, key)) {
            Some((e, _)) => Some(e.record.risks),
            None => self.made.lock().unwrap_or_else(|p| p.into_inner()).get(&(ti, key)).copied(),
        };
        risks.and_then(|r| r.first_in(set)).map(|(r, _)| r.name().to_string())
    }

    fn fail(&self, e: RunnerError) -> String {
        let m = e.to_string();
        let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
        if slot.is_none() {
            *slot = Some(e);
        }
        m
    }

    /// Rewrites the journal in (thrust level, key) order.
    fn compact(self) -> Result<(), RunnerError> {
        drop(self.file);
        let mut all: Vec<Evaluation> = Vec::new();
        if let Some(mut lines) = fsio::JournalLines::open(&self.path)? {
            while let Some(line) = lines.next_line()? {
                let no = line.no;
                let e = Evaluation::from_line(line.bytes, &self.key).map_err(|e| {
                    RunnerError::Conflict(format!("{}:{no}: not a study evaluation: {e}", self.path.display()))
                })?;
                all.push(e);
            }
        }
        all.sort_by_key(|a| (a.thrust_index, a.key));
        all.dedup_by(|a, b| (a.thrust_index, a.key) == (b.thrust_index, b.key));
        fsio::write_with(&self.path, |w| {
            for e in &all {
                let line = tcs_io::seal::seal(&self.key, &serde_json::to_string(e)?);
                w.write_all(line.as_bytes())?;
                w.write_all(b"\n")?;
            }
            Ok(())
        })?;
        Ok(())
    }
}

/// Progress of a study (the CLI draws a bar).
pub trait StudyProgress: Sync {
    fn level_start(&self, _thrust_n: f64, _max_runs: u64) {}
    fn run_done(&self, _cached: bool) {}
    fn level_end(&self, _summary: &str) {}
}

pub struct NoStudyProgress;
impl StudyProgress for NoStudyProgress {}

/// Options of a study run.
#[derive(Debug, Clone)]
pub struct StudyConfig {
    pub out: PathBuf,
    pub threads: Option<usize>,
    pub resume: bool,
}

/// What a study run did.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyOutcome {
    /// Runs simulated by this process.
    pub ran: u64,
    /// Runs replayed from the journal.
    pub replayed: u64,
    pub threads: usize,
}

fn bits(u: &[f64]) -> Vec<u64> {
    u.iter().map(|x| x.to_bits()).collect()
}

/// The coordinates of a study's runs.
#[derive(Debug, Clone, Copy)]
enum Space {
    /// Independent standard normals (rare-event studies): each field's
    /// value F⁻¹(Φ(z)), with z the coordinates correlated by the
    /// campaign's `correlation` where it has one (the Nataf transform).
    Standard,
    /// The unit cube (sensitivity studies, which refuse a correlation):
    /// each field's quantile.
    Unit,
}

impl Space {
    /// Each dispersed field's value at coordinates `u`, in dimension order.
    fn values(self, c: &Campaign, u: &[f64]) -> Vec<(String, f64)> {
        let mut z = u.to_vec();
        let to_value = match self {
            Space::Standard => {
                if let Some(r) = &c.correlation {
                    r.correlate_normal(&mut z);
                }
                standard_to_value
            }
            Space::Unit => {
                if let Some(r) = &c.correlation {
                    r.correlate_unit(&mut z);
                }
                quantile
            }
        };
        c.dims.iter().zip(&z).map(|(d, x)| (d.path.clone(), to_value(&d.dist, *x))).collect()
    }
}

/// Evaluates run `key` at thrust level `ti` with coordinates `u` (each
/// input's value by [`Space::values`]): replayed from the journal
/// when it is there (same coordinates, bit for bit), else simulated and
/// journaled. Returns the run's record.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    study: &Study,
    sampler: &Sampler,
    journal: &Journal,
    progress: &dyn StudyProgress,
    ti: usize,
    key: Key,
    u: &[f64],
    space: Space,
    stop: Option<RiskSet>,
    g_of: &dyn Fn(&RunRecord) -> Option<f64>,
) -> Result<RunRecord, EstimateError> {
    let c = &study.campaign;
    let mut values = space.values(c, u);
    values.extend(c.fixed.iter().cloned());
    values.sort_by(|a, b| a.0.cmp(&b.0));
    let spec = RunSpec { index: 0, variant: 0, thrust_index: ti, thrust_n: c.file.thrust_n[ti], sample: 0, values };
    if let Some((e, no)) = journal.cache.get(&(ti, key)) {
        // Bad input (exit 2), not a stopped study: kept as the journal's
        // error, which the study reports first.
        let refuse = |why: String| {
            let at = format!("{}:{no}: run {key:?} at thrust level {ti}", journal.path.display());
            EstimateError::Stopped(journal.fail(RunnerError::Conflict(format!("{at} {why}"))))
        };
        if bits(&e.u) != bits(u) {
            return Err(refuse(
                "has other coordinates than this study draws: the journal belongs to another study".into(),
            ));
        }
        if let Some(field) = crate::run::runner::spec_mismatch(sampler, &spec, &e.record) {
            return Err(refuse(format!(
                "holds a record whose `{field}` is not what this study's coordinates give: the line was edited"
            )));
        }
        if let Some(why) = crate::run::runner::outcome_mismatch(sampler, &spec, &e.record, stop.is_some()) {
            return Err(refuse(format!("holds a record that contradicts itself: {why}")));
        }
        if g_of(&e.record).map(f64::to_bits) != e.g.map(f64::to_bits) {
            return Err(refuse("has a `g` that is not what its record's margins give: the line was edited".into()));
        }
        journal.replayed.fetch_add(1, Ordering::Relaxed);
        progress.run_done(true);
        return failed_or(e.record.clone());
    }
    let rec = readable(execute_spec(sampler, &spec, stop));
    let e = Evaluation { thrust_index: ti, key, u: u.to_vec(), g: g_of(&rec), record: rec };
    journal.append(&e)?;
    progress.run_done(false);
    failed_or(e.record)
}

fn failed_or(rec: RunRecord) -> Result<RunRecord, EstimateError> {
    match rec.status {
        Status::Ok if rec.margins.is_some() => Ok(rec),
        s => {
            let values: Vec<String> = rec.values.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            Err(EstimateError::Stopped(format!(
                "a run at {} N failed ({}): {}; values: {}",
                rec.thrust_n,
                s.name(),
                rec.message.as_deref().unwrap_or("no message"),
                values.join(", ")
            )))
        }
    }
}

fn prepare(study: &Study, cfg: &StudyConfig) -> Result<(), RunnerError> {
    fs::create_dir_all(&cfg.out).map_err(|e| io(&cfg.out, e))?;
    fsio::check_targets(&cfg.out, &STUDY_OUTPUT_NAMES)?;
    fsio::check_targets(&cfg.out, &crate::run::runner::OUTPUT_NAMES)?;
    if cfg.out.join(crate::run::runner::MANIFEST).exists() {
        return Err(RunnerError::Conflict(format!(
            "{} holds a campaign, not a {} study: use another --out",
            cfg.out.display(),
            study.kind.block_name()
        )));
    }
    let journal = cfg.out.join(EVALUATIONS);
    match fsio::read_own(&cfg.out.join(STUDY_MANIFEST), 1 << 20)? {
        Some(bytes) => {
            let m: StudyManifest = serde_json::from_slice(&bytes).map_err(|e| {
                RunnerError::Conflict(format!("{}: not a study manifest: {e}", cfg.out.join(STUDY_MANIFEST).display()))
            })?;
            if m.study_hash != study.hash || m.seed != study.campaign.file.seed {
                return Err(RunnerError::Conflict(format!(
                    "{} holds study `{}` (hash {}, seed {}), not `{}` (hash {}, seed {}): use another --out",
                    cfg.out.display(),
                    m.study,
                    short_hash(&m.study_hash),
                    m.seed,
                    study.campaign.file.name,
                    short_hash(&study.hash),
                    study.campaign.file.seed
                )));
            }
            let held = crate::run::runner::journal_lines(&journal)?;
            if !cfg.resume && !m.complete && held > 0 {
                return Err(RunnerError::Conflict(format!(
                    "{} already holds {held} runs of this study: add --resume to finish it, or use another --out",
                    cfg.out.display(),
                )));
            }
        }
        // An empty journal without a manifest is a study stopped between
        // the two files by an older tcs (which created the journal first):
        // it holds nothing, so the folder starts afresh.
        None if journal.exists() && fs::metadata(&journal).map_err(|e| io(&journal, e))?.len() > 0 => {
            return Err(RunnerError::Conflict(format!(
                "{} has an {EVALUATIONS} but no {STUDY_MANIFEST}: not a tcs study folder",
                cfg.out.display()
            )))
        }
        None => {
            // Only into a new or empty folder: nothing of the user's is replaced.
            let foreign = fsio::foreign_entries(&cfg.out, |name, dir| name == EVALUATIONS && !dir)?;
            if let Some(first) = foreign.first() {
                return Err(RunnerError::Conflict(format!(
                    "{}: not empty and not a tcs {} study folder (no {STUDY_MANIFEST}; it holds `{first}`): tcs writes a study only into a new or empty folder or one of its own; use another --out",
                    cfg.out.display(),
                    study.kind.block_name()
                )));
            }
        }
    }
    Ok(())
}

fn write_manifest(study: &Study, dir: &Path, runs_done: u64, complete: bool) -> Result<(), RunnerError> {
    let m = StudyManifest {
        schema_version: SCHEMA_VERSION,
        kind: study.kind.block_name().into(),
        study: study.campaign.file.name.clone(),
        study_hash: study.hash.clone(),
        seed: study.campaign.file.seed,
        tcs_version: TCS_VERSION.into(),
        runs_done,
        complete,
    };
    fsio::write_file(
        &dir.join(STUDY_MANIFEST),
        (serde_json::to_string_pretty(&m).expect("manifest") + "\n").as_bytes(),
    )?;
    Ok(())
}

/// A failure sample in `rare.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureOut {
    pub key: Key,
    /// Standard normal coordinates, in `inputs` order.
    pub u: Vec<f64>,
    /// The applied value of every dispersed field.
    pub values: BTreeMap<String, f64>,
    pub performance: f64,
    /// The earliest of the estimated risks in this run.
    pub risk: Option<String>,
    /// The run's scenario file (relative to the study folder), when written.
    pub scenario: Option<String>,
}

/// One thrust level's estimate in `rare.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RareResult {
    pub thrust_n: f64,
    pub probability: f64,
    /// Null when no sample failed (the CoV is then undefined).
    pub cov: Option<f64>,
    /// With no failing sample: [0, a 95% upper bound] (subset simulation:
    /// the probability of the last level reached times 3/N, the rule of
    /// three; importance sampling: 3/samples times the largest weight
    /// possible, which FORM does not bound, so the upper end is null).
    pub ci95: [Option<f64>; 2],
    /// Simulations this estimate used.
    pub runs: u64,
    /// Runs a brute-force Monte Carlo estimate would need for the same CoV:
    /// (1 − p)/(p·CoV²) (null when p = 0).
    pub brute_force_runs_same_cov: Option<f64>,
    /// False when subset simulation reached `max_levels` before p0·N
    /// samples of a level failed (the last level's failing fraction is then
    /// taken as it is: fewer failures, a larger CoV, none at all: 0 with the
    /// upper bound in `ci95`) or importance sampling saw no failure.
    pub converged: bool,
    /// Subset simulation stopped because its thresholds stopped moving
    /// ([`rare::stalled`]): the estimate is not converged and, with no
    /// failing sample, `ci95` is [0, P(g ≥ the last threshold)], the
    /// probability of the last level reached and nothing more (its
    /// samples are too correlated for the rule of three).
    #[serde(default)]
    pub stalled: bool,
    /// Subset simulation's levels (null for importance sampling).
    pub levels: Option<Vec<SubsetLevel>>,
    /// FORM's design point in input values and its β (importance sampling).
    pub design_point: Option<BTreeMap<String, f64>>,
    pub beta: Option<f64>,
    /// The estimate's reliability index β = −Φ⁻¹(P), for every method
    /// (null where P is 0 or 1).
    #[serde(default)]
    pub reliability_index: Option<f64>,
    /// FORM's own estimate Φ(−β) (importance sampling), to set beside P:
    /// far apart, the limit state is curved or has more than one branch.
    #[serde(default)]
    pub form_probability: Option<f64>,
    /// The design point u* in standard normal coordinates, in the order
    /// of `inputs` (importance sampling).
    #[serde(default)]
    pub design_point_u: Option<Vec<f64>>,
    /// FORM's importance factors α_i² = (u*_i/β)² per input, summing to 1:
    /// the share of each input in the design point (importance sampling).
    #[serde(default)]
    pub importance_factors: Option<BTreeMap<String, f64>>,
    pub failures_total: u64,
    /// The failure samples in key order (at most 100 listed).
    pub failures: Vec<FailureOut>,
    /// What the diagnostics found outside their targets ([`diagnose`]):
    /// read before the estimate.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// The acceptance rate below which a level's chains barely move, and
/// above which they hardly leave their seeds' neighbourhood, as targets
/// for the chains of subset simulation (adaptive conditional sampling
/// aims at 0.44, Papaioannou et al. 2015; Au & Beck's modified Metropolis
/// works best between about 0.2 and 0.6).
pub const ACCEPTANCE_TARGET: [f64; 2] = [0.1, 0.9];
/// γ (Au & Beck's chain correlation factor) above which a level's N
/// samples are worth fewer than N/(1 + γ) = N/6 independent ones.
pub const GAMMA_LIMIT: f64 = 5.0;

/// The warnings of an estimate: subset levels whose acceptance rate is
/// outside [`ACCEPTANCE_TARGET`] or whose γ exceeds [`GAMMA_LIMIT`], a
/// stalled or unconverged estimate, FORM's Φ(−β) more than 2× from P.
pub fn diagnose(r: &RareResult) -> Vec<String> {
    let mut w = Vec::new();
    for (i, l) in r.levels.iter().flatten().enumerate().skip(1) {
        if l.acceptance.is_finite() && !(ACCEPTANCE_TARGET[0]..=ACCEPTANCE_TARGET[1]).contains(&l.acceptance) {
            w.push(format!(
                "level {i}: acceptance {:.2} outside [{}, {}]: its chains {}; the CoV may be understated",
                l.acceptance,
                ACCEPTANCE_TARGET[0],
                ACCEPTANCE_TARGET[1],
                if l.acceptance < ACCEPTANCE_TARGET[0] { "barely move" } else { "take steps too small to explore" }
            ));
        }
        if l.gamma.is_finite() && l.gamma > GAMMA_LIMIT {
            w.push(format!(
                "level {i}: chain correlation γ = {:.1} > {GAMMA_LIMIT}: its samples count as fewer than a sixth as many independent ones",
                l.gamma
            ));
        }
    }
    if r.stalled {
        w.push("the thresholds stopped moving: P is only bounded by the last level's probability".into());
    } else if !r.converged {
        w.push("not converged: fewer than p0·N samples of the last level failed".into());
    }
    if let Some(pf) = r.form_probability {
        let ratio = pf / r.probability;
        if r.probability > 0.0 && !(0.5..=2.0).contains(&ratio) {
            w.push(format!(
                "FORM's Φ(−β) = {pf:.3e} is more than 2× from P = {:.3e}: a curved limit state, or a second failure branch FORM does not see",
                r.probability
            ));
        }
    }
    w
}

/// How a rare estimate ended, for the terminal: nothing when converged.
pub fn status_note(r: &RareResult) -> String {
    let last = r.levels.as_ref().and_then(|l| l.iter().rev().nth(1)).map(|l| l.threshold);
    match (r.stalled, last) {
        (true, Some(b)) => format!(
            " (stalled: the thresholds stopped moving at performance {}, short of failure at 0; \
             P is at most the last level's probability)",
            tcs_core::Num(b)
        ),
        _ if !r.converged => " (not converged)".to_string(),
        _ => String::new(),
    }
}

/// `rare.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RareReport {
    pub schema_version: u32,
    pub tcs_version: String,
    pub study: String,
    pub study_hash: String,
    pub seed: u64,
    /// `any` or a risk name.
    pub risk: String,
    /// The risks whose first occurrence is the failure.
    pub risks: Vec<String>,
    pub method: RareMethod,
    pub subset: Option<SubsetSettings>,
    pub importance: Option<ImportanceSettings>,
    /// The dispersed fields, in the order of `u`.
    pub inputs: Vec<String>,
    pub results: Vec<RareResult>,
}

/// A study's start: the folder checked, the journal read and opened, the
/// manifest (not complete) and the copy of the file written.
fn begin(study: &Study, cfg: &StudyConfig) -> Result<(PathBuf, Journal), RunnerError> {
    prepare(study, cfg)?;
    let journal_path = cfg.out.join(EVALUATIONS);
    if !cfg.out.join(STUDY_MANIFEST).exists() {
        // The manifest first: a study stopped before its journal exists is
        // a study folder of its own, which a plain run or --resume takes up.
        write_manifest(study, &cfg.out, 0, false)?;
    }
    let journal = Journal::open(&journal_path, study.max_runs(), &study.hash, study.campaign.file.thrust_n.len())?;
    write_manifest(study, &cfg.out, journal.cache.len() as u64, false)?;
    fsio::write_file(
        &cfg.out.join("study_file.json"),
        (serde_json::to_string_pretty(&study.value).expect("json") + "\n").as_bytes(),
    )?;
    Ok((journal_path, journal))
}

/// A study's end: a journal error reported, the journal compacted, the
/// result written as `name`, the manifest complete.
#[allow(clippy::too_many_arguments)]
fn finish(
    study: &Study,
    cfg: &StudyConfig,
    journal: Journal,
    journal_path: &Path,
    name: &str,
    report: &impl Serialize,
    threads: usize,
) -> Result<StudyOutcome, StudyError> {
    let ran = journal.new_runs.load(Ordering::Relaxed);
    let replayed = journal.replayed.load(Ordering::Relaxed);
    if let Some(e) = journal.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(e.into());
    }
    journal.compact()?;
    let total = crate::run::runner::journal_lines(journal_path)?;
    fsio::write_file(&cfg.out.join(name), (serde_json::to_string_pretty(report).expect("report") + "\n").as_bytes())?;
    write_manifest(study, &cfg.out, total, true)?;
    Ok(StudyOutcome { ran, replayed, threads })
}

/// The per-level seed: the study's seed and thrust index.
fn level_seed(seed: u64, ti: usize) -> u64 {
    let h = Sha256::digest([seed.to_le_bytes(), (ti as u64).to_le_bytes()].concat());
    u64::from_le_bytes(h[0..8].try_into().expect("8 bytes"))
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, RunnerError> {
    let threads = tcs_io::limits::pool_threads(threads, u64::MAX);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RunnerError::ThreadPool(format!("could not start {threads} worker threads: {e}")))
}

/// An error of a study that stopped: the run failed, or the journal.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Runner(#[from] RunnerError),
    /// A run failed, or the method could not go on (no design point), or
    /// its settings cannot be used.
    #[error(transparent)]
    Stopped(#[from] EstimateError),
}

impl tcs_core::Classified for StudyError {
    /// A study that stopped on a failed run or a method that could not go
    /// on is numerical (the CLI reports it as finished with failed runs,
    /// exit 5, since its journal keeps every run made).
    fn kind(&self) -> tcs_core::ErrorKind {
        match self {
            StudyError::Runner(e) => e.kind(),
            StudyError::Stopped(e) => e.kind(),
        }
    }
}

impl From<FsError> for StudyError {
    fn from(e: FsError) -> Self {
        Self::Runner(RunnerError::File(e))
    }
}

fn stopped(journal: &Journal, m: EstimateError) -> StudyError {
    match journal.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(e) => StudyError::Runner(e),
        None => StudyError::Stopped(m),
    }
}

/// Runs a rare study into `cfg.out`: `evaluations.jsonl`, `rare.json`,
/// failure scenario files, `study.json`.
#[expect(clippy::too_many_lines, reason = "the pilot, the method and the report of a rare study over one journal")]
pub fn run_rare(
    study: &Study,
    cfg: &StudyConfig,
    progress: &dyn StudyProgress,
) -> Result<(RareReport, StudyOutcome), StudyError> {
    let StudyKind::Rare(block) = &study.kind else {
        return Err(EstimateError::Settings("not a rare study".into()).into());
    };
    let (journal_path, journal) = begin(study, cfg)?;
    let c = &study.campaign;
    let sampler = Sampler::new(c);
    let pool = pool(cfg.threads)?;
    let threads = pool.current_num_threads();
    let risks = study.risks;
    let dims = &c.dims;
    let mut results = Vec::new();
    for (ti, &thrust) in c.file.thrust_n.iter().enumerate() {
        progress.level_start(thrust, study.max_runs_per_level());
        let g = |u: &[f64], key: Key| -> Result<f64, EstimateError> {
            let rec = evaluate(study, &sampler, &journal, progress, ti, key, u, Space::Standard, Some(risks), &|r| {
                r.performance.map(|p| p.max_over(risks))
            })?;
            Ok(rec.performance.expect("an ok record has performance values").max_over(risks))
        };
        let seed = level_seed(c.file.seed, ti);
        let res = pool.install(|| match block.method {
            RareMethod::SubsetSimulation => {
                let s = block.subset;
                let o = SubsetOptions {
                    samples_per_level: s.samples_per_level,
                    p0: s.p0,
                    mcmc: s.mcmc,
                    proposal_std: s.proposal_std,
                    max_levels: s.max_levels,
                    seed,
                };
                rare::subset_simulation(dims.len(), &g, &o).map(|r| {
                    let fails = r.failures.iter().map(|f| (f.key, f.u.clone(), f.g)).collect::<Vec<_>>();
                    let levels = Some(r.levels);
                    ((r.probability, r.cov, r.ci95, r.evaluations), (r.converged, r.stalled), levels, None, fails)
                })
            }
            RareMethod::ImportanceSampling => {
                let i = block.importance;
                let o = ImportanceOptions {
                    samples: i.samples,
                    max_iter: i.max_iter,
                    fd_step: i.fd_step,
                    max_step: i.max_step,
                    tol: i.tol,
                    seed,
                };
                rare::importance_sampling(dims.len(), &g, &o).map(|r| {
                    let fails = r.failures.iter().map(|f| (f.key, f.u.clone(), f.g)).collect::<Vec<_>>();
                    let conv = !fails.is_empty();
                    let dp = Some((r.design_point, r.beta));
                    ((r.probability, r.cov, r.ci95, r.evaluations), (conv, false), None, dp, fails)
                })
            }
        });
        let ((p, cov, ci95, runs), (converged, stuck), levels, dp, mut fails) =
            res.map_err(|m| stopped(&journal, m))?;
        fails.sort_by_key(|a| a.0);
        let failures_total = fails.len() as u64;
        let mut failures = Vec::new();
        for (k, (key, u, gv)) in fails.iter().take(100).enumerate() {
            let values: BTreeMap<String, f64> = Space::Standard.values(&study.campaign, u).into_iter().collect();
            let risk = journal.first_of(ti, *key, risks);
            let scenario = if k < block.failure_scenarios {
                Some(write_failure_scenario(study, &sampler, &cfg.out, ti, *key, &values)?)
            } else {
                None
            };
            failures.push(FailureOut { key: *key, u: u.clone(), values, performance: *gv, risk, scenario });
        }
        let design_point = dp.as_ref().map(|(u, _)| Space::Standard.values(&study.campaign, u).into_iter().collect());
        let brute = (p > 0.0 && cov.is_finite() && cov > 0.0).then(|| (1.0 - p) / (p * cov * cov));
        let (cov, ci95) = if p > 0.0 && cov.is_finite() && ci95.iter().all(|x| x.is_finite()) {
            (Some(cov), [Some(ci95[0]), Some(ci95[1])])
        } else {
            // No failing sample: 0 with an upper bound where one is known.
            let upper = match (&levels, block.method) {
                (Some(l), RareMethod::SubsetSimulation) => {
                    let reached: f64 = l.iter().rev().skip(1).map(|x| x.conditional_probability).product();
                    // Stalled: what the levels reached bound, no more.
                    Some(if stuck { reached } else { reached * 3.0 / block.subset.samples_per_level as f64 })
                }
                _ => None,
            };
            (None, [Some(0.0), upper])
        };
        let r = RareResult {
            thrust_n: thrust,
            probability: p,
            cov,
            ci95,
            runs,
            brute_force_runs_same_cov: brute,
            converged,
            stalled: stuck,
            levels,
            design_point,
            beta: dp.as_ref().map(|x| x.1),
            reliability_index: (p > 0.0 && p < 1.0).then(|| -normal_quantile(p)).filter(|b| b.is_finite()),
            form_probability: dp.as_ref().map(|x| normal_cdf(-x.1)),
            design_point_u: dp.as_ref().map(|x| x.0.clone()),
            importance_factors: dp.as_ref().and_then(|(u, _)| {
                let n2: f64 = u.iter().map(|x| x * x).sum();
                (n2 > 0.0).then(|| dims.iter().zip(u).map(|(d, x)| (d.path.clone(), x * x / n2)).collect())
            }),
            failures_total,
            failures,
            warnings: Vec::new(),
        };
        let mut warnings = diagnose(&r);
        if study.campaign.correlation.is_some() && r.importance_factors.is_some() {
            warnings.push(
                "inputs correlated: design_point_u and the importance factors are in the independent coordinates \
                 (the Cholesky order of correlation.fields: each correlated field's factor is the share of the part \
                 of its normal score independent of the fields before it)"
                    .into(),
            );
        }
        let r = RareResult { warnings, ..r };
        let show = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v:.2e}"));
        progress.level_end(&format!(
            "{thrust} N: P = {:.2e}, CoV {}, 95% [{}, {}], {runs} runs{}",
            r.probability,
            r.cov.map_or("—".to_string(), |c| format!("{c:.2}")),
            show(r.ci95[0]),
            show(r.ci95[1]),
            status_note(&r)
        ));
        results.push(r);
    }
    let report = RareReport {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.into(),
        study: c.file.name.clone(),
        study_hash: study.hash.clone(),
        seed: c.file.seed,
        risk: study.risk_name.clone(),
        risks: risks.names(),
        method: block.method,
        subset: (block.method == RareMethod::SubsetSimulation).then_some(block.subset),
        importance: (block.method == RareMethod::ImportanceSampling).then_some(block.importance),
        inputs: dims.iter().map(|d| d.path.clone()).collect(),
        results,
    };
    let outcome = finish(study, cfg, journal, &journal_path, RARE_JSON, &report, threads)?;
    Ok((report, outcome))
}

/// The name of a failure's scenario file.
fn key_name(ti: usize, key: Key) -> String {
    match key[0] {
        IS_LEVEL => format!("thrust{ti}-is-{}", key[2]),
        FORM_LEVEL => format!("thrust{ti}-form-{}-{}", key[1], key[2]),
        l => format!("thrust{ti}-level{l}-chain{}-step{}", key[1], key[2]),
    }
}

fn write_failure_scenario(
    study: &Study,
    sampler: &Sampler,
    dir: &Path,
    ti: usize,
    key: Key,
    values: &BTreeMap<String, f64>,
) -> Result<String, StudyError> {
    let c = &study.campaign;
    let mut v: Vec<(String, f64)> = values.iter().map(|(k, x)| (k.clone(), *x)).collect();
    v.extend(c.fixed.iter().cloned());
    v.sort_by(|a, b| a.0.cmp(&b.0));
    let spec = RunSpec { index: 0, variant: 0, thrust_index: ti, thrust_n: c.file.thrust_n[ti], sample: 0, values: v };
    let scenario = sampler.scenario(&spec).map_err(|e| EstimateError::Stopped(e.to_string()))?;
    let folder = dir.join(FAILURES_DIR);
    fsio::check_target_dir(&folder)?;
    fs::create_dir_all(&folder).map_err(|e| io(&folder, e))?;
    let rel = format!("{FAILURES_DIR}/{}.json", key_name(ti, key));
    let text = serde_json::to_string_pretty(&scenario).expect("scenario serialises") + "\n";
    fsio::write_file(&dir.join(&rel), text.as_bytes())?;
    Ok(rel)
}

/// Sobol' indices of one output in `sensitivity.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputIndices {
    /// A margin name, `performance.<risk>` or `risk.<risk>` (0/1).
    pub output: String,
    /// Mean and variance of the output as indexed (of its ranks with
    /// `transform: rank`).
    pub mean: f64,
    pub variance: f64,
    /// Per input (path → index); empty when the output is constant.
    pub first: BTreeMap<String, f64>,
    pub total: BTreeMap<String, f64>,
    pub first_ci95: BTreeMap<String, [f64; 2]>,
    pub total_ci95: BTreeMap<String, [f64; 2]>,
    /// Why there are no indices (a constant output), else null.
    pub note: Option<String>,
    /// Tail weight and half-sample drift of the output as estimated
    /// ([`sensitivity::robustness`]; null for a constant output).
    #[serde(default)]
    pub robustness: Option<sensitivity::Robustness>,
    /// What to read before the indices ([`sensitivity_warnings`]).
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// The warnings of one output's indices: a heavy-tailed output (excess
/// kurtosis above [`sensitivity::HEAVY_KURTOSIS`], or from
/// [`sensitivity::MIN_POINTS_FOR_SHARE`] base points the top 1% carrying
/// more than [`sensitivity::HEAVY_TOP_SHARE`] of the variance; not for a
/// 0/1 risk indicator, whose tails are its rarity), indices that moved by
/// more than [`sensitivity::MAX_DRIFT`] between N/2 and N base points, an
/// index outside [−0.05, 1.05] or a first-order index above its total by
/// more than 0.05 (estimator noise, not a property of the model).
pub fn sensitivity_warnings(o: &OutputIndices, transform: OutputTransform) -> Vec<String> {
    let mut w = Vec::new();
    if let Some(r) = &o.robustness {
        let indicator = o.output.starts_with("risk.");
        if !indicator
            && transform == OutputTransform::None
            && (r.excess_kurtosis > sensitivity::HEAVY_KURTOSIS
                || (r.base_points >= sensitivity::MIN_POINTS_FOR_SHARE
                    && r.top_1pct_share > sensitivity::HEAVY_TOP_SHARE))
        {
            w.push(format!(
                "heavy-tailed (excess kurtosis {:.1}; the top 1% of runs carry {:.0}% of its variance): its indices converge slowly and their intervals are too narrow; \"transform\": \"rank\" gives indices of its ranks",
                r.excess_kurtosis,
                100.0 * r.top_1pct_share
            ));
        }
        if r.half_sample_drift > sensitivity::MAX_DRIFT {
            w.push(format!(
                "not converged: an index moved by {:.2} between N/2 and N base points; more samples",
                r.half_sample_drift
            ));
        }
    }
    let outside = o
        .first
        .iter()
        .chain(&o.total)
        .find(|(_, x)| !(-0.05..=1.05).contains(*x))
        .map(|(k, x)| format!("an index outside [0, 1] ({k}: {x:.2}): estimator noise, not a value"));
    w.extend(outside);
    if let Some((k, f)) = o.first.iter().find(|(k, f)| o.total.get(*k).is_some_and(|t| **f > t + 0.05)) {
        w.push(format!("first-order above total for {k} ({f:.2} > {:.2}): estimator noise", o.total[k]));
    }
    w
}

/// One thrust level in `sensitivity.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensitivityResult {
    pub thrust_n: f64,
    pub runs: u64,
    pub outputs: Vec<OutputIndices>,
}

/// `sensitivity.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensitivityReport {
    pub schema_version: u32,
    pub tcs_version: String,
    pub study: String,
    pub study_hash: String,
    pub seed: u64,
    pub samples: usize,
    pub bootstrap: usize,
    /// The output transform the indices are of (`sensitivity.transform`).
    #[serde(default)]
    pub transform: OutputTransform,
    pub inputs: Vec<String>,
    pub results: Vec<SensitivityResult>,
}

/// The outputs of a run whose indices a sensitivity study reports.
pub fn output_names() -> Vec<String> {
    let mut v: Vec<String> = Margin::NAMES.iter().map(|s| s.to_string()).collect();
    v.extend(Risk::ALL.iter().map(|r| format!("performance.{}", r.name())));
    v.push("performance.any".into());
    v.extend(Risk::ALL.iter().map(|r| format!("risk.{}", r.name())));
    v.push("risk.any".into());
    v
}

fn outputs_of(rec: &RunRecord, counted: RiskSet) -> Vec<f64> {
    let m = rec.margins.expect("an ok record has margins");
    let p = rec.performance.expect("an ok record has performance values");
    let mut v: Vec<f64> = m.as_array().to_vec();
    v.extend(Risk::ALL.iter().map(|r| p.get(*r)));
    v.push(p.any);
    v.extend(Risk::ALL.iter().map(|r| f64::from(u8::from(rec.risks.get(*r).is_some()))));
    v.push(f64::from(u8::from(rec.risks.any_in(counted))));
    v
}

/// Runs a sensitivity study into `cfg.out`: `evaluations.jsonl`,
/// `sensitivity.json`, `study.json`.
pub fn run_sensitivity(
    study: &Study,
    cfg: &StudyConfig,
    progress: &dyn StudyProgress,
) -> Result<(SensitivityReport, StudyOutcome), StudyError> {
    let StudyKind::Sensitivity(block) = &study.kind else {
        return Err(EstimateError::Settings("not a sensitivity study".into()).into());
    };
    let (journal_path, journal) = begin(study, cfg)?;
    let c = &study.campaign;
    let sampler = Sampler::new(c);
    let pool = pool(cfg.threads)?;
    let threads = pool.current_num_threads();
    let (d, n) = (c.dims.len(), block.samples);
    let names = output_names();
    let inputs: Vec<String> = c.dims.iter().map(|x| x.path.clone()).collect();
    let mut results = Vec::new();
    for (ti, &thrust) in c.file.thrust_n.iter().enumerate() {
        progress.level_start(thrust, study.max_runs_per_level());
        let seed = level_seed(c.file.seed, ti);
        let points = sensitivity::saltelli_points(d, n, seed).map_err(StudyError::Stopped)?;
        let rows: Vec<Result<Vec<f64>, EstimateError>> = pool.install(|| {
            use rayon::prelude::*;
            points
                .par_iter()
                .enumerate()
                .map(|(j, x)| {
                    let key = [(j / n) as u64, (j % n) as u64, 0];
                    let rec = evaluate(study, &sampler, &journal, progress, ti, key, x, Space::Unit, None, &|_| None)?;
                    Ok(outputs_of(&rec, c.counted))
                })
                .collect()
        });
        let mut table = Vec::with_capacity(rows.len());
        for r in rows {
            table.push(r.map_err(|m| stopped(&journal, m))?);
        }
        let mut outputs = Vec::new();
        for (k, name) in names.iter().enumerate() {
            let raw: Vec<f64> = table.iter().map(|r| r[k]).collect();
            let vals = match block.transform {
                OutputTransform::None => raw,
                OutputTransform::Rank => sensitivity::rank_transform(&raw),
            };
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            let variance = vals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (vals.len() as f64 - 1.0).max(1.0);
            let mut o = OutputIndices {
                output: name.clone(),
                mean,
                variance,
                first: BTreeMap::new(),
                total: BTreeMap::new(),
                first_ci95: BTreeMap::new(),
                total_ci95: BTreeMap::new(),
                note: None,
                robustness: None,
                warnings: Vec::new(),
            };
            match sensitivity::sobol_from_values(d, n, &vals, seed, block.bootstrap) {
                Ok(s) => {
                    o.robustness = sensitivity::robustness(d, n, &vals, &s);
                    for (i, p) in inputs.iter().enumerate() {
                        o.first.insert(p.clone(), s.first[i]);
                        o.total.insert(p.clone(), s.total[i]);
                        if block.bootstrap > 0 {
                            o.first_ci95.insert(p.clone(), s.first_ci95[i]);
                            o.total_ci95.insert(p.clone(), s.total_ci95[i]);
                        }
                    }
                }
                Err(m) => o.note = Some(m.to_string()),
            }
            o.warnings = sensitivity_warnings(&o, block.transform);
            outputs.push(o);
        }
        progress.level_end(&format!("{thrust} N: {} runs", n * (d + 2)));
        results.push(SensitivityResult { thrust_n: thrust, runs: (n * (d + 2)) as u64, outputs });
    }
    let report = SensitivityReport {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.into(),
        study: c.file.name.clone(),
        study_hash: study.hash.clone(),
        seed: c.file.seed,
        samples: n,
        bootstrap: block.bootstrap,
        transform: block.transform,
        inputs,
        results,
    };
    let outcome = finish(study, cfg, journal, &journal_path, SENSITIVITY_JSON, &report, threads)?;
    Ok((report, outcome))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// x = F⁻¹(Φ(u)) for each kind: a normal is mean + std·u; a uniform's
    /// median is its midpoint and u = ±8 stays inside (not on) its bounds;
    /// a truncated normal at u = 0 is its median and stays in its interval
    /// in both far tails.
    #[test]
    fn transform_of_each_distribution() {
        let n = Distribution::Normal(NormalSpec { mean: 1.0, std: 2.0, truncate: None });
        assert_eq!(standard_to_value(&n, 1.5), 4.0);
        let u = Distribution::Uniform([2.0, 4.0]);
        assert_eq!(standard_to_value(&u, 0.0), 3.0);
        let hi = standard_to_value(&u, 8.0);
        assert!(hi < 4.0 && 4.0 - hi < 1e-14, "{hi}");
        let lo = standard_to_value(&u, -8.0);
        assert!(lo > 2.0 && lo - 2.0 < 1e-14, "{lo}");
        // Symmetric truncation: the median is the mean; ±u mirror.
        let t = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([-3.0, 3.0]) });
        assert!(standard_to_value(&t, 0.0).abs() < 1e-12);
        for x in [0.5, 2.0, 6.0, 9.0] {
            let (a, b) = (standard_to_value(&t, x), standard_to_value(&t, -x));
            assert!((a + b).abs() < 1e-9 && a <= 3.0 && a > 0.0, "{x}: {a} {b}");
        }
        let l = Distribution::LogUniform([0.1, 10.0]);
        assert!((standard_to_value(&l, 0.0) - 1.0).abs() < 1e-12);
        // Φ(−9) = 1e-19 is below the resolution of ln 10: the bound itself.
        let top = standard_to_value(&l, 9.0);
        assert!(top <= 10.0 && top > 9.999_999, "{top}");
    }

    fn study(extra: Value) -> Result<Study, SpecError> {
        let mut v = serde_json::json!({
            "name": "t",
            "seed": 1,
            "thrust_n": [2.0],
            "base": {"duration_s": 10.0},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0.0, "std": 0.1}}}
        });
        for (k, x) in extra.as_object().unwrap() {
            v[k] = x.clone();
        }
        let block = if v.get("rare").is_some() || v.get("sensitivity").is_none() { "rare" } else { "sensitivity" };
        Study::from_value(v, block)
    }

    /// Each warning of a sensitivity output, and none where nothing is off:
    /// heavy tails (not on a 0/1 indicator, nor once ranked), drift, an
    /// index outside [0, 1], a first-order index above its total.
    #[test]
    fn sensitivity_warnings_name_what_is_off() {
        let out = |name: &str, kurt: f64, drift: f64, first: f64, total: f64| OutputIndices {
            output: name.into(),
            mean: 0.0,
            variance: 1.0,
            first: BTreeMap::from([("x".to_string(), first)]),
            total: BTreeMap::from([("x".to_string(), total)]),
            first_ci95: BTreeMap::new(),
            total_ci95: BTreeMap::new(),
            note: None,
            robustness: Some(sensitivity::Robustness {
                excess_kurtosis: kurt,
                top_1pct_share: 0.1,
                half_sample_drift: drift,
                base_points: 1024,
            }),
            warnings: Vec::new(),
        };
        let none = OutputTransform::None;
        assert!(sensitivity_warnings(&out("distance_min_m", 0.5, 0.01, 0.4, 0.5), none).is_empty());
        let w = sensitivity_warnings(&out("theta_max_abs_deg", 40.0, 0.01, 0.4, 0.5), none);
        assert!(w.len() == 1 && w[0].starts_with("heavy-tailed (excess kurtosis 40.0;"), "{w:?}");
        assert!(sensitivity_warnings(&out("theta_max_abs_deg", 40.0, 0.01, 0.4, 0.5), OutputTransform::Rank).is_empty());
        assert!(sensitivity_warnings(&out("risk.collision", 97.0, 0.01, 0.4, 0.5), none).is_empty());
        let w = sensitivity_warnings(&out("distance_min_m", 0.5, 0.2, 0.4, 0.5), none);
        assert!(w.len() == 1 && w[0].contains("moved by 0.20"), "{w:?}");
        let w = sensitivity_warnings(&out("distance_min_m", 0.5, 0.01, 0.4, 1.2), none);
        assert!(w.len() == 1 && w[0].contains("outside [0, 1] (x: 1.20)"), "{w:?}");
        let w = sensitivity_warnings(&out("distance_min_m", 0.5, 0.01, 0.7, 0.5), none);
        assert!(w.len() == 1 && w[0].contains("first-order above total for x (0.70 > 0.50)"), "{w:?}");
    }

    #[test]
    fn study_files_are_checked() {
        let ok = study(serde_json::json!({"rare": {"risk": "collision"}})).unwrap();
        assert_eq!(ok.risks.names(), ["collision"]);
        let any = study(serde_json::json!({"rare": {"risk": "any", "method": "importance_sampling"}})).unwrap();
        assert_eq!(any.risks, RiskSet::default_counted());
        for (extra, field, says) in [
            (serde_json::json!({}), "rare", "missing"),
            (serde_json::json!({"rare": {"risk": "slack"}}), "rare.risk", "unknown risk `slack`"),
            (serde_json::json!({"rare": {"risk": "collision", "subset": {"p0": 2.0}}}), "rare.subset", "p0"),
            (serde_json::json!({"rare": {"risk": "collision", "subset": {"n": 2}}}), "rare.subset", "unknown field"),
            (serde_json::json!({"rare": {"risk": "collision"}, "samples": 10}), "samples", "does not use"),
            (
                serde_json::json!({"rare": {"risk": "collision"}, "sensitivity": {"samples": 10}}),
                "sensitivity",
                "no `sensitivity` block",
            ),
            (
                serde_json::json!({"rare": {"risk": "collision", "subset": {"samples_per_level": 100000, "max_levels": 50}}, "thrust_n": [1.0, 2.0, 3.0]}),
                "rare.subset",
                "limit",
            ),
            (serde_json::json!({"sensitivity": {"samples": 1}}), "sensitivity.samples", "at least 2"),
            (
                serde_json::json!({"rare": {"risk": "collision"}, "dispersions": {"deviation.rel_velocity_m_s.y": {"grid": [0.0, 1.0]}}}),
                "dispersions.deviation.rel_velocity_m_s.y",
                "continuous",
            ),
        ] {
            let e = study(extra.clone()).unwrap_err();
            assert!(e.field.starts_with(field) && e.to_string().contains(says), "{extra}: {e}");
        }
    }
}
