//! The campaign file (serde types, unknown fields rejected) and its
//! validated form [`Campaign`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use tcs_core::{RiskSet, Scenario};

use crate::design::paths;
use crate::design::qmc::SOBOL_MAX_DIMS;
use tcs_io::limits::{
    MAX_BINS, MAX_CELLS, MAX_GRID_POINTS, MAX_GRID_VALUES, MAX_OVERRIDES, MAX_RUNS, MAX_THRUST_LEVELS, MAX_VARIANTS,
};

/// A distribution of one dispersed field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Distribution {
    /// `{"uniform": [lo, hi]}`
    Uniform([f64; 2]),
    /// `{"normal": {"mean": m, "std": s, "truncate": [lo, hi]}}`
    Normal(NormalSpec),
    /// `{"log_uniform": [lo, hi]}`, 0 < lo < hi
    LogUniform([f64; 2]),
    /// `{"grid": [v1, v2, ...]}`: the axis of a full factorial (sampler
    /// `grid`), or a uniform choice among the values (other samplers).
    Grid(Vec<f64>),
    /// `{"fixed": v}`
    Fixed(f64),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalSpec {
    pub mean: f64,
    pub std: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truncate: Option<[f64; 2]>,
}

/// How the unit-cube points behind the draws are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Independent draws from a per-run ChaCha8 stream.
    #[default]
    Random,
    /// Latin hypercube: per dimension a keyed permutation of the strata.
    LatinHypercube,
    /// Sobol' points (Joe–Kuo direction numbers) with a random digital shift.
    Sobol,
    /// Full factorial of the `grid` axes.
    Grid,
}

/// One axis of the risk map: a dispersed field with bin edges or a bin count
/// (equal bins over the distribution's range).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    pub field: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bins: Option<usize>,
}

/// One design of a paired comparison: overrides of the base scenario, run
/// on exactly the same draws as every other variant (common random numbers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    /// One path component of letters, digits, `.`, `_` and `-` ([`check_name`]).
    pub name: String,
    /// Free text (not part of the campaign hash).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Dotted path into the scenario (`params.tether_damping_n_s_m`,
    /// `control.attitude`) → any JSON value, set on the base scenario
    /// (thresholds merged) before the draws; missing objects on the way are
    /// created. Applied in path order.
    #[serde(default)]
    pub overrides: BTreeMap<String, Value>,
}

/// The campaign file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    pub seed: u64,
    /// Runs per thrust level (derived for the `grid` sampler).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<u64>,
    /// Thrust levels (N).
    pub thrust_n: Vec<f64>,
    /// The scenario every run starts from (same schema as `tcs simulate`).
    #[serde(default)]
    pub base: Scenario,
    #[serde(default)]
    pub dispersions: BTreeMap<String, Distribution>,
    #[serde(default)]
    pub sampler: SamplerKind,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub risk_map: Vec<AxisSpec>,
    /// Overrides of the base scenario's risk thresholds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thresholds: Option<serde_json::Map<String, Value>>,
    /// Stop each run at its first counted risk (faster; later risks stay
    /// unknown).
    #[serde(default)]
    pub stop_at_first_risk: bool,
    /// The risks that "any risk" counts (default: the mission-ending and
    /// hazardous ones). Every risk keeps its own probability whatever this
    /// says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risks: Option<Vec<String>>,
    /// Designs compared on the same draws (absent: the base alone). The
    /// first is the reference of the comparison.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variants: Option<Vec<VariantSpec>>,
    /// Correlated dispersions: a Gaussian copula over named dispersed
    /// fields (absent: every dispersion independent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlation: Option<super::correlation::CorrelationSpec>,
}

/// A field and value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SpecError {
    pub field: String,
    pub message: String,
}

impl tcs_core::Classified for SpecError {
    fn kind(&self) -> tcs_core::ErrorKind {
        tcs_core::ErrorKind::BadInput
    }
}

fn err(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError { field: field.into(), message: message.into() }
}

/// A dispersed field.
#[derive(Debug, Clone, PartialEq)]
pub struct Dim {
    pub path: String,
    pub dist: Distribution,
}

