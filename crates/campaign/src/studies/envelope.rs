//! Safe envelopes: how large may each initial deviation be, at each thrust
//! level, before a risk appears, and which risk comes first.
//!
//! An envelope file names a base scenario, thrust levels, the risks that
//! count, single deviation axes (a field path, a direction, a range) and
//! planes of two axes. For each thrust level and axis a coarse scan finds
//! every safe/unsafe switch in the range (the boundary need not be
//! monotone), then each switch is bisected to the axis tolerance; this is
//! done for "any counted risk" and for each counted risk on its own. A plane
//! boundary is found by bisection along rays from the origin. All runs are
//! independent and pure functions of the file, so they run in parallel
//! (rayon) and the result is deterministic.
//!
//! The probabilistic envelope scales a dispersion campaign's distributions
//! about their centres and finds the largest scale whose one-sided 95%
//! Clopper–Pearson upper bound on P(counted risk) stays below a target.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{NoObserver, RiskSet, Risks, Scenario};

use crate::design::paths;
use crate::design::spec::{CampaignFile, Distribution, NormalSpec, SpecError};
use crate::outputs::stats::clopper_pearson_upper;
use tcs_io::limits::{MAX_BISECTIONS, MAX_RAYS, MAX_RUNS, MAX_SCALES, MAX_SCAN_POINTS, MAX_THRUST_LEVELS};

/// One deviation axis: the magnitude m ≥ 0 sets `field` to `direction·m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Row label, e.g. "target spin about z".
    pub name: String,
    pub field: String,
    /// Unit of the magnitude, for the table (e.g. "deg/s").
    pub unit: String,
    /// +1 or −1: the sign of the field for a positive magnitude.
    #[serde(default = "one")]
    pub direction: f64,
    /// [lo, hi] of the magnitude.
    pub range: [f64; 2],
    /// Coarse-scan points over the range (≥ 2).
    #[serde(default = "default_scan")]
    pub scan_points: usize,
    /// Bisection stops when the bracket is this narrow (magnitude units).
    pub tolerance: f64,
    /// Risks that count on this axis (default: the file's `risks`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risks: Option<Vec<String>>,
}

fn one() -> f64 {
    1.0
}
fn default_scan() -> usize {
    11
}
fn default_rays() -> usize {
    9
}

/// A plane of two axes: boundary by bisection along rays in the quadrant
/// spanned by the two axes' directions, magnitudes up to each `range[1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSpec {
    pub name: String,
    pub x: AxisSpec,
    pub y: AxisSpec,
    #[serde(default = "default_rays")]
    pub rays: usize,
    /// Coarse points along each ray (≥ 2).
    #[serde(default = "default_scan")]
    pub scan_points: usize,
    /// Bisection tolerance as a fraction of the ray length.
    pub tolerance: f64,
}

/// The probabilistic envelope of a dispersion campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbabilisticSpec {
    /// The dispersion campaign (inline, same schema as `tcs campaign run`).
    pub campaign: CampaignFile,
    /// Scales of the dispersions to try (1 = as written).
    pub scales: Vec<f64>,
    /// P(counted risk) must stay below this with 95% confidence.
    pub target: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risks: Option<Vec<String>>,
}

/// The envelope file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeFile {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    pub thrust_n: Vec<f64>,
    #[serde(default)]
    pub base: Scenario,
    /// Risks that count (default: the mission-ending and hazardous ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risks: Option<Vec<String>>,
    #[serde(default)]
    pub axes: Vec<AxisSpec>,
    #[serde(default)]
    pub planes: Vec<PlaneSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probabilistic: Option<ProbabilisticSpec>,
}

fn err(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError { field: field.into(), message: message.into() }
}

fn risk_set(field: &str, names: &Option<Vec<String>>, default: RiskSet) -> Result<RiskSet, SpecError> {
    match names {
        None => Ok(default),
        Some(v) => RiskSet::from_names(v).map_err(|m| err(field, m.to_string())),
    }
}

fn check_axis(field: &str, a: &AxisSpec, valid: &[String]) -> Result<(), SpecError> {
    if !valid.iter().any(|p| p == &a.field) {
        return Err(err(format!("{field}.field"), paths::unknown_path_message(&a.field, valid)));
    }
    if a.direction != 1.0 && a.direction != -1.0 {
        return Err(err(format!("{field}.direction"), format!("must be 1 or -1, got {}", a.direction)));
    }
    let [lo, hi] = a.range;
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi) {
        return Err(err(format!("{field}.range"), format!("needs 0 ≤ lo < hi, got [{lo}, {hi}]")));
    }
    if a.scan_points < 2 || a.scan_points > MAX_SCAN_POINTS {
        return Err(err(
            format!("{field}.scan_points"),
            format!("must be in 2..={MAX_SCAN_POINTS}, got {}", a.scan_points),
        ));
    }
    if !((hi - lo) * a.scan_points as f64).is_finite() {
        return Err(err(
            format!("{field}.range"),
            format!("[{lo:?}, {hi:?}] is too wide: the scan magnitudes would not be finite numbers"),
        ));
    }
    if !(a.tolerance.is_finite() && a.tolerance > 0.0) {
        return Err(err(format!("{field}.tolerance"), format!("must be > 0, got {}", tcs_core::Num(a.tolerance))));
    }
    // Below the spacing of doubles on the range a bisection cannot narrow.
    let resolution = 8.0 * f64::EPSILON * hi;
    if a.tolerance < resolution {
        return Err(err(
            format!("{field}.tolerance"),
            format!(
                "{:?} is below the floating-point resolution {resolution:.3e} of the range [{lo}, {hi}]",
                a.tolerance
            ),
        ));
    }
    Ok(())
}

/// A validated envelope file.
#[derive(Debug, Clone)]
pub struct Envelope {
    pub file: EnvelopeFile,
    pub hash: String,
    base_value: Value,
    risks: RiskSet,
    axis_risks: Vec<RiskSet>,
    plane_risks: RiskSet,
}

