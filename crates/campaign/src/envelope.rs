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
use tcs_core::{NoObserver, Risks, Scenario, RISK_NAMES};

use crate::limits::{MAX_BISECTIONS, MAX_RAYS, MAX_RUNS, MAX_SCALES, MAX_SCAN_POINTS, MAX_THRUST_LEVELS};
use crate::paths;
use crate::spec::{CampaignFile, Distribution, NormalSpec, SpecError};
use crate::stats::clopper_pearson_upper;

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
    /// Risks that count (default: all seven).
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

fn risk_indices(field: &str, names: &Option<Vec<String>>, default: &[usize]) -> Result<Vec<usize>, SpecError> {
    match names {
        None => Ok(default.to_vec()),
        Some(v) => {
            let mut out = Vec::new();
            for n in v {
                let i = RISK_NAMES
                    .iter()
                    .position(|r| r == n)
                    .ok_or_else(|| err(field, format!("unknown risk `{n}`; risks: {}", RISK_NAMES.join(", "))))?;
                out.push(i);
            }
            if out.is_empty() {
                return Err(err(field, "needs at least one risk"));
            }
            Ok(out)
        }
    }
}

fn check_axis(field: &str, a: &AxisSpec, valid: &[String]) -> Result<(), SpecError> {
    if !valid.iter().any(|p| p == &a.field) {
        return Err(err(
            format!("{field}.field"),
            format!("unknown field path `{}`; valid paths: {}", a.field, valid.join(", ")),
        ));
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
        return Err(err(format!("{field}.tolerance"), format!("must be > 0, got {}", a.tolerance)));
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
    risks: Vec<usize>,
    axis_risks: Vec<Vec<usize>>,
    plane_risks: Vec<usize>,
}

impl Envelope {
    pub fn new(file: EnvelopeFile) -> Result<Self, SpecError> {
        crate::spec::check_name("name", &file.name)?;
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
                return Err(err(format!("thrust_n[{i}]"), format!("must be a finite number ≥ 0, got {f}")));
            }
            let s = Scenario { thrust_n: *f, ..file.base.clone() };
            s.validate().map_err(|e| err(format!("base.{}", e.field), e.message))?;
        }
        let all: Vec<usize> = (0..RISK_NAMES.len()).collect();
        let risks = risk_indices("risks", &file.risks, &all)?;
        let valid = paths::valid_paths();
        let mut axis_risks = Vec::new();
        for (i, a) in file.axes.iter().enumerate() {
            check_axis(&format!("axes[{i}]"), a, &valid)?;
            axis_risks.push(risk_indices(&format!("axes[{i}].risks"), &a.risks, &risks)?);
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
                    format!("must be in [1e-12, 1) (fraction of the ray), got {}", p.tolerance),
                ));
            }
        }
        if let Some(pr) = &file.probabilistic {
            crate::spec::Campaign::new(pr.campaign.clone())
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
                let c = crate::spec::Campaign::new(scaled_campaign(&pr.campaign, sc))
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
                return Err(err("probabilistic.target", format!("must be in (0, 1), got {}", pr.target)));
            }
            risk_indices("probabilistic.risks", &pr.risks, &risks)?;
        }
        let base_value = serde_json::to_value(&file.base).map_err(|e| err("base", e.to_string()))?;
        let mut canonical = file.clone();
        canonical.description = None;
        let hash: String = Sha256::digest(serde_json::to_string(&canonical).unwrap().as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(Self { hash, base_value, plane_risks: risks.clone(), risks, axis_risks, file })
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
    fn unsafe_for(&self, risks: &[usize]) -> bool {
        match &self.risks {
            Some(r) => {
                let a = r.as_array();
                risks.iter().any(|&i| a[i].is_some())
            }
            None => true,
        }
    }

    /// The earliest counted risk and its time.
    fn first(&self, risks: &[usize]) -> (Option<String>, Option<f64>) {
        match &self.risks {
            Some(r) => {
                let a = r.as_array();
                risks
                    .iter()
                    .filter_map(|&i| a[i].map(|t| (RISK_NAMES[i].to_string(), t)))
                    .min_by(|x, y| x.1.total_cmp(&y.1))
                    .map_or((None, None), |(n, t)| (Some(n), Some(t)))
            }
            None => (Some("numerical_failure".into()), None),
        }
    }
}