/// A risk-map axis with its edges resolved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Axis {
    pub field: String,
    pub edges: Vec<f64>,
}

/// A validated variant: its name and its base scenario (overrides applied,
/// serialised for path setting).
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    pub name: String,
    pub base_value: Value,
}

/// A validated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub file: CampaignFile,
    /// SHA-256 (hex) of the campaign's canonical content, `description` left out.
    pub hash: String,
    /// SHA-256 (hex) of what the draws depend on besides the seed: sampler,
    /// samples and dispersions. Variants of the base scenario or thresholds
    /// keep the same draws (common random numbers across physics variants).
    pub draw_key: String,
    /// The base scenario, thresholds merged, serialised for path setting.
    pub base_value: Value,
    /// Non-fixed dispersions in path order: the sampler's dimensions.
    pub dims: Vec<Dim>,
    pub fixed: Vec<(String, f64)>,
    pub samples: u64,
    pub axes: Vec<Axis>,
    /// The risks that "any risk" counts.
    pub counted: RiskSet,
    /// The variants in file order (empty: no `variants`, the base alone).
    pub variants: Vec<Variant>,
    /// The `correlation` block, checked and factorised.
    pub correlation: Option<super::correlation::Correlation>,
}

impl Campaign {
    pub fn total_runs(&self) -> u64 {
        // Checked against MAX_RUNS in `new`: cannot overflow.
        self.variant_count() * self.runs_per_variant()
    }

    /// Runs of one variant: thrust levels × samples (all runs without variants).
    pub fn runs_per_variant(&self) -> u64 {
        self.samples * self.file.thrust_n.len() as u64
    }

    /// Variants in the run layout: 1 without `variants`.
    pub fn variant_count(&self) -> u64 {
        self.variants.len().max(1) as u64
    }

    /// Run index → (variant, thrust level, sample). Run `i` is variant
    /// `i / (levels × samples)`, then thrust level and sample as without
    /// variants: the sample index (and so the draws) of a run does not
    /// depend on its variant.
    pub fn layout(&self, index: u64) -> (usize, usize, u64) {
        let per = self.runs_per_variant();
        let rest = index % per;
        ((index / per) as usize, (rest / self.samples) as usize, rest % self.samples)
    }

    /// The run index of (variant, thrust level, sample).
    pub fn index_of(&self, variant: usize, thrust_index: usize, sample: u64) -> u64 {
        variant as u64 * self.runs_per_variant() + thrust_index as u64 * self.samples + sample
    }

    /// The name of variant `v` (None without variants).
    pub fn variant_name(&self, v: usize) -> Option<&str> {
        self.variants.get(v).map(|x| x.name.as_str())
    }

    /// The serialised base scenario of variant `v` (the campaign's base
    /// without variants).
    pub fn variant_base(&self, v: usize) -> &Value {
        self.variants.get(v).map_or(&self.base_value, |x| &x.base_value)
    }

    /// The base scenario of variant `v` (thresholds merged, overrides
    /// applied): what a run of it starts from before its draws.
    pub fn variant_scenario(&self, v: usize) -> Option<Scenario> {
        serde_json::from_value(self.variant_base(v).clone()).ok()
    }

    /// This campaign with every run's tolerance (`rtol` and `atol`) at
    /// `rtol`, every variant included (`tcs bench --verdicts --rtol`): the
    /// file's base tolerance set, then validated again. Refused, naming the
    /// field, where a dispersion or a variant sets the tolerance itself.
    ///
    /// # Errors
    /// A [`SpecError`] naming the dispersion or override, or what the
    /// validation says of the new tolerance.
    pub fn at_tolerance(&self, rtol: f64) -> Result<Campaign, SpecError> {
        let own = |p: &str| p == "tolerance" || p.starts_with("tolerance.");
        if let Some(p) = self.file.dispersions.keys().find(|p| own(p)) {
            return Err(err(format!("dispersions.{p}"), "the tolerance is dispersed, which --rtol would set"));
        }
        for (i, v) in self.file.variants.iter().flatten().enumerate() {
            if let Some(p) = v.overrides.keys().find(|p| own(p)) {
                return Err(err(format!("variants[{i}].overrides.{p}"), "sets the tolerance, which --rtol would set"));
            }
        }
        let mut file = self.file.clone();
        file.base.tolerance.rtol = rtol;
        file.base.tolerance.atol = rtol;
        Campaign::new(file)
    }