impl Envelope {
    #[expect(clippy::too_many_lines, reason = "every field's check in the file's order, each naming its field")]
    pub fn new(file: EnvelopeFile) -> Result<Self, SpecError> {
        crate::design::spec::check_name("name", &file.name)?;
        if file.thrust_n.is_empty() {
            return Err(err("thrust_n", "needs at least one thrust level"));
        }
        if file.thrust_n.len() > MAX_THRUST_LEVELS {
            return Err(err(
                "thrust_n",
                format!("at most {MAX_THRUST_LEVELS} thrust levels, got {}", file.thrust_n.len()),
            ));
        }
        for (i, f) in file.thrust_n.iter().enumerate() {
            if !(f.is_finite() && *f >= 0.0) {
                return Err(err(
                    format!("thrust_n[{i}]"),
                    format!("must be a finite number ≥ 0, got {}", tcs_core::Num(*f)),
                ));
            }
            let s = Scenario { thrust_n: *f, ..file.base.clone() };
            s.validate().map_err(|e| err(format!("base.{}", e.field), e.message))?;
        }
        let risks = risk_set("risks", &file.risks, RiskSet::default_counted())?;
        let valid = paths::valid_paths_in(&serde_json::to_value(&file.base).map_err(|e| err("base", e.to_string()))?);
        let mut axis_risks = Vec::new();
        for (i, a) in file.axes.iter().enumerate() {
            check_axis(&format!("axes[{i}]"), a, &valid)?;
            axis_risks.push(risk_set(&format!("axes[{i}].risks"), &a.risks, risks)?);
        }
        for (i, p) in file.planes.iter().enumerate() {
            check_axis(&format!("planes[{i}].x"), &p.x, &valid)?;
            check_axis(&format!("planes[{i}].y"), &p.y, &valid)?;
            if p.rays < 2 || p.rays > MAX_RAYS {
                return Err(err(format!("planes[{i}].rays"), format!("must be in 2..={MAX_RAYS}, got {}", p.rays)));
            }
            if p.scan_points < 2 || p.scan_points > MAX_SCAN_POINTS {
                return Err(err(
                    format!("planes[{i}].scan_points"),
                    format!("must be in 2..={MAX_SCAN_POINTS}, got {}", p.scan_points),
                ));
            }
            if !(p.tolerance >= 1e-12 && p.tolerance < 1.0) {
                return Err(err(
                    format!("planes[{i}].tolerance"),
                    format!("must be in [1e-12, 1) (fraction of the ray), got {}", tcs_core::Num(p.tolerance)),
                ));
            }
        }
        // The coarse scans alone (every level, axis and ray; bisections
        // come on top) are bounded like a campaign's runs.
        let per_level = file.axes.iter().map(|a| a.scan_points as u64).sum::<u64>()
            + file.planes.iter().map(|p| (p.rays as u64).saturating_mul(p.scan_points as u64)).sum::<u64>();
        let scans = per_level.saturating_mul(file.thrust_n.len() as u64);
        if scans > MAX_RUNS {
            return Err(err(
                if file.planes.is_empty() { "axes" } else { "planes" },
                format!(
                    "the coarse scans take {scans} runs ({} thrust levels × {per_level}, before any bisection), more than the limit of {MAX_RUNS}",
                    file.thrust_n.len()
                ),
            ));
        }
        if let Some(pr) = &file.probabilistic {
            if pr.campaign.variants.is_some() {
                return Err(err(
                    "probabilistic.campaign.variants",
                    "an envelope scales one design: run the variants as a campaign",
                ));
            }
            crate::design::spec::Campaign::new(pr.campaign.clone())
                .map_err(|e| err(format!("probabilistic.campaign.{}", e.field), e.message))?;
            if pr.scales.is_empty() || pr.scales.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
                return Err(err("probabilistic.scales", "needs finite scales ≥ 0"));
            }
            if pr.scales.len() > MAX_SCALES {
                return Err(err(
                    "probabilistic.scales",
                    format!("at most {MAX_SCALES} scales, got {}", pr.scales.len()),
                ));
            }
            // Every scaled campaign must validate (a scale of 0 collapses a
            // uniform to a point, which a risk-map axis cannot bin).
            let mut runs: u64 = 0;
            for (k, &sc) in pr.scales.iter().enumerate() {
                let c = crate::design::spec::Campaign::new(scaled_campaign(&pr.campaign, sc))
                    .map_err(|e| err(format!("probabilistic.scales[{k}]"), format!("scale {sc}: {e}")))?;
                runs = runs.saturating_add(c.total_runs());
            }
            if runs > MAX_RUNS {
                return Err(err(
                    "probabilistic.scales",
                    format!("{runs} runs over all scales exceed the limit of {MAX_RUNS}"),
                ));
            }
            if !(pr.target > 0.0 && pr.target < 1.0) {
                return Err(err(
                    "probabilistic.target",
                    format!("must be in (0, 1), got {}", tcs_core::Num(pr.target)),
                ));
            }
            risk_set("probabilistic.risks", &pr.risks, risks)?;
        }
        if file.axes.is_empty() && file.planes.is_empty() && file.probabilistic.is_none() {
            return Err(err("axes", "nothing to compute: give at least one of `axes`, `planes` and `probabilistic`"));
        }
        let base_value = serde_json::to_value(&file.base).map_err(|e| err("base", e.to_string()))?;
        let mut canonical = file.clone();
        canonical.description = None;
        let hash: String = Sha256::digest(serde_json::to_string(&canonical).unwrap().as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(Self { hash, base_value, plane_risks: risks, risks, axis_risks, file })
    }
}

/// The outcome of one run: which risks occurred, and when.
#[derive(Debug, Clone, PartialEq)]
struct Probe {
    risks: Option<Risks>,
    failure: Option<String>,
}

impl Probe {
    /// Unsafe for the given risks? A numerical failure counts as unsafe.
    fn unsafe_for(&self, risks: RiskSet) -> bool {
        self.risks.as_ref().is_none_or(|r| r.any_in(risks))
    }

    /// The earliest of the given risks and its time.
    fn first(&self, risks: RiskSet) -> (Option<String>, Option<f64>) {
        match &self.risks {
            Some(r) => r.first_in(risks).map_or((None, None), |(r, t)| (Some(r.name().to_string()), Some(t))),
            None => (Some("numerical_failure".into()), None),
        }
    }
}

/// The scenario of a probe: the base at `thrust` with the values `sets`.
fn probe_scenario<K: AsRef<str>>(base: &Value, thrust: f64, sets: &[(K, f64)]) -> Result<Scenario, String> {
    let mut v = base.clone();
    v["thrust_n"] = Value::from(thrust);
    for (path, x) in sets {
        paths::set(&mut v, path.as_ref(), *x).map_err(|e| e.to_string())?;
    }
    serde_json::from_value(v).map_err(|e| e.to_string())
}