fn probe(base: &Value, thrust: f64, sets: &[(&str, f64)]) -> Probe {
    let mut v = base.clone();
    v["thrust_n"] = Value::from(thrust);
    for (path, x) in sets {
        if let Err(e) = paths::set(&mut v, path, *x) {
            return Probe { risks: None, failure: Some(e) };
        }
    }
    let s: Scenario = match serde_json::from_value(v) {
        Ok(s) => s,
        Err(e) => return Probe { risks: None, failure: Some(e.to_string()) },
    };
    match crate::guard::catch_panic(|| simulate(&s, &RunOptions::default(), &mut NoObserver)) {
        Ok(Ok(m)) => Probe { risks: Some(m.risks), failure: None },
        Ok(Err(e)) => Probe { risks: None, failure: Some(e.to_string()) },
        Err(panic) => Probe { risks: None, failure: Some(panic) },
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

/// The boundary for one criterion ("any" counted risk, or one risk).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boundary {
    /// The smallest unsafe magnitude in the range (the range's start when
    /// unsafe there), or null when the whole range is safe.
    pub critical: Option<f64>,
    pub risk: Option<String>,
    pub t_s: Option<f64>,
    pub switches: Vec<Switch>,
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
    pub scan: Vec<ScanPoint>,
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

/// Bisects a switch between `a` (one state) and `b` (the other); returns
/// the final bracket and the probe at its unsafe end.
fn bisect(
    f: &(dyn Fn(f64) -> Probe + Sync),
    crit: &[usize],
    a: f64,
    b: f64,
    pa: &Probe,
    pb: &Probe,
    tol: f64,
) -> (f64, f64, Probe, u64) {
    let (mut lo, mut hi) = (a, b);
    let (mut plo, mut phi) = (pa.clone(), pb.clone());
    let lo_unsafe = plo.unsafe_for(crit);
    let mut runs = 0;
    // Bounded: at most MAX_BISECTIONS halvings, and never past the spacing
    // of doubles (the midpoint equal to an end).
    while (hi - lo).abs() > tol && runs < MAX_BISECTIONS as u64 {
        let m = 0.5 * (lo + hi);
        if m == lo || m == hi {
            break;
        }
        let pm = f(m);
        runs += 1;
        if pm.unsafe_for(crit) == lo_unsafe {
            lo = m;
            plo = pm;
        } else {
            hi = m;
            phi = pm;
        }
    }
    if lo_unsafe {
        (lo, hi, plo, runs)
    } else {
        (lo, hi, phi, runs)
    }
}

fn boundary(
    f: &(dyn Fn(f64) -> Probe + Sync),
    crit: &[usize],
    mags: &[f64],
    probes: &[Probe],
    tol: f64,
) -> (Boundary, u64) {
    let states: Vec<bool> = probes.iter().map(|p| p.unsafe_for(crit)).collect();
    let pairs: Vec<usize> = (0..mags.len() - 1).filter(|&i| states[i] != states[i + 1]).collect();
    let results: Vec<(Switch, u64)> = pairs
        .par_iter()
        .map(|&i| {
            let (lo, hi, pu, runs) = bisect(f, crit, mags[i], mags[i + 1], &probes[i], &probes[i + 1], tol);
            let (risk, t_s) = pu.first(crit);
            let kind = if states[i] { "unsafe_to_safe" } else { "safe_to_unsafe" };
            let magnitude = if states[i] { lo } else { hi };
            (Switch { kind: kind.into(), magnitude, bracket: [lo, hi], risk, t_s }, runs)
        })
        .collect();
    let runs = results.iter().map(|r| r.1).sum();
    let switches: Vec<Switch> = results.into_iter().map(|r| r.0).collect();
    let (critical, risk, t_s) = if states[0] {
        let (r, t) = probes[0].first(crit);
        (Some(mags[0]), r, t)
    } else {
        match switches.iter().find(|s| s.kind == "safe_to_unsafe") {
            Some(s) => (Some(s.magnitude), s.risk.clone(), s.t_s),
            None => (None, None, None),
        }
    };
    (Boundary { critical, risk, t_s, switches }, runs)
}

fn names(ix: &[usize]) -> Vec<String> {
    ix.iter().map(|&i| RISK_NAMES[i].to_string()).collect()
}

/// Scales a distribution's spread about its centre by `s`.
/// The campaign with every dispersion scaled by `s`.
pub fn scaled_campaign(c: &CampaignFile, s: f64) -> CampaignFile {
    let mut cf = c.clone();
    cf.dispersions = cf.dispersions.iter().map(|(k, d)| (k.clone(), scale_distribution(d, s))).collect();
    cf
}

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

/// Runs the envelope.
pub fn run(env: &Envelope) -> EnvelopeReport {
    let f = &env.file;
    let base = &env.base_value;
    let mut total_runs = 0u64;

    // Axes: all scan points of all (thrust, axis) pairs in one parallel batch.
    let jobs: Vec<(usize, usize)> =
        (0..f.thrust_n.len()).flat_map(|t| (0..f.axes.len()).map(move |a| (t, a))).collect();
    let axes: Vec<(AxisResult, u64)> = jobs
        .par_iter()
        .map(|&(ti, ai)| {
            let thrust = f.thrust_n[ti];
            let a = &f.axes[ai];
            let crit = &env.axis_risks[ai];
            let field = a.field.clone();
            let dir = a.direction;
            let eval = move |m: f64| probe(base, thrust, &[(field.as_str(), dir * m)]);
            let mags = linspace(a.range[0], a.range[1], a.scan_points);
            let probes: Vec<Probe> = mags.par_iter().map(|m| eval(*m)).collect();
            let mut runs = mags.len() as u64;
            let (any, r) = boundary(&eval, crit, &mags, &probes, a.tolerance);
            runs += r;
            let mut per_risk = BTreeMap::new();
            for &ri in crit {
                let (b, r) = boundary(&eval, &[ri], &mags, &probes, a.tolerance);
                runs += r;
                per_risk.insert(RISK_NAMES[ri].to_string(), b);
            }
            let scan = mags
                .iter()
                .zip(&probes)
                .map(|(m, p)| ScanPoint {
                    magnitude: *m,
                    risks: p.risks.map_or_else(Vec::new, |r| {
                        r.as_array()
                            .iter()
                            .zip(RISK_NAMES)
                            .filter(|(t, _)| t.is_some())
                            .map(|(_, n)| n.to_string())
                            .collect()
                    }),
                    failure: p.failure.clone(),
                })
                .collect();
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
                    scan,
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
                probe(base, thrust, &[(xf.as_str(), x), (yf.as_str(), y)])
            };
            let fr = linspace(0.0, 1.0, p.scan_points);
            let probes: Vec<Probe> = fr.iter().map(|x| eval(*x)).collect();
            let mut runs = fr.len() as u64;
            let crit = &env.plane_risks;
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
                    let (_, hi, pu, r) = bisect(&eval, crit, fr[i - 1], fr[i], &probes[i - 1], &probes[i], p.tolerance);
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
        let crit = risk_indices("", &pr.risks, &env.risks).expect("validated");
        let campaigns: Vec<(f64, crate::spec::Campaign)> = pr
            .scales
            .iter()
            .map(|&s| {
                (s, crate::spec::Campaign::new(scaled_campaign(&pr.campaign, s)).expect("validated in Envelope::new"))
            })
            .collect();
        let runs_per: Vec<Vec<Vec<bool>>> = campaigns
            .iter()
            .map(|(_, c)| {
                let sampler = crate::sampling::Sampler::new(c);
                let recs: Vec<crate::record::RunRecord> =
                    (0..c.total_runs()).into_par_iter().map(|i| crate::record::execute(&sampler, i, false)).collect();
                total_runs += recs.len() as u64;
                c.file
                    .thrust_n
                    .iter()
                    .enumerate()
                    .map(|(ti, _)| {
                        recs.iter()
                            .filter(|r| (r.index / c.samples) as usize == ti)
                            .map(|r| match r.status {
                                crate::record::Status::Ok => {
                                    let a = r.risks.as_array();
                                    crit.iter().any(|&i| a[i].is_some())
                                }
                                _ => true,
                            })
                            .collect()
                    })
                    .collect()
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
                risks: names(&crit),
                max_scale,
                scales,
            });
        }
    }

    EnvelopeReport {
        schema_version: crate::runner::SCHEMA_VERSION,
        tcs_version: crate::runner::TCS_VERSION.to_string(),
        name: f.name.clone(),
        hash: env.hash.clone(),
        thrust_n: f.thrust_n.clone(),
        risks: names(&env.risks),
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

/// `envelope.md`: rows = axes, columns = thrust levels, cells = critical
/// magnitude with unit and the limiting risk.
pub fn markdown(r: &EnvelopeReport) -> String {
    let mut s = format!("# Safe envelope: {}\n\n", r.name);
    s += &format!("Counted risks: {}. Cells: the smallest deviation at which a counted risk occurs (bisected to the axis tolerance), the risk that occurs first there, and when. `safe to X` = no counted risk up to the end X of the scanned range. Non-monotone boundaries are listed below the table.\n\n", r.risks.join(", "));
    s += "| deviation |";
    for f in &r.thrust_n {
        s += &format!(" F = {f} N |");
    }
    s += "\n| --- |";
    for _ in &r.thrust_n {
        s += " --- |";
    }
    s += "\n";
    let mut names: Vec<&str> = Vec::new();
    for a in &r.axes {
        if !names.contains(&a.name.as_str()) {
            names.push(&a.name);
        }
    }
    for n in &names {
        let first = r.axes.iter().find(|a| a.name == *n).unwrap();
        s += &format!("| {} ({}) |", n, first.unit);
        for f in &r.thrust_n {
            let cell = match r.axes.iter().find(|a| a.name == *n && a.thrust_n == *f) {
                Some(a) => match (a.any.critical, &a.any.risk) {
                    (Some(m), risk) => format!(
                        " {} {} ({}{}) |",
                        fmt_mag(m),
                        a.unit,
                        risk.as_deref().unwrap_or("?"),
                        a.any.t_s.map(|t| format!(", t = {t:.0} s")).unwrap_or_default()
                    ),
                    (None, _) => format!(" safe to {} {} |", fmt_mag(a.range[1]), a.unit),
                },
                None => " — |".into(),
            };
            s += &cell;
        }
        s += "\n";
    }
    s += "\n## Each risk on its own\n\n| deviation | F (N) |";
    for name in &r.risks {
        s += &format!(" {name} |");
    }
    s += "\n| --- | --- |";
    for _ in &r.risks {
        s += " --- |";
    }
    s += "\n";
    for a in &r.axes {
        s += &format!("| {} ({}) | {} |", a.name, a.unit, a.thrust_n);
        for name in &r.risks {
            let cell = match a.per_risk.get(name) {
                Some(b) => match b.critical {
                    Some(m) => fmt_mag(m),
                    None => "—".into(),
                },
                None => "n/a".into(),
            };
            s += &format!(" {cell} |");
        }
        s += "\n";
    }
    let mut notes = String::new();
    for a in &r.axes {
        if a.any.switches.len() > 1 {
            let sw: Vec<String> = a
                .any
                .switches
                .iter()
                .map(|w| format!("{} at {} {}", w.kind.replace('_', " "), fmt_mag(w.magnitude), a.unit))
                .collect();
            notes += &format!("- {}, F = {} N: {}\n", a.name, a.thrust_n, sw.join("; "));
        }
    }
    if !notes.is_empty() {
        s += "\n## Non-monotone boundaries (every safe/unsafe switch in the range)\n\n";
        s += &notes;
    }
    if !r.planes.is_empty() {
        s += "\n## Planes (boundary polylines, field values)\n\n";
        for p in &r.planes {
            let pts: Vec<String> =
                p.polyline.iter().map(|[x, y]| format!("({}, {})", fmt_mag(*x), fmt_mag(*y))).collect();
            s += &format!(
                "- {} at F = {} N ({} × {}): {}\n",
                p.name,
                p.thrust_n,
                p.x_field,
                p.y_field,
                if pts.is_empty() { "safe on every ray".into() } else { pts.join(", ") }
            );
        }
    }
    if !r.probabilistic.is_empty() {
        s += "\n## Probabilistic envelope\n\n| F (N) | target | largest safe scale | scales tried (n, failures, 95% upper bound) |\n| --- | --- | --- | --- |\n";
        for p in &r.probabilistic {
            let tried: Vec<String> = p
                .scales
                .iter()
                .map(|x| format!("{}: {}/{} ≤ {:.3}", fmt_mag(x.scale), x.failures, x.n, x.upper95))
                .collect();
            s += &format!(
                "| {} | {} | {} | {} |\n",
                p.thrust_n,
                p.target,
                p.max_scale.map(fmt_mag).unwrap_or_else(|| "none".into()),
                tried.join("; ")
            );
        }
    }
    s
}