    /// Validates a parsed file.
    #[expect(
        clippy::too_many_lines,
        reason = "every field's check in the file's order, each naming its field; a list, not a flow"
    )]
    pub fn new(file: CampaignFile) -> Result<Self, SpecError> {
        check_name("name", &file.name)?;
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
        }
        let counted = counted_risks("risks", file.risks.as_deref())?;
        // The default scenario's numbers, and those the base adds (a control
        // section's); every variant must have each dispersed field (below).
        let valid = paths::valid_paths_in(&serde_json::to_value(&file.base).map_err(|e| err("base", e.to_string()))?);
        let mut dims = Vec::new();
        let mut fixed = Vec::new();
        for (path, dist) in &file.dispersions {
            let field = format!("dispersions.{path}");
            if !valid.iter().any(|p| p == path) {
                return Err(err("dispersions", paths::unknown_path_message(path, &valid)));
            }
            check_distribution(&field, dist)?;
            match dist {
                Distribution::Fixed(v) => fixed.push((path.clone(), *v)),
                d => dims.push(Dim { path: path.clone(), dist: d.clone() }),
            }
        }
        let samples = match file.sampler {
            SamplerKind::Grid => {
                let mut n: u64 = 1;
                for d in &dims {
                    match &d.dist {
                        Distribution::Grid(v) => {
                            n = n.checked_mul(v.len() as u64).filter(|n| *n <= MAX_GRID_POINTS).ok_or_else(|| {
                                err(
                                    "dispersions",
                                    format!("the grid's full factorial exceeds the limit of {MAX_GRID_POINTS} points"),
                                )
                            })?
                        }
                        _ => {
                            return Err(err(
                                format!("dispersions.{}", d.path),
                                "the `grid` sampler needs `grid` or `fixed` distributions only",
                            ))
                        }
                    }
                }
                if let Some(s) = file.samples {
                    if s != n {
                        return Err(err("samples", format!("{s} does not match the grid's {n} points (leave it out)")));
                    }
                }
                n
            }
            _ => match file.samples {
                Some(0) | None => {
                    return Err(err("samples", format!("must be > 0, got {:?}", file.samples.unwrap_or(0))))
                }
                Some(s) => s,
            },
        };
        let variant_count = file.variants.as_ref().map_or(1, |v| v.len().max(1)) as u64;
        match samples.checked_mul(file.thrust_n.len() as u64).and_then(|n| n.checked_mul(variant_count)) {
            Some(n) if n <= MAX_RUNS => {}
            _ => {
                return Err(err(
                    "samples",
                    format!(
                        "{samples} samples × {} thrust levels{} exceeds the limit of {MAX_RUNS} runs",
                        file.thrust_n.len(),
                        if file.variants.is_some() { format!(" × {variant_count} variants") } else { String::new() }
                    ),
                ))
            }
        }
        let correlation = match &file.correlation {
            Some(spec) => Some(super::correlation::Correlation::new(spec, &dims, file.sampler)?),
            None => None,
        };
        if file.sampler == SamplerKind::Sobol && dims.len() > SOBOL_MAX_DIMS {
            return Err(err(
                "sampler",
                format!("sobol supports at most {SOBOL_MAX_DIMS} dispersed fields, got {}", dims.len()),
            ));
        }

        // Base scenario with threshold overrides; each thrust level must validate.
        let mut base_value = serde_json::to_value(&file.base).map_err(|e| err("base", e.to_string()))?;
        if let Some(over) = &file.thresholds {
            // A threshold set here and dispersed too would be replaced by
            // the draws without a word: one or the other.
            if let Some(k) = over.keys().find(|k| file.dispersions.contains_key(&format!("thresholds.{k}"))) {
                return Err(err(
                    format!("thresholds.{k}"),
                    format!("is also dispersed (dispersions.thresholds.{k}), whose draws would replace it: set it in one place"),
                ));
            }
            let th = base_value.get_mut("thresholds").and_then(Value::as_object_mut).expect("thresholds object");
            for (k, v) in over {
                th.insert(k.clone(), v.clone());
            }
        }
        let merged: Scenario = serde_path_to_error::deserialize(base_value.clone()).map_err(|e| {
            let path = e.path().to_string();
            err(
                if path.starts_with("thresholds") { path } else { format!("thresholds ({path})") },
                e.into_inner().to_string(),
            )
        })?;
        for f in &file.thrust_n {
            let s = Scenario { thrust_n: *f, ..merged.clone() };
            s.validate().map_err(|e| err(format!("base.{}", e.field), e.message))?;
        }
        base_value = serde_json::to_value(&merged).map_err(|e| err("base", e.to_string()))?;
        let variants = match &file.variants {
            None => Vec::new(),
            Some(v) => check_variants(v, &base_value, &file.thrust_n, &file.dispersions)?,
        };
        // A dispersed field beyond the default scenario's (a control
        // section's number) must be there in every variant's scenario.
        let defaults = paths::valid_paths();
        for path in file.dispersions.keys().filter(|p| !defaults.contains(p)) {
            for (name, value) in variants.iter().map(|v| (v.name.as_str(), &v.base_value)) {
                if paths::get(value, path).is_none() {
                    return Err(err(
                        format!("dispersions.{path}"),
                        format!("variant `{name}` has no such number (its `control` section lacks it)"),
                    ));
                }
            }
        }

        if file.risk_map.len() > 2 {
            return Err(err("risk_map", format!("at most two axes, got {}", file.risk_map.len())));
        }
        let mut axes = Vec::new();
        for (i, a) in file.risk_map.iter().enumerate() {
            let field = format!("risk_map[{i}]");
            let dim = dims.iter().find(|d| d.path == a.field).ok_or_else(|| {
                err(format!("{field}.field"), format!("`{}` is not a dispersed (non-fixed) field", a.field))
            })?;
            let edges = match (&a.edges, a.bins) {
                (Some(e), None) => {
                    if e.len() > MAX_BINS + 1 {
                        return Err(err(
                            format!("{field}.edges"),
                            format!("at most {} edges, got {}", MAX_BINS + 1, e.len()),
                        ));
                    }
                    if e.len() < 2 || e.windows(2).any(|w| w[0] >= w[1]) || e.iter().any(|x| !x.is_finite()) {
                        return Err(err(
                            format!("{field}.edges"),
                            "need at least two finite, strictly increasing edges",
                        ));
                    }
                    e.clone()
                }
                (None, Some(n)) if n > MAX_BINS => {
                    return Err(err(format!("{field}.bins"), format!("at most {MAX_BINS} bins, got {n}")))
                }
                (None, Some(n)) if n > 0 => {
                    let e = equal_bins(&dim.dist, n);
                    if e.iter().any(|x| !x.is_finite()) || e.windows(2).any(|w| w[0] >= w[1]) {
                        return Err(err(
                            format!("{field}.bins"),
                            format!("{n} equal bins over the range of `{}` are not finite, strictly increasing edges; give `edges`", a.field),
                        ));
                    }
                    e
                }
                (None, Some(_)) => return Err(err(format!("{field}.bins"), "must be > 0")),
                _ => return Err(err(field, "give exactly one of `edges` and `bins`")),
            };
            axes.push(Axis { field: a.field.clone(), edges });
        }
        let cells = axes.iter().map(|a| a.edges.len() as u64 - 1).product::<u64>();
        // The map holds its cells once per thrust level and variant (in
        // memory and in risk_map.json, ~1.4 kB a cell): bounded in all.
        let maps = file.thrust_n.len() as u64 * file.variants.as_ref().map_or(1, |v| v.len().max(1) as u64);
        if cells.saturating_mul(maps) > MAX_CELLS {
            return Err(err(
                "risk_map",
                format!(
                    "{cells} cells × {maps} thrust levels and variants = {} exceed the limit of {MAX_CELLS} cells in all",
                    cells.saturating_mul(maps)
                ),
            ));
        }

        let mut canonical = file.clone();
        canonical.description = None;
        for v in canonical.variants.iter_mut().flatten() {
            v.description = None;
        }
        let text = serde_json::to_string(&canonical).map_err(|e| err("", e.to_string()))?;
        let hash = hex(&Sha256::digest(text.as_bytes()));
        let mut draws = serde_json::json!({
            "sampler": file.sampler,
            "samples": samples,
            "dispersions": file.dispersions,
        });
        // (Only when present: the draws of a file without one, and so its
        // runs' values, are what they were before the block existed.)
        if let Some(c) = &file.correlation {
            draws["correlation"] = serde_json::to_value(c).map_err(|e| err("correlation", e.to_string()))?;
        }
        let draw_key = hex(&Sha256::digest(draws.to_string().as_bytes()));
        Ok(Self { file, hash, draw_key, base_value, dims, fixed, samples, axes, counted, variants, correlation })
    }
}