fn probe(base: &Value, thrust: f64, sets: &[(&str, f64)]) -> Probe {
    let s = match probe_scenario(base, thrust, sets) {
        Ok(s) => s,
        Err(e) => return Probe { risks: None, failure: Some(e) },
    };
    match tcs_io::guard::catch_panic(|| simulate(&s, &RunOptions::default(), &mut NoObserver)) {
        Ok(Ok(m)) => Probe { risks: Some(m.risks), failure: None },
        Ok(Err(e)) => Probe { risks: None, failure: Some(e.to_string()) },
        Err(panic) => Probe { risks: None, failure: Some(panic.to_string()) },
    }
}

/// The envelope's journal, `OUT/probes.jsonl`: every finished probe of the
/// axes and planes (one line each: the file's hash, the thrust, the values
/// set, the outcome), appended as it completes, so that an envelope stopped
/// part way loses nothing: run again into the same folder, it replays the
/// probes it finds (the same outcome, the same envelope.json) and runs only
/// the others; so are the runs of the probabilistic part's scaled
/// campaigns (a line each, with its scale and index).
pub struct ProbeJournal {
    hash: String,
    /// Each probe's outcome, and whether it came from the file.
    done: std::sync::Mutex<std::collections::HashMap<ProbeKey, (Probe, bool)>>,
    file: std::sync::Mutex<std::fs::File>,
    /// Probes replayed from the file (a probe met again within the run,
    /// the same thrust and values on another axis, is served too, not
    /// counted here).
    pub replayed: std::sync::atomic::AtomicU64,
    /// The first failure to append (the envelope still completes).
    pub error: std::sync::Mutex<Option<String>>,
}

/// A probe's identity: the thrust and the values set, to the bit.
type ProbeKey = (u64, Vec<(String, u64)>);

fn probe_key<S: AsRef<str>>(thrust: f64, sets: &[(S, f64)]) -> ProbeKey {
    (thrust.to_bits(), sets.iter().map(|(p, x)| (p.as_ref().to_string(), x.to_bits())).collect())
}

/// One line of `probes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProbeLine {
    hash: String,
    thrust_n: f64,
    sets: Vec<(String, f64)>,
    risks: Option<Risks>,
    failure: Option<String>,
    /// A run of the probabilistic part (its scale and index in the scaled
    /// campaign; `sets` then empty); absent for a probe of an axis or plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    run: Option<ScaledRun>,
}

/// Run `index` of the probabilistic part's campaign at `scale`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaledRun {
    scale: f64,
    index: u64,
}