/// Validates the `variants` of a file against the merged base scenario: the
/// names (1..=[`MAX_VARIANTS`], unique, [`check_name`]), each override on its
/// own (a path into the scenario, a value its field takes: errors name
/// `variants[i].overrides.PATH`), then each variant's scenario at every
/// thrust level ([`Scenario::validate`]).
fn check_variants(
    specs: &[VariantSpec],
    base: &Value,
    thrust_n: &[f64],
    dispersions: &BTreeMap<String, Distribution>,
) -> Result<Vec<Variant>, SpecError> {
    if specs.is_empty() || specs.len() > MAX_VARIANTS {
        return Err(err("variants", format!("needs 1 to {MAX_VARIANTS} variants, got {}", specs.len())));
    }
    let mut out: Vec<Variant> = Vec::new();
    for (i, v) in specs.iter().enumerate() {
        check_name(&format!("variants[{i}].name"), &v.name)?;
        if let Some(j) = out.iter().position(|o| o.name == v.name) {
            return Err(err(format!("variants[{i}].name"), format!("`{}` is also the name of variants[{j}]", v.name)));
        }
        if v.overrides.len() > MAX_OVERRIDES {
            return Err(err(
                format!("variants[{i}].overrides"),
                format!("at most {MAX_OVERRIDES} overrides, got {}", v.overrides.len()),
            ));
        }
        let mut value = base.clone();
        for (path, x) in &v.overrides {
            let field = format!("variants[{i}].overrides.{path}");
            if path == "thrust_n" {
                return Err(err(field, "the thrust is the campaign's `thrust_n` list, not a variant's override"));
            }
            if dispersions.contains_key(path) {
                return Err(err(field, "is dispersed: the draws would overwrite the override"));
            }
            // An override of a whole section or vector that holds a
            // dispersed path would be half replaced by the draws.
            let covers = |d: &str| d.strip_prefix(path.as_str()).is_some_and(|rest| rest.starts_with('.'));
            // (A null removes the section: the dispersion then has no field
            // in that variant, which the check of every variant's paths names.)
            if let Some(d) = dispersions.keys().find(|d| !x.is_null() && covers(d)) {
                return Err(err(
                    field,
                    format!("holds the dispersed `{d}`: the draws would overwrite part of the override; override the other fields one by one"),
                ));
            }
            // Each override alone on the base, so that an error names it.
            let mut alone = base.clone();
            paths::set_value(&mut alone, path, x.clone()).map_err(|m| err(&field, m.to_string()))?;
            // (Every scenario struct denies unknown fields: an unknown path
            // fails here. A read-back check would refuse a default value
            // that the scenario does not write, `after_rupture: "end"`.)
            let _: Scenario = serde_path_to_error::deserialize(alone).map_err(|e| {
                let at = e.path().to_string();
                err(&field, format!("{} (at `{at}`)", e.into_inner()))
            })?;
            paths::set_value(&mut value, path, x.clone()).map_err(|m| err(&field, m.to_string()))?;
        }
        let field = format!("variants[{i}].overrides");
        let merged: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
            let at = e.path().to_string();
            err(&field, format!("{} (at `{at}`)", e.into_inner()))
        })?;
        for f in thrust_n {
            let s = Scenario { thrust_n: *f, ..merged.clone() };
            s.validate().map_err(|e| err(format!("variants[{i}] ({})", e.field), e.message))?;
        }
        let base_value = serde_json::to_value(&merged).map_err(|e| err(&field, e.to_string()))?;
        out.push(Variant { name: v.name.clone(), base_value });
    }
    Ok(out)
}