impl ProbeLine {
    /// Where the line contradicts itself: a probe has either its risk
    /// times or its failure, each time inside the run (≥ 0, and for a probe
    /// of an axis or plane not after its scenario's end). A resealed edit
    /// that breaks this is refused, not believed.
    fn contradiction(&self, base: &Value) -> Option<String> {
        let risks = match (&self.risks, &self.failure) {
            (Some(r), None) => r,
            (None, Some(_)) => return None,
            (Some(_), Some(_)) => return Some("a probe with both risk times and a failure".into()),
            (None, None) => return Some("a probe with neither risk times nor a failure".into()),
        };
        let scenario = if self.run.is_none() { probe_scenario(base, self.thrust_n, &self.sets).ok() } else { None };
        let end = scenario.as_ref().map_or(f64::INFINITY, Scenario::t_end_s);
        let outside = risks.iter().find_map(|(r, t)| {
            let t = t?;
            (!(t.is_finite() && (0.0..=end).contains(&t))).then(|| {
                format!(
                    "risks.{} = {} s is not a time in the run (0 to {} s)",
                    r.name(),
                    tcs_core::Num(t),
                    tcs_core::Num(end)
                )
            })
        });
        if outside.is_some() {
            return outside;
        }
        // A collision ends the run, and so does a rupture unless the
        // scenario cuts the cable instead (a probabilistic run's scenario
        // is not rebuilt here: its rupture is not taken as an end): no
        // risk comes after the first.
        let cuts = scenario.as_ref().is_none_or(|s| s.after_rupture == tcs_core::AfterRupture::Cut);
        let enders = [Some(tcs_core::Risk::Collision), (!cuts).then_some(tcs_core::Risk::Rupture)];
        let (ender, t_end) = enders
            .into_iter()
            .flatten()
            .filter_map(|r| risks.get(r).map(|t| (r, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        risks.iter().find_map(|(r, t)| {
            t.filter(|&t| t > t_end).map(|t| {
                format!(
                    "risks.{} = {} s is after the run's end at its {} ({} s)",
                    r.name(),
                    tcs_core::Num(t),
                    ender.name(),
                    tcs_core::Num(t_end)
                )
            })
        })
    }

    /// The line's key in the journal: the thrust and the values set, or for
    /// a probabilistic run its scale and index, in a namespace no field
    /// path can take (a path has no NUL).
    fn key(&self) -> ProbeKey {
        match self.run {
            Some(r) => (
                self.thrust_n.to_bits(),
                vec![("\0scale".to_string(), r.scale.to_bits()), ("\0index".to_string(), r.index)],
            ),
            None => probe_key(self.thrust_n, &self.sets),
        }
    }
}

/// Lines of an envelope journal read back at most (each line is held in
/// memory): its coarse scans and its probabilistic runs are each limited
/// to [`MAX_RUNS`], and the bisections of the switches found (at most
/// [`MAX_BISECTIONS`] probes each, ~20 in practice) add a share of that.
const MAX_JOURNAL_LINES: u64 = 3 * MAX_RUNS;

/// File name of the envelope's journal in its output folder.
pub const PROBES: &str = "probes.jsonl";

/// How every line of `probes.jsonl` begins.
const PROBE_START: &str = "{\"hash\":\"";

impl ProbeJournal {
    /// Opens (or starts) `path` for envelope `env`. A torn last line (a
    /// write cut off) is dropped; a damaged line before it, or a probe of
    /// another envelope file, is an error naming the line.
    pub fn open(path: &std::path::Path, env: &Envelope) -> Result<Self, crate::error::RunnerError> {
        use crate::error::RunnerError::{Conflict, Io};
        let mut done = std::collections::HashMap::new();
        let mut good_len = 0u64;
        let mut torn = false;
        // How each of this envelope's lines begins (a torn one too).
        let start = format!("{PROBE_START}{}\"", env.hash);
        if let Some(mut lines) = tcs_io::fsio::JournalLines::open(path)? {
            // Bounded like every journal (fsio::MAX_LINE_BYTES a line), and
            // in its count: a planted file cannot exhaust memory.
            while let Some(line) = lines.next_line()? {
                let no = line.no;
                if no > MAX_JOURNAL_LINES {
                    return Err(Conflict(format!(
                        "{}:{no}: beyond {MAX_JOURNAL_LINES} probes: not an envelope journal",
                        path.display()
                    )));
                }
                let parsed = tcs_io::seal::split(line.bytes)
                    .ok()
                    .and_then(|(object, _)| serde_json::from_slice::<ProbeLine>(&object).ok());
                match parsed {
                    Some(l) if line.complete => {
                        if l.hash != env.hash {
                            return Err(Conflict(format!(
                                "{}:{no}: a probe of another envelope file (hash {}, this file {}): choose another --out",
                                path.display(),
                                crate::run::runner::short_hash(&l.hash),
                                crate::run::runner::short_hash(&env.hash)
                            )));
                        }
                        if let Err(e) = tcs_io::seal::open(&env.hash, line.bytes) {
                            return Err(Conflict(format!("{}:{no}: {e}", path.display())));
                        }
                        if let Some(why) = l.contradiction(&env.base_value) {
                            return Err(Conflict(format!("{}:{no}: {why}: the line was edited", path.display())));
                        }
                        let key = l.key();
                        let probe = Probe { risks: l.risks, failure: l.failure };
                        // One probe, one outcome: a second line for it must
                        // repeat it (another verdict moved a boundary).
                        if done.get(&key).is_some_and(|(first, _): &(Probe, bool)| *first != probe) {
                            return Err(Conflict(format!(
                                "{}:{no}: this probe is also an earlier line, with another outcome: one probe, two results",
                                path.display()
                            )));
                        }
                        done.insert(key, (probe, true));
                        good_len += line.bytes.len() as u64;
                    }
                    _ => {
                        // Only the beginning of a probe line is a torn
                        // write (a user's file of the name is refused).
                        let cut = (!line.complete || tcs_io::seal::is_torn(line.bytes))
                            && tcs_io::seal::is_cut_from(line.bytes, &start);
                        // Whole JSON that is not a sealed probe: say why.
                        let why = if cut {
                            String::new()
                        } else {
                            tcs_io::seal::split(line.bytes).err().map(|e| format!(": {e}")).unwrap_or_default()
                        };
                        if cut && lines.rest_is_blank()? {
                            torn = true;
                            break;
                        }
                        return Err(Conflict(format!("{}:{no}: not an envelope probe{why}", path.display())));
                    }
                }
            }
        }
        let file = tcs_io::fsio::open_append(path)?;
        if torn {
            file.set_len(good_len).map_err(|e| Io { path: path.to_path_buf(), source: e })?;
        }
        Ok(Self {
            hash: env.hash.clone(),
            done: std::sync::Mutex::new(done),
            file: std::sync::Mutex::new(file),
            replayed: std::sync::atomic::AtomicU64::new(0),
            error: std::sync::Mutex::new(None),
        })
    }

    /// The probe's outcome from the journal, or run and journaled (a
    /// failure to append is kept in `error`; the outcome is returned).
    fn probe(&self, base: &Value, thrust: f64, sets: &[(&str, f64)]) -> Probe {
        let line_sets = sets.iter().map(|(k, x)| (k.to_string(), *x)).collect();
        self.journaled(thrust, line_sets, None, || probe(base, thrust, sets))
    }

    /// Run `r` of the probabilistic part at `thrust`, from the journal or
    /// made by `make` and journaled.
    fn scaled_run(&self, thrust: f64, r: ScaledRun, make: impl FnOnce() -> Probe) -> Probe {
        self.journaled(thrust, Vec::new(), Some(r), make)
    }

    /// The outcome of the probe or run that `thrust`, `sets` and `run`
    /// name: from the journal, or made by `make` and appended.
    fn journaled(
        &self,
        thrust: f64,
        sets: Vec<(String, f64)>,
        run: Option<ScaledRun>,
        make: impl FnOnce() -> Probe,
    ) -> Probe {
        let mut line = ProbeLine { hash: self.hash.clone(), thrust_n: thrust, sets, risks: None, failure: None, run };
        let key = line.key();
        {
            let mut done = self.done.lock().unwrap_or_else(|e| e.into_inner());
            // A probabilistic run is asked for once: its entry is dropped
            // when replayed, so memory does not grow with the scales' runs.
            let hit = if run.is_some() { done.remove(&key) } else { done.get(&key).cloned() };
            if let Some((p, from_file)) = hit {
                if from_file {
                    self.replayed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                return p;
            }
        }
        let p = make();
        (line.risks, line.failure) = (p.risks, p.failure.clone());
        let written = serde_json::to_string(&line).map_err(|e| e.to_string()).and_then(|text| {
            use std::io::Write;
            let text = tcs_io::seal::seal(&self.hash, &text) + "\n";
            let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
            f.write_all(text.as_bytes()).map_err(|e| e.to_string())
        });
        if let Err(e) = written {
            self.error.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert(format!("{PROBES}: {e}"));
        }
        if run.is_none() {
            self.done.lock().unwrap_or_else(|e| e.into_inner()).insert(key, (p.clone(), false));
        }
        p
    }
}

/// A scan point: magnitude and the risks that occurred.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanPoint {
    pub magnitude: f64,
    pub risks: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// A located safe/unsafe switch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    /// `safe_to_unsafe` or `unsafe_to_safe` with growing magnitude.
    pub kind: String,
    /// The magnitude on the unsafe side of the final bracket.
    pub magnitude: f64,
    pub bracket: [f64; 2],
    /// The first counted risk at `magnitude`, and its time.
    pub risk: Option<String>,
    pub t_s: Option<f64>,
}

/// The boundary for one criterion ("any" counted risk, or one risk), from
/// every probe of the axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boundary {
    /// The smallest magnitude at which a probe saw the risk (the range's
    /// start when unsafe there), or null when every probe was clean.
    pub critical: Option<f64>,
    /// [largest clean probe below `critical`, `critical`] (null below at
    /// the range's start).
    pub bracket: Option<[Option<f64>; 2]>,
    pub risk: Option<String>,
    pub t_s: Option<f64>,
    /// Every safe/unsafe switch between neighbouring probes.
    pub switches: Vec<Switch>,
    /// Unsafe, then safe again at a larger magnitude: the boundary is not
    /// monotone and `critical` alone does not describe it.
    pub non_monotone: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisResult {
    pub name: String,
    pub field: String,
    pub unit: String,
    pub direction: f64,
    pub range: [f64; 2],
    pub tolerance: f64,
    pub thrust_n: f64,
    /// Any counted risk.
    pub any: Boundary,
    /// Each counted risk on its own.
    pub per_risk: BTreeMap<String, Boundary>,
    /// Every probe of the axis (coarse scan and bisections), by magnitude.
    pub probes: Vec<ScanPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RayResult {
    pub angle_deg: f64,
    /// The boundary point [x, y] (field values), or null if safe to the end.
    pub point: Option<[f64; 2]>,
    /// Fraction of the ray at the boundary.
    pub fraction: Option<f64>,
    pub risk: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneResult {
    pub name: String,
    pub x_field: String,
    pub y_field: String,
    pub thrust_n: f64,
    /// The boundary polyline, ray by ray (rays safe to their end are left out).
    pub polyline: Vec<[f64; 2]>,
    pub rays: Vec<RayResult>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleResult {
    pub scale: f64,
    pub n: u64,
    pub failures: u64,
    /// One-sided 95% Clopper–Pearson upper bound on P(counted risk).
    pub upper95: f64,
    pub below_target: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbabilisticResult {
    pub thrust_n: f64,
    pub target: f64,
    pub risks: Vec<String>,
    /// The largest scale such that it and every smaller scale tried stay
    /// below the target; null if even the smallest does not.
    pub max_scale: Option<f64>,
    pub scales: Vec<ScaleResult>,
}

/// `envelope.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeReport {
    pub schema_version: u32,
    pub tcs_version: String,
    pub name: String,
    pub hash: String,
    pub thrust_n: Vec<f64>,
    pub risks: Vec<String>,
    pub axes: Vec<AxisResult>,
    pub planes: Vec<PlaneResult>,
    pub probabilistic: Vec<ProbabilisticResult>,
    /// Simulations made.
    pub runs: u64,
}

fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

/// The midpoint of a bracket, if it lies strictly inside it (a bracket at
/// floating-point resolution has none).
fn midpoint(lo: f64, hi: f64) -> Option<f64> {
    let m = lo + 0.5 * (hi - lo);
    (lo < m && m < hi).then_some(m)
}

/// At most this many bisection rounds (each halves every open bracket).
const MAX_ROUNDS: usize = MAX_BISECTIONS as usize;

/// Refines every safe/unsafe switch of every criterion in the pool of
/// probes until each bracket is narrower than `tol` (or at floating-point
/// resolution). Each round probes the midpoints of all open brackets of all
/// criteria at once, in parallel; every probe then serves every criterion.
fn refine_pool(f: &(dyn Fn(f64) -> Probe + Sync), criteria: &[RiskSet], pool: &mut Vec<(f64, Probe)>, tol: f64) -> u64 {
    let mut runs = 0;
    for _ in 0..MAX_ROUNDS {
        let mut mids: Vec<f64> = Vec::new();
        for &crit in criteria {
            for w in pool.windows(2) {
                let ((a, pa), (b, pb)) = (&w[0], &w[1]);
                if pa.unsafe_for(crit) != pb.unsafe_for(crit) && b - a > tol {
                    mids.extend(midpoint(*a, *b));
                }
            }
        }
        mids.sort_by(f64::total_cmp);
        mids.dedup();
        if mids.is_empty() {
            break;
        }
        let probes: Vec<(f64, Probe)> = mids.par_iter().map(|&m| (m, f(m))).collect();
        runs += probes.len() as u64;
        pool.extend(probes);
        pool.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
    runs
}

/// The boundary of one criterion from the pool.
fn boundary(crit: RiskSet, pool: &[(f64, Probe)]) -> Boundary {
    let states: Vec<bool> = pool.iter().map(|(_, p)| p.unsafe_for(crit)).collect();
    let switches: Vec<Switch> = (0..pool.len().saturating_sub(1))
        .filter(|&i| states[i] != states[i + 1])
        .map(|i| {
            let (lo, hi) = (pool[i].0, pool[i + 1].0);
            let (kind, at) = if states[i] { ("unsafe_to_safe", i) } else { ("safe_to_unsafe", i + 1) };
            let (risk, t_s) = pool[at].1.first(crit);
            Switch { kind: kind.into(), magnitude: pool[at].0, bracket: [lo, hi], risk, t_s }
        })
        .collect();
    let first = states.iter().position(|s| *s);
    let (critical, bracket, risk, t_s) = match first {
        None => (None, None, None, None),
        Some(i) => {
            let (risk, t) = pool[i].1.first(crit);
            let below = (i > 0).then(|| pool[i - 1].0);
            (Some(pool[i].0), Some([below, Some(pool[i].0)]), risk, t)
        }
    };
    let non_monotone = switches.iter().any(|s| s.kind == "unsafe_to_safe");
    Boundary { critical, bracket, risk, t_s, switches, non_monotone }
}

/// Bisects a ray between `a` (safe) and `b` (unsafe) to `tol` or to
/// floating-point resolution; returns the unsafe end and its probe.
fn bisect_ray(
    f: &(dyn Fn(f64) -> Probe + Sync),
    crit: RiskSet,
    a: f64,
    b: f64,
    pb: &Probe,
    tol: f64,
) -> (f64, Probe, u64) {
    let (mut lo, mut hi, mut phi) = (a, b, pb.clone());
    let mut runs = 0;
    while hi - lo > tol && runs < MAX_BISECTIONS as u64 {
        let Some(m) = midpoint(lo, hi) else { break };
        let pm = f(m);
        runs += 1;
        if pm.unsafe_for(crit) {
            hi = m;
            phi = pm;
        } else {
            lo = m;
        }
    }
    (hi, phi, runs)
}

fn scan_point(m: f64, p: &Probe) -> ScanPoint {
    ScanPoint {
        magnitude: m,
        risks: p.risks.map_or_else(Vec::new, |r| r.occurred().names()),
        failure: p.failure.clone(),
    }
}

/// The campaign with every dispersion scaled by `s`.
pub fn scaled_campaign(c: &CampaignFile, s: f64) -> CampaignFile {
    let mut cf = c.clone();
    cf.dispersions = cf.dispersions.iter().map(|(k, d)| (k.clone(), scale_distribution(d, s))).collect();
    cf
}

/// Scales a distribution's spread about its centre by `s`.
pub fn scale_distribution(d: &Distribution, s: f64) -> Distribution {
    match d {
        Distribution::Uniform([lo, hi]) => {
            let (c, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            if s == 0.0 {
                Distribution::Fixed(c)
            } else {
                Distribution::Uniform([c - s * h, c + s * h])
            }
        }
        Distribution::Normal(NormalSpec { mean, std, truncate }) => {
            if s == 0.0 {
                Distribution::Fixed(*mean)
            } else {
                Distribution::Normal(NormalSpec {
                    mean: *mean,
                    std: std * s,
                    truncate: truncate.map(|[a, b]| [mean + s * (a - mean), mean + s * (b - mean)]),
                })
            }
        }
        Distribution::LogUniform([lo, hi]) => {
            let (c, h) = (0.5 * (lo.ln() + hi.ln()), 0.5 * (hi.ln() - lo.ln()));
            if s == 0.0 {
                Distribution::Fixed(c.exp())
            } else {
                Distribution::LogUniform([(c - s * h).exp(), (c + s * h).exp()])
            }
        }
        Distribution::Grid(v) => {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            Distribution::Grid(v.iter().map(|x| m + s * (x - m)).collect())
        }
        Distribution::Fixed(x) => Distribution::Fixed(*x),
    }
}

/// Runs the envelope; `on_probe` is called after every simulation (for
/// progress); with `journal` every probe of the axes and planes is taken
/// from it or appended to it ([`ProbeJournal`]).
#[expect(
    clippy::too_many_lines,
    reason = "the stages of an envelope (axes, planes, probabilistic part) over one shared pool of probes"
)]
pub fn run(env: &Envelope, on_probe: &(dyn Fn() + Sync), journal: Option<&ProbeJournal>) -> EnvelopeReport {
    let f = &env.file;
    let base = &env.base_value;
    let journaled = |base: &Value, thrust: f64, sets: &[(&str, f64)]| match journal {
        Some(j) => j.probe(base, thrust, sets),
        None => probe(base, thrust, sets),
    };
    let mut total_runs = 0u64;

    // Axes: per (thrust, axis) a coarse scan, then every switch of every
    // criterion refined on one shared pool of probes.
    let jobs: Vec<(usize, usize)> =
        (0..f.thrust_n.len()).flat_map(|t| (0..f.axes.len()).map(move |a| (t, a))).collect();
    let axes: Vec<(AxisResult, u64)> = jobs
        .par_iter()
        .map(|&(ti, ai)| {
            let thrust = f.thrust_n[ti];
            let a = &f.axes[ai];
            let crit = env.axis_risks[ai];
            let field = a.field.clone();
            let dir = a.direction;
            let eval = move |m: f64| {
                let p = journaled(base, thrust, &[(field.as_str(), dir * m)]);
                on_probe();
                p
            };
            let mags = linspace(a.range[0], a.range[1], a.scan_points);
            let mut pool: Vec<(f64, Probe)> = mags.par_iter().map(|m| (*m, eval(*m))).collect();
            let mut runs = pool.len() as u64;
            let criteria: Vec<RiskSet> =
                std::iter::once(crit).chain(crit.iter().map(|r| [r].into_iter().collect())).collect();
            runs += refine_pool(&eval, &criteria, &mut pool, a.tolerance);
            let any = boundary(crit, &pool);
            let per_risk: BTreeMap<String, Boundary> =
                crit.iter().map(|r| (r.name().to_string(), boundary([r].into_iter().collect(), &pool))).collect();
            (
                AxisResult {
                    name: a.name.clone(),
                    field: a.field.clone(),
                    unit: a.unit.clone(),
                    direction: a.direction,
                    range: a.range,
                    tolerance: a.tolerance,
                    thrust_n: thrust,
                    any,
                    per_risk,
                    probes: pool.iter().map(|(m, p)| scan_point(*m, p)).collect(),
                },
                runs,
            )
        })
        .collect();
    total_runs += axes.iter().map(|a| a.1).sum::<u64>();

    // Planes: rays from the origin, coarse scan then bisection on each ray.
    let jobs: Vec<(usize, usize, usize)> = (0..f.thrust_n.len())
        .flat_map(|t| (0..f.planes.len()).flat_map(move |p| (0..f.planes[p].rays).map(move |r| (t, p, r))))
        .collect();
    let rays: Vec<(usize, usize, RayResult, u64)> = jobs
        .par_iter()
        .map(|&(ti, pi, ri)| {
            let p = &f.planes[pi];
            let thrust = f.thrust_n[ti];
            let angle = 90.0 * ri as f64 / (p.rays - 1) as f64;
            let (s, c) = angle.to_radians().sin_cos();
            let (xf, yf) = (p.x.field.clone(), p.y.field.clone());
            let (xm, ym) = (p.x.direction * p.x.range[1], p.y.direction * p.y.range[1]);
            let at = move |fr: f64| [fr * c * xm, fr * s * ym];
            let eval = move |fr: f64| {
                let [x, y] = at(fr);
                let p = journaled(base, thrust, &[(xf.as_str(), x), (yf.as_str(), y)]);
                on_probe();
                p
            };
            let fr = linspace(0.0, 1.0, p.scan_points);
            let probes: Vec<Probe> = fr.iter().map(|x| eval(*x)).collect();
            let mut runs = fr.len() as u64;
            let crit = env.plane_risks;
            let first = (0..fr.len()).find(|&i| probes[i].unsafe_for(crit));
            let res = match first {
                None => RayResult { angle_deg: angle, point: None, fraction: None, risk: None },
                Some(0) => RayResult {
                    angle_deg: angle,
                    point: Some(at(0.0)),
                    fraction: Some(0.0),
                    risk: probes[0].first(crit).0,
                },
                Some(i) => {
                    let (hi, pu, r) = bisect_ray(&eval, crit, fr[i - 1], fr[i], &probes[i], p.tolerance);
                    runs += r;
                    RayResult { angle_deg: angle, point: Some(at(hi)), fraction: Some(hi), risk: pu.first(crit).0 }
                }
            };
            (ti, pi, res, runs)
        })
        .collect();
    total_runs += rays.iter().map(|r| r.3).sum::<u64>();
    let mut planes = Vec::new();
    for ti in 0..f.thrust_n.len() {
        for (pi, p) in f.planes.iter().enumerate() {
            let rs: Vec<RayResult> = rays.iter().filter(|r| r.0 == ti && r.1 == pi).map(|r| r.2.clone()).collect();
            planes.push(PlaneResult {
                name: p.name.clone(),
                x_field: p.x.field.clone(),
                y_field: p.y.field.clone(),
                thrust_n: f.thrust_n[ti],
                polyline: rs.iter().filter_map(|r| r.point).collect(),
                rays: rs,
            });
        }
    }

    // Probabilistic envelope.
    let mut probabilistic = Vec::new();
    if let Some(pr) = &f.probabilistic {
        let crit = risk_set("", &pr.risks, env.risks).unwrap_or(env.risks);
        // Every scale validated in `Envelope::new`.
        let campaigns: Vec<(f64, crate::design::spec::Campaign)> = pr
            .scales
            .iter()
            .filter_map(|&s| crate::design::spec::Campaign::new(scaled_campaign(&pr.campaign, s)).ok().map(|c| (s, c)))
            .collect();
        let runs_per: Vec<Vec<Vec<bool>>> = campaigns
            .iter()
            .map(|(scale, c)| {
                let sampler = crate::design::sampling::Sampler::new(c);
                // Each run's verdict: unsafe for `crit`, a failed run unsafe too.
                let make = |i: u64| {
                    let r = crate::run::record::execute(&sampler, i, false);
                    match r.status {
                        crate::run::record::Status::Ok => Probe { risks: Some(r.risks), failure: None },
                        _ => Probe { risks: None, failure: Some(r.message.unwrap_or_else(|| "failed".into())) },
                    }
                };
                let unsafe_runs: Vec<bool> = (0..c.total_runs())
                    .into_par_iter()
                    .map(|i| {
                        let p = match journal {
                            Some(j) => {
                                let thrust = c.file.thrust_n[(i / c.samples) as usize];
                                j.scaled_run(thrust, ScaledRun { scale: *scale, index: i }, || make(i))
                            }
                            None => make(i),
                        };
                        on_probe();
                        p.unsafe_for(crit)
                    })
                    .collect();
                total_runs += unsafe_runs.len() as u64;
                // Run i is at thrust level i / samples: one chunk a level.
                unsafe_runs.chunks(c.samples as usize).map(<[bool]>::to_vec).collect()
            })
            .collect();
        for (ti, thrust) in pr.campaign.thrust_n.iter().enumerate() {
            let mut scales = Vec::new();
            for ((s, _), per_thrust) in campaigns.iter().zip(&runs_per) {
                let v = &per_thrust[ti];
                let n = v.len() as u64;
                let k = v.iter().filter(|x| **x).count() as u64;
                let upper = clopper_pearson_upper(k, n, 0.95);
                scales.push(ScaleResult { scale: *s, n, failures: k, upper95: upper, below_target: upper < pr.target });
            }
            let mut order: Vec<&ScaleResult> = scales.iter().collect();
            order.sort_by(|a, b| a.scale.total_cmp(&b.scale));
            let mut max_scale = None;
            for r in order {
                if r.below_target {
                    max_scale = Some(r.scale);
                } else {
                    break;
                }
            }
            probabilistic.push(ProbabilisticResult {
                thrust_n: *thrust,
                target: pr.target,
                risks: crit.names(),
                max_scale,
                scales,
            });
        }
    }

    EnvelopeReport {
        schema_version: crate::run::runner::SCHEMA_VERSION,
        tcs_version: crate::run::runner::TCS_VERSION.to_string(),
        name: f.name.clone(),
        hash: env.hash.clone(),
        thrust_n: f.thrust_n.clone(),
        risks: env.risks.names(),
        axes: axes.into_iter().map(|a| a.0).collect(),
        planes,
        probabilistic,
        runs: total_runs,
    }
}

fn fmt_mag(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// One table of an envelope's results: the same tables make `envelope.md`,
/// the terminal summary and the HTML report.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub title: String,
    pub note: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

fn with_unit(m: f64, unit: &str) -> String {
    format!("{} {unit}", fmt_mag(m))
}

/// A switch list: "unsafe from 1.28, safe from 2.42, unsafe from 2.7".
fn switch_text(b: &Boundary, unit: &str) -> String {
    let mut parts = Vec::new();
    if b.critical.is_some() && b.switches.first().is_none_or(|s| s.kind == "unsafe_to_safe") {
        parts.push(format!(
            "unsafe from the range's start {}",
            b.critical.map(|m| with_unit(m, unit)).unwrap_or_default()
        ));
    }
    for s in &b.switches {
        let what = if s.kind == "safe_to_unsafe" { "unsafe" } else { "safe" };
        // The first magnitude of the new state.
        let at = if s.kind == "safe_to_unsafe" { s.magnitude } else { s.bracket[1] };
        parts.push(format!("{what} from {}", with_unit(at, unit)));
    }
    parts.join(", ")
}

/// The tables of an envelope report.
#[expect(clippy::too_many_lines, reason = "one table after another, in the order envelope.md shows them")]
pub fn tables(r: &EnvelopeReport) -> Vec<Table> {
    let mut out = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for a in &r.axes {
        if !names.contains(&a.name.as_str()) {
            names.push(&a.name);
        }
    }
    let find = |n: &str, f: f64| r.axes.iter().find(|a| a.name == n && a.thrust_n == f);
    let mut header = vec!["deviation".to_string()];
    header.extend(r.thrust_n.iter().map(|f| format!("F = {f} N")));
    let rows = names
        .iter()
        .map(|n| {
            let unit = find(n, r.thrust_n[0]).map_or("", |a| a.unit.as_str());
            let mut row = vec![format!("{n} ({unit})")];
            for f in &r.thrust_n {
                row.push(match find(n, *f) {
                    Some(a) => match a.any.critical {
                        Some(m) => format!(
                            "{} ({}{}){}",
                            with_unit(m, &a.unit),
                            a.any.risk.as_deref().unwrap_or("?"),
                            a.any.t_s.map(|t| format!(", t = {t:.0} s")).unwrap_or_default(),
                            if a.any.non_monotone { " non-monotone" } else { "" }
                        ),
                        None => format!("safe to {}", with_unit(a.range[1], &a.unit)),
                    },
                    None => "—".into(),
                });
            }
            row
        })
        .collect();
    if !r.axes.is_empty() {
        out.push(Table {
            title: "Critical deviations".into(),
            note: format!(
                "Counted risks: {}. Each cell: the smallest deviation at which a probe saw a counted risk (bisected to the axis tolerance), the risk that occurs first there, and when; `safe to X` = no counted risk up to the end X of the scanned range; `non-monotone` = safe again at a larger deviation (see below).",
                r.risks.join(", ")
            ),
            header,
            rows,
        });
        let mut header = vec!["deviation".to_string(), "F (N)".to_string()];
        header.extend(r.risks.iter().cloned());
        let rows = r
            .axes
            .iter()
            .map(|a| {
                let mut row = vec![format!("{} ({})", a.name, a.unit), a.thrust_n.to_string()];
                for name in &r.risks {
                    row.push(match a.per_risk.get(name) {
                        Some(b) => match b.critical {
                            Some(m) => format!("{}{}", fmt_mag(m), if b.non_monotone { "*" } else { "" }),
                            None => "—".into(),
                        },
                        None => "n/a".into(),
                    });
                }
                row
            })
            .collect();
        out.push(Table {
            title: "Each risk on its own".into(),
            note: "The smallest deviation at which any probe of the axis saw the risk (every probe of the scan and of every bisection serves every risk); `—` = never seen in the range; `*` = non-monotone.".into(),
            header,
            rows,
        });
        let mut rows = Vec::new();
        for a in &r.axes {
            let crits =
                std::iter::once(("any counted risk", &a.any)).chain(a.per_risk.iter().map(|(k, b)| (k.as_str(), b)));
            for (what, b) in crits {
                if b.non_monotone {
                    rows.push(vec![a.name.clone(), a.thrust_n.to_string(), what.to_string(), switch_text(b, &a.unit)]);
                }
            }
        }
        if !rows.is_empty() {
            out.push(Table {
                title: "Non-monotone boundaries".into(),
                note: "Unsafe, then safe again at a larger deviation: the critical value alone does not describe the boundary. Every switch between neighbouring probes:".into(),
                header: ["deviation", "F (N)", "risk", "switches"].map(String::from).to_vec(),
                rows,
            });
        }
    }
    if !r.planes.is_empty() {
        let rows = r
            .planes
            .iter()
            .map(|p| {
                let pts: Vec<String> =
                    p.polyline.iter().map(|[x, y]| format!("({}, {})", fmt_mag(*x), fmt_mag(*y))).collect();
                vec![
                    p.name.clone(),
                    p.thrust_n.to_string(),
                    format!("{} × {}", p.x_field, p.y_field),
                    if pts.is_empty() { "safe on every ray".into() } else { pts.join(", ") },
                ]
            })
            .collect();
        out.push(Table {
            title: "Planes".into(),
            note: "Boundary polylines in field values, one point per ray from the origin (the first counted risk along the ray).".into(),
            header: ["plane", "F (N)", "fields", "boundary"].map(String::from).to_vec(),
            rows,
        });
    }
    if !r.probabilistic.is_empty() {
        let rows = r
            .probabilistic
            .iter()
            .map(|p| {
                let tried: Vec<String> = p
                    .scales
                    .iter()
                    .map(|x| format!("{}: {}/{} ≤ {:.3}", fmt_mag(x.scale), x.failures, x.n, x.upper95))
                    .collect();
                vec![
                    p.thrust_n.to_string(),
                    p.target.to_string(),
                    p.max_scale.map(fmt_mag).unwrap_or_else(|| "none".into()),
                    tried.join("; "),
                ]
            })
            .collect();
        out.push(Table {
            title: "Probabilistic envelope".into(),
            note: "The largest scale of the dispersions whose one-sided 95% Clopper–Pearson bound on P(counted risk) stays below the target.".into(),
            header: ["F (N)", "target", "largest safe scale", "scales tried (failures/n ≤ 95% upper bound)"]
                .map(String::from)
                .to_vec(),
            rows,
        });
    }
    out
}

/// Text from a file (an axis or plane name, a unit) as one Markdown table
/// cell or line: `|` escaped, line breaks and other control characters as
/// spaces, so that no name splits a row or starts a new one.
fn md_text(x: &str) -> String {
    md_line(x).replace('|', "\\|")
}

/// Text as one Markdown line: control characters as spaces.
fn md_line(x: &str) -> String {
    x.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

fn md_table(t: &Table) -> String {
    let row = |cells: &[String]| cells.iter().map(|c| md_text(c)).collect::<Vec<_>>().join(" | ");
    let mut s = format!("## {}\n\n{}\n\n| {} |\n|", md_line(&t.title), md_line(&t.note), row(&t.header));
    s += &" --- |".repeat(t.header.len());
    s.push('\n');
    for r in &t.rows {
        s += &format!("| {} |\n", row(r));
    }
    s
}

/// `envelope.md`: every table of [`tables`].
pub fn markdown(r: &EnvelopeReport) -> String {
    let mut s = format!("# Safe envelope: {}\n", md_line(&r.name));
    for t in tables(r) {
        s.push('\n');
        s += &md_table(&t);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::{md_table, md_text, Table};

    /// A name with a pipe, a line break or an escape keeps its table row:
    /// `|` escaped, control characters as spaces (an axis named "spin | z"
    /// split envelope.md's rows, the hostile pass).
    #[test]
    fn markdown_cells_cannot_break_a_table() {
        assert_eq!(md_text("spin | z\nnew row\u{1b}[2J"), "spin \\| z new row [2J");
        let t =
            Table { title: "t".into(), note: "n".into(), header: vec!["a|b".into()], rows: vec![vec!["x\ny".into()]] };
        let md = md_table(&t);
        assert!(md.ends_with("| a\\|b |\n| --- |\n| x y |\n"), "{md}");
    }
}