/// The counted set of a file's `risks` field (default: mission-ending and
/// hazardous).
pub fn counted_risks(field: &str, names: Option<&[String]>) -> Result<RiskSet, SpecError> {
    match names {
        None => Ok(RiskSet::default_counted()),
        Some(v) => RiskSet::from_names(v).map_err(|m| err(field, m.to_string())),
    }
}

/// A name that becomes a folder (`reports/<name>`) and a job name: one path
/// component of letters, digits, `.`, `_` and `-`, not `.` or `..`.
pub fn check_name(field: &str, name: &str) -> Result<(), SpecError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && name != "."
        && name != ".."
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(err(
            field,
            format!(
                "`{}` must be one path component of letters, digits, `.`, `_` and `-` (at most 128, not `.` or `..`)",
                name.escape_debug()
            ),
        ))
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Equal bins over a distribution's range (normal: mean ± 3σ, or its truncation).
fn equal_bins(d: &Distribution, n: usize) -> Vec<f64> {
    let (lo, hi) = match d {
        Distribution::Uniform([a, b]) | Distribution::LogUniform([a, b]) => (*a, *b),
        Distribution::Normal(NormalSpec { truncate: Some([a, b]), .. }) => (*a, *b),
        Distribution::Normal(NormalSpec { mean, std, .. }) => (mean - 3.0 * std, mean + 3.0 * std),
        Distribution::Grid(v) => {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if n == v.len() && v.len() > 1 {
                // One bin per grid value: edges half-way between sorted values.
                let mut s = v.clone();
                s.sort_by(f64::total_cmp);
                let mut e = vec![s[0] - 0.5 * (s[1] - s[0])];
                for w in s.windows(2) {
                    e.push(0.5 * (w[0] + w[1]));
                }
                e.push(s[s.len() - 1] + 0.5 * (s[s.len() - 1] - s[s.len() - 2]));
                return e;
            }
            if hi > lo {
                (lo, hi)
            } else {
                (lo - 0.5, lo + 0.5)
            }
        }
        Distribution::Fixed(v) => (v - 0.5, v + 0.5),
    };
    (0..=n).map(|i| lo + (hi - lo) * i as f64 / n as f64).collect()
}

/// How many standard deviations from the mean a draw or a bin edge can
/// reach, with margin (the smallest unit draw gives about 8.3σ).
const NORMAL_REACH: f64 = 10.0;

fn check_distribution(field: &str, d: &Distribution) -> Result<(), SpecError> {
    let fin = |x: f64, what: &str| {
        if x.is_finite() {
            Ok(())
        } else {
            Err(err(format!("{field}.{what}"), format!("must be finite, got {}", tcs_core::Num(x))))
        }
    };
    match d {
        Distribution::Uniform([lo, hi]) => {
            fin(*lo, "uniform")?;
            fin(*hi, "uniform")?;
            if lo >= hi {
                return Err(err(format!("{field}.uniform"), format!("needs lo < hi, got [{lo}, {hi}]")));
            }
            // Draws are lo + u·(hi − lo): the width must be finite too.
            if !(hi - lo).is_finite() {
                return Err(err(
                    format!("{field}.uniform"),
                    format!("the width hi − lo of [{lo:?}, {hi:?}] is not finite"),
                ));
            }
        }
        Distribution::LogUniform([lo, hi]) => {
            if !(lo.is_finite() && hi.is_finite() && *lo > 0.0 && lo < hi) {
                return Err(err(format!("{field}.log_uniform"), format!("needs 0 < lo < hi, got [{lo}, {hi}]")));
            }
        }
        Distribution::Normal(n) => {
            fin(n.mean, "normal.mean")?;
            if !(n.std.is_finite() && n.std > 0.0) {
                return Err(err(format!("{field}.normal.std"), format!("must be > 0, got {}", tcs_core::Num(n.std))));
            }
            // Draws reach about ±8.3σ (the quantile of the smallest unit
            // draw) and bins ±3σ: all must be finite numbers.
            let far = n.std * NORMAL_REACH;
            if n.truncate.is_none() && !(far.is_finite() && (n.mean - far).is_finite() && (n.mean + far).is_finite()) {
                return Err(err(
                    format!("{field}.normal.std"),
                    format!(
                        "mean ± {NORMAL_REACH}·std must be finite numbers, got mean {:?} and std {:?}",
                        n.mean, n.std
                    ),
                ));
            }
            if let Some([lo, hi]) = n.truncate {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(err(format!("{field}.normal.truncate"), format!("needs lo < hi, got [{lo}, {hi}]")));
                }
                let mass = crate::design::normal::standard_mass((lo - n.mean) / n.std, (hi - n.mean) / n.std);
                if mass.is_nan() || mass <= 0.0 {
                    return Err(err(
                        format!("{field}.normal.truncate"),
                        format!(
                            "[{lo}, {hi}] lies so far in the tail of mean {} and std {} that it holds no probability in double precision",
                            n.mean, n.std
                        ),
                    ));
                }
            }
        }
        Distribution::Grid(v) => {
            if v.is_empty() {
                return Err(err(format!("{field}.grid"), "needs at least one value"));
            }
            if v.len() > MAX_GRID_VALUES {
                return Err(err(format!("{field}.grid"), format!("at most {MAX_GRID_VALUES} values, got {}", v.len())));
            }
            for (i, x) in v.iter().enumerate() {
                fin(*x, &format!("grid[{i}]"))?;
            }
        }
        Distribution::Fixed(x) => fin(*x, "fixed")?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(extra: &str) -> Campaign {
        let text = format!(
            r#"{{"name": "t", "seed": 1, "samples": 2, "thrust_n": [1],
                "dispersions": {{"deviation.rel_velocity_m_s.y": {{"uniform": [0, 1]}}}}{extra}}}"#
        );
        Campaign::new(serde_json::from_str(&text).unwrap()).unwrap()
    }

    /// `--rtol` reaches every variant's runs (it had set the base alone,
    /// which the variants' bases were already made from), and a campaign
    /// that sets the tolerance itself is refused naming where.
    #[test]
    fn at_tolerance_sets_every_variant_and_refuses_its_own_tolerance() {
        let c = campaign(r#", "variants": [{"name": "a"}, {"name": "b", "overrides": {"params.node_mass_kg": 2}}]"#);
        let t = c.at_tolerance(3e-7).unwrap();
        for v in 0..2 {
            let s = t.variant_scenario(v).unwrap();
            assert_eq!((s.tolerance.rtol, s.tolerance.atol), (3e-7, 3e-7), "variant {v}");
        }
        assert_eq!(t.variant_scenario(1).unwrap().params.node_mass_kg, 2.0);
        let e = campaign(r#", "variants": [{"name": "a"}, {"name": "b", "overrides": {"tolerance.rtol": 1e-6}}]"#)
            .at_tolerance(3e-7)
            .unwrap_err();
        assert_eq!(e.field, "variants[1].overrides.tolerance.rtol");
        let mut f = campaign("").file;
        f.dispersions.insert("tolerance.atol".into(), serde_json::from_str(r#"{"uniform": [1e-9, 1e-8]}"#).unwrap());
        // (A dispersed tolerance is refused before: the check above it is
        // for a campaign built another way.)
        assert!(Campaign::new(f).is_err());
    }
}
