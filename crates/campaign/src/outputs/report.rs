//! `risk_map.json` and `summary.json`, built from the run records.
//!
//! Probabilities are over the runs that completed (`n`); numerical failures
//! and invalid samples are counted apart, never silently dropped. Each
//! probability comes with a 95% Wilson score interval.
//!
//! A campaign with `variants` reports each variant's thrust levels
//! (`variants[k].thrust_levels`; the top-level `thrust_levels` are the
//! reference's, the first variant) and a paired `comparison` of every other
//! variant against the reference on the same samples: the 2×2 table of the
//! pairs whose two runs completed, the difference of the proportions with
//! Newcombe's hybrid score interval, and McNemar's exact test. Without
//! variants neither block is written (the file is as before).

use serde::{Deserialize, Serialize};
use tcs_core::{PerRisk, Risk, RiskSet, Risks};

use crate::design::spec::{Axis, Campaign, SamplerKind};
use crate::error::RunnerError;
use crate::outputs::stats::{mcnemar_exact_p, newcombe_paired_difference, quantile_sorted, wilson, Z95};
use crate::run::record::{Margin, RunRecord, Status};
use crate::run::runner::{SCHEMA_VERSION, TCS_VERSION};

/// Count, probability and 95% Wilson interval of one risk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RiskStat {
    pub count: u64,
    pub probability: Option<f64>,
    pub wilson95: Option<[f64; 2]>,
}

impl RiskStat {
    fn new(count: u64, n: u64) -> Self {
        Self { count, probability: (n > 0).then(|| count as f64 / n as f64), wilson95: wilson(count, n, Z95) }
    }
}

/// Every risk, and `any` (a run with at least one counted risk).
pub type RiskStats = PerRisk<RiskStat>;

/// Counts of each risk in [`Risk::ALL`] order, then `any`.
type Counts = [u64; Risk::COUNT + 1];

/// The statistics of `counts` out of `n` runs.
fn risk_stats(counts: &Counts, n: u64) -> RiskStats {
    PerRisk::from_fn(|r| RiskStat::new(counts[r.index()], n), RiskStat::new(counts[Risk::COUNT], n))
}

/// The flags of one run: each risk, then any counted one.
fn flags(risks: &Risks, counted: RiskSet) -> Counts {
    let mut f = [0u64; Risk::COUNT + 1];
    for (r, t) in risks.iter() {
        f[r.index()] = t.is_some() as u64;
    }
    f[Risk::COUNT] = risks.any_in(counted) as u64;
    f
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignInfo {
    pub name: String,
    pub hash: String,
    pub seed: u64,
    pub sampler: SamplerKind,
    pub samples_per_thrust: u64,
    pub total_runs: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Bin index along each axis.
    pub index: Vec<usize>,
    /// [lo, hi) of the bin along each axis (the last bin includes hi).
    pub bounds: Vec<[f64; 2]>,
    pub n: u64,
    pub risks: RiskStats,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThrustLevel {
    pub thrust_n: f64,
    /// Records present for this level (all statuses).
    pub runs: u64,
    /// Completed runs: the denominator of every probability.
    pub n: u64,
    pub numerical_failures: u64,
    pub invalid_samples: u64,
    pub risks: RiskStats,
    /// Completed runs whose values fall outside the risk map's edges.
    pub outside_map: u64,
    pub cells: Vec<Cell>,
}

/// `risk_map.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiskMap {
    pub schema_version: u32,
    pub tcs_version: String,
    pub campaign: CampaignInfo,
    pub risk_names: Vec<String>,
    /// Each risk's class: `mission_ending`, `hazardous` or `operational`.
    pub risk_classes: std::collections::BTreeMap<String, String>,
    /// The risks `any` counts.
    pub counted_risks: Vec<String>,
    pub axes: Vec<AxisOut>,
    /// The reference variant's levels when the campaign has variants.
    pub thrust_levels: Vec<ThrustLevel>,
    /// Each variant's levels, in file order (absent without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variants: Option<Vec<VariantLevels>>,
    /// Every variant but the first against the first, pair by pair
    /// (absent without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comparison: Option<Comparison>,
}

/// One variant's risk probabilities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantLevels {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// As in the campaign file (path → value).
    pub overrides: std::collections::BTreeMap<String, serde_json::Value>,
    pub thrust_levels: Vec<ThrustLevel>,
}

/// The paired comparison of the variants against the reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The reference variant (the first).
    pub reference: String,
    /// `mcnemar_exact`: two-sided exact binomial test on the discordant pairs.
    pub test: String,
    /// `newcombe_hybrid_score_95`: Newcombe's (1998) method 10 at 95%.
    pub interval: String,
    /// Every variant but the reference, in file order.
    pub variants: Vec<VariantComparison>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantComparison {
    pub variant: String,
    pub thrust_levels: Vec<PairedLevel>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedLevel {
    pub thrust_n: f64,
    /// Every risk (report order; operational ones too: a mitigation is
    /// judged on slack as well), then `any` (the counted set).
    pub risks: Vec<PairedRisk>,
}

/// One risk of one variant against the reference at one thrust level, over
/// the samples whose two runs completed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedRisk {
    pub risk: String,
    /// Samples whose reference and variant runs both completed.
    pub n_pairs: u64,
    /// The risk in both runs of a pair.
    pub both: u64,
    /// In the reference's run only (b).
    pub reference_only: u64,
    /// In the variant's run only (c).
    pub variant_only: u64,
    pub neither: u64,
    /// Over the pairs (null for no pairs).
    pub p_reference: Option<f64>,
    pub p_variant: Option<f64>,
    /// p_variant − p_reference = (c − b)/n_pairs: negative when the variant
    /// is safer.
    pub difference: Option<f64>,
    /// Newcombe's hybrid score 95% interval of `difference`.
    pub difference_ci95: Option<[f64; 2]>,
    /// McNemar's exact two-sided p-value (1 when b + c = 0).
    pub mcnemar_p: f64,
}

impl PairedRisk {
    /// From the paired counts.
    pub fn new(risk: &str, both: u64, reference_only: u64, variant_only: u64, neither: u64) -> Self {
        let n = both + reference_only + variant_only + neither;
        let p = |k: u64| (n > 0).then(|| k as f64 / n as f64);
        Self {
            risk: risk.to_string(),
            n_pairs: n,
            both,
            reference_only,
            variant_only,
            neither,
            p_reference: p(both + reference_only),
            p_variant: p(both + variant_only),
            difference: (n > 0).then(|| (variant_only as f64 - reference_only as f64) / n as f64),
            difference_ci95: newcombe_paired_difference(both, variant_only, reference_only, neither, Z95),
            mcnemar_p: mcnemar_exact_p(reference_only, variant_only),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisOut {
    pub field: String,
    pub edges: Vec<f64>,
}

/// Quantiles of one margin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarginStats {
    pub n: u64,
    pub mean: Option<f64>,
    pub min: Option<f64>,
    pub p01: Option<f64>,
    pub p05: Option<f64>,
    pub p25: Option<f64>,
    pub p50: Option<f64>,
    pub p75: Option<f64>,
    pub p95: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

impl MarginStats {
    fn new(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let q = |p| quantile_sorted(&v, p);
        Self {
            n: v.len() as u64,
            mean: (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
            min: v.first().copied(),
            p01: q(0.01),
            p05: q(0.05),
            p25: q(0.25),
            p50: q(0.5),
            p75: q(0.75),
            p95: q(0.95),
            p99: q(0.99),
            max: v.last().copied(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryLevel {
    pub thrust_n: f64,
    pub n: u64,
    /// Margin name → quantiles, names as in `runs.jsonl`.
    pub margins: std::collections::BTreeMap<String, MarginStats>,
    /// How often each risk was the first to occur.
    pub first_risk_counts: std::collections::BTreeMap<String, u64>,
    /// How often each end reason ended a run (failed runs included).
    pub end_reason_counts: std::collections::BTreeMap<String, u64>,
    /// Mean integrator work per completed run (machine-independent cost).
    pub steps_mean: Option<f64>,
    pub rhs_evaluations_mean: Option<f64>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub schema_version: u32,
    pub tcs_version: String,
    pub campaign: CampaignInfo,
    /// The reference variant's levels when the campaign has variants.
    pub thrust_levels: Vec<SummaryLevel>,
    /// Each variant's levels, in file order (absent without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variants: Option<Vec<SummaryVariant>>,
}

/// One variant's margin summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryVariant {
    pub name: String,
    pub thrust_levels: Vec<SummaryLevel>,
}

struct Acc {
    runs: u64,
    n: u64,
    failures: u64,
    invalid: u64,
    counts: Counts,
    cells: Vec<(u64, Counts)>,
    outside: u64,
    margins: Vec<Vec<f64>>,
    first: std::collections::BTreeMap<String, u64>,
    ends: std::collections::BTreeMap<String, u64>,
    steps: u64,
    rhs: u64,
}

fn bin(edges: &[f64], x: f64) -> Option<usize> {
    let last = edges.len() - 1;
    if !(x >= edges[0] && x <= edges[last]) {
        return None;
    }
    Some((edges.partition_point(|e| *e <= x).saturating_sub(1)).min(last - 1))
}

fn cell_of(axes: &[Axis], r: &RunRecord) -> Option<usize> {
    let mut idx = 0;
    for a in axes {
        let x = *r.values.get(&a.field)?;
        idx = idx * (a.edges.len() - 1) + bin(&a.edges, x)?;
    }
    Some(idx)
}

fn new_acc(c: &Campaign, ncells: usize) -> Acc {
    Acc {
        runs: 0,
        n: 0,
        failures: 0,
        invalid: 0,
        counts: [0; Risk::COUNT + 1],
        cells: vec![(0, [0; Risk::COUNT + 1]); if c.axes.is_empty() { 0 } else { ncells }],
        outside: 0,
        margins: vec![Vec::new(); Margin::COUNT],
        first: Default::default(),
        ends: Default::default(),
        steps: 0,
        rhs: 0,
    }
}

/// A run that did not complete, in the paired flags.
const NOT_PAIRED: u8 = u8::MAX;

/// The flags of a completed run as bits ([`Risk::ALL`] order, `any` last):
/// 8 bits hold the 7 risks and `any`.
fn flag_bits(f: &Counts) -> u8 {
    const _: () = assert!(Risk::COUNT < 8);
    f.iter().enumerate().fold(0u8, |b, (i, x)| b | ((*x as u8) << i))
}

/// Builds the risk map and the summary from records (any order).
#[expect(
    clippy::too_many_lines,
    reason = "one pass over the records filling every cell, level and variant's counts; splitting it would pass the accumulators around"
)]
pub fn build(c: &Campaign, records: impl IntoIterator<Item = RunRecord>) -> (RiskMap, Summary) {
    let ncells: usize = c.axes.iter().map(|a| a.edges.len() - 1).product::<usize>().max(1);
    let levels_n = c.file.thrust_n.len();
    let nv = c.variant_count() as usize;
    let mut acc: Vec<Acc> = (0..nv * levels_n).map(|_| new_acc(c, ncells)).collect();
    // With variants: every run's flags (one byte), for the pairing.
    let mut paired: Vec<u8> =
        if c.variants.is_empty() { Vec::new() } else { vec![NOT_PAIRED; c.total_runs() as usize] };
    for r in records {
        if r.index >= c.total_runs() {
            continue; // not a run of this campaign (the readers refuse it)
        }
        let (v, level, _) = c.layout(r.index);
        let a = &mut acc[v * levels_n + level];
        a.runs += 1;
        if let Some(e) = r.end_reason {
            *a.ends.entry(e.name().to_string()).or_insert(0) += 1;
        }
        match r.status {
            Status::Ok => {}
            Status::NumericalFailure => {
                a.failures += 1;
                continue;
            }
            Status::InvalidSample | Status::Planned => {
                a.invalid += 1;
                continue;
            }
        }
        a.n += 1;
        let flags = flags(&r.risks, c.counted);
        if !paired.is_empty() {
            paired[r.index as usize] = flag_bits(&flags);
        }
        for (c, f) in a.counts.iter_mut().zip(flags) {
            *c += f;
        }
        if !c.axes.is_empty() {
            match cell_of(&c.axes, &r) {
                Some(ci) => {
                    a.cells[ci].0 += 1;
                    for (c, f) in a.cells[ci].1.iter_mut().zip(flags) {
                        *c += f;
                    }
                }
                None => a.outside += 1,
            }
        }
        if let Some(m) = r.margins {
            for (k, v) in m.as_array().iter().enumerate() {
                a.margins[k].push(*v);
            }
        }
        if let Some(f) = &r.first_risk {
            *a.first.entry(f.clone()).or_insert(0) += 1;
        }
        if let Some(w) = r.solver {
            a.steps += w.steps;
            a.rhs += w.rhs_evaluations;
        }
    }
    let info = CampaignInfo {
        name: c.file.name.clone(),
        hash: c.hash.clone(),
        seed: c.file.seed,
        sampler: c.file.sampler,
        samples_per_thrust: c.samples,
        total_runs: c.total_runs(),
    };
    let mut per_variant: Vec<(Vec<ThrustLevel>, Vec<SummaryLevel>)> = Vec::new();
    let mut acc = acc.into_iter();
    for _ in 0..nv {
        let level_acc: Vec<Acc> = acc.by_ref().take(levels_n).collect();
        per_variant.push(levels(c, level_acc));
    }
    let comparison = (!c.variants.is_empty()).then(|| compare(c, &paired));
    let (variant_levels, summary_variants) = if c.variants.is_empty() {
        (None, None)
    } else {
        let specs = c.file.variants.as_deref().unwrap_or_default();
        let maps = specs
            .iter()
            .zip(&per_variant)
            .map(|(s, (l, _))| VariantLevels {
                name: s.name.clone(),
                description: s.description.clone(),
                overrides: s.overrides.clone(),
                thrust_levels: l.clone(),
            })
            .collect();
        let sums = specs
            .iter()
            .zip(&per_variant)
            .map(|(s, (_, l))| SummaryVariant { name: s.name.clone(), thrust_levels: l.clone() })
            .collect();
        (Some(maps), Some(sums))
    };
    let (levels, summary_levels) = per_variant.swap_remove(0);
    let map = RiskMap {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.to_string(),
        campaign: info.clone(),
        risk_names: Risk::ALL.iter().map(|r| r.name().to_string()).collect(),
        risk_classes: Risk::ALL.iter().map(|r| (r.name().to_string(), r.class().name().to_string())).collect(),
        counted_risks: c.counted.names(),
        axes: c.axes.iter().map(|a| AxisOut { field: a.field.clone(), edges: a.edges.clone() }).collect(),
        thrust_levels: levels,
        variants: variant_levels,
        comparison,
    };
    let summary = Summary {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.to_string(),
        campaign: info,
        thrust_levels: summary_levels,
        variants: summary_variants,
    };
    (map, summary)
}

/// The risk-map and summary levels of one variant's accumulators.
fn levels(c: &Campaign, acc: Vec<Acc>) -> (Vec<ThrustLevel>, Vec<SummaryLevel>) {
    let mut levels = Vec::new();
    let mut summary_levels = Vec::new();
    for (f, a) in c.file.thrust_n.iter().zip(acc) {
        let cells = a
            .cells
            .iter()
            .enumerate()
            .map(|(ci, (n, counts))| {
                let mut index = vec![0; c.axes.len()];
                let mut rest = ci;
                for (k, ax) in c.axes.iter().enumerate().rev() {
                    let nb = ax.edges.len() - 1;
                    index[k] = rest % nb;
                    rest /= nb;
                }
                let bounds = index.iter().zip(&c.axes).map(|(i, ax)| [ax.edges[*i], ax.edges[*i + 1]]).collect();
                Cell { index, bounds, n: *n, risks: risk_stats(counts, *n) }
            })
            .collect();
        levels.push(ThrustLevel {
            thrust_n: *f,
            runs: a.runs,
            n: a.n,
            numerical_failures: a.failures,
            invalid_samples: a.invalid,
            risks: risk_stats(&a.counts, a.n),
            outside_map: a.outside,
            cells,
        });
        let margins = Margin::NAMES.iter().zip(a.margins).map(|(n, v)| (n.to_string(), MarginStats::new(v))).collect();
        summary_levels.push(SummaryLevel {
            thrust_n: *f,
            n: a.n,
            margins,
            first_risk_counts: a.first,
            end_reason_counts: a.ends,
            steps_mean: (a.n > 0).then(|| a.steps as f64 / a.n as f64),
            rhs_evaluations_mean: (a.n > 0).then(|| a.rhs as f64 / a.n as f64),
        });
    }
    (levels, summary_levels)
}

/// The paired comparison from every run's flags ([`NOT_PAIRED`] for a run
/// that did not complete or is missing): sample j of thrust level t of a
/// variant against sample j of thrust level t of the reference.
fn compare(c: &Campaign, paired: &[u8]) -> Comparison {
    // Every risk in report order, then `any` (bit Risk::COUNT).
    let mut bits: Vec<(&str, usize)> = Risk::ALL.iter().map(|r| (r.name(), r.index())).collect();
    bits.push(("any", Risk::COUNT));
    let variants = (1..c.variants.len())
        .map(|v| {
            let thrust_levels = c
                .file
                .thrust_n
                .iter()
                .enumerate()
                .map(|(t, f)| {
                    // [both, reference only, variant only, neither] per risk.
                    let mut tables = vec![[0u64; 4]; bits.len()];
                    for j in 0..c.samples {
                        let r = paired[c.index_of(0, t, j) as usize];
                        let x = paired[c.index_of(v, t, j) as usize];
                        if r == NOT_PAIRED || x == NOT_PAIRED {
                            continue;
                        }
                        for (tab, (_, bit)) in tables.iter_mut().zip(&bits) {
                            let (rr, xx) = ((r >> bit) & 1 == 1, (x >> bit) & 1 == 1);
                            tab[match (rr, xx) {
                                (true, true) => 0,
                                (true, false) => 1,
                                (false, true) => 2,
                                (false, false) => 3,
                            }] += 1;
                        }
                    }
                    let risks = bits
                        .iter()
                        .zip(&tables)
                        .map(|((name, _), [a, b, cc, d])| PairedRisk::new(name, *a, *b, *cc, *d))
                        .collect();
                    PairedLevel { thrust_n: *f, risks }
                })
                .collect();
            VariantComparison { variant: c.variants[v].name.clone(), thrust_levels }
        })
        .collect();
    Comparison {
        reference: c.variants[0].name.clone(),
        test: "mcnemar_exact".into(),
        interval: "newcombe_hybrid_score_95".into(),
        variants,
    }
}

/// A readable table of a risk map that fits in 100 columns: one column per
/// thrust level (in blocks of [`TABLE_LEVELS`]), one row per risk and
/// `any`, each cell `p% [lo-hi]` (95% Wilson); first the completed runs
/// (the denominator) and, in parentheses, the failed ones.
///
/// With variants: that table for each variant in turn, then
/// [`comparison_table`].
pub fn table(map: &RiskMap) -> String {
    let Some(variants) = &map.variants else { return levels_table(&map.thrust_levels) };
    let mut out = String::new();
    for (k, v) in variants.iter().enumerate() {
        if k > 0 {
            out.push('\n');
        }
        out += &format!("variant {}{}:\n", v.name, if k == 0 { " (reference)" } else { "" });
        out += &levels_table(&v.thrust_levels);
    }
    if let Some(c) = &map.comparison {
        out.push('\n');
        out += &comparison_table(c);
    }
    out
}

/// The paired comparison as text: per variant, one line per thrust level
/// and risk that occurred in some pair (a risk absent from every run of
/// both designs at a level says nothing): both proportions over the pairs,
/// the difference in percentage points with its 95% interval (Newcombe),
/// the discordant pairs and McNemar's exact p. At most 80 columns.
pub fn comparison_table(c: &Comparison) -> String {
    let mut out = format!(
        "paired against {} (same samples): Δ = P_var − P_ref in points [95% Newcombe],\nb/c = discordant pairs (ref only / var only), McNemar exact p; risks absent from\nboth designs at a level left out\n",
        c.reference
    );
    let pct = |p: Option<f64>| p.map_or("-".to_string(), |p| format!("{:.1}%", 100.0 * p));
    for v in &c.variants {
        out += &format!("{} vs {}:\n", v.variant, c.reference);
        out += &format!(
            "  {:>6} {:<13} {:>6} {:>6} {:>22} {:>9} {:>8}\n",
            "F (N)", "risk", "P_ref", "P_var", "Δ [95%]", "b/c", "p"
        );
        for l in &v.thrust_levels {
            for r in l.risks.iter().filter(|r| r.both + r.reference_only + r.variant_only > 0) {
                let diff = match (r.difference, r.difference_ci95) {
                    (Some(d), Some([lo, hi])) => format!("{:+.1} [{:+.1}, {:+.1}]", 100.0 * d, 100.0 * lo, 100.0 * hi),
                    _ => "-".to_string(),
                };
                out += &format!(
                    "  {:>6} {:<13} {:>6} {:>6} {:>22} {:>9} {:>8}\n",
                    l.thrust_n,
                    r.risk,
                    pct(r.p_reference),
                    pct(r.p_variant),
                    diff,
                    format!("{}/{}", r.reference_only, r.variant_only),
                    p_text(r.mcnemar_p)
                );
            }
        }
    }
    out
}

/// A risk map's levels as a table (see [`table`]).
fn levels_table(levels: &[ThrustLevel]) -> String {
    let mut out = String::new();
    for (b, block) in levels.chunks(TABLE_LEVELS).enumerate() {
        if b > 0 {
            out.push('\n');
        }
        out += &format!("{:<13}", "");
        for l in block {
            out += &format!("  {:>19}", format!("F = {} N", l.thrust_n));
        }
        out.push('\n');
        out += &format!("{:<13}", "n (failed)");
        for l in block {
            out += &format!("  {:>19}", format!("{} ({})", l.n, l.numerical_failures + l.invalid_samples));
        }
        out.push('\n');
        let names: Vec<&str> = block.first().map(|l| l.risks.entries().map(|e| e.0).to_vec()).unwrap_or_default();
        for (k, name) in names.iter().enumerate() {
            out += &format!("{name:<13}");
            for l in block {
                let s = l.risks.entries()[k].1;
                let cell = match (s.probability, s.wilson95) {
                    (Some(p), Some([lo, hi])) => {
                        format!("{:5.1}% [{:4.1}-{:5.1}]", 100.0 * p, 100.0 * lo, 100.0 * hi)
                    }
                    _ => "-".to_string(),
                };
                out += &format!("  {cell:>19}");
            }
            out.push('\n');
        }
    }
    out
}

/// A p-value in 3 significant digits (`<1e-300` below what prints).
fn p_text(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else if p > 0.0 {
        format!("{p:.1e}")
    } else {
        "<1e-300".to_string()
    }
}

/// Thrust levels per block of [`table`]: 13 + 4 × 21 = 97 columns.
pub const TABLE_LEVELS: usize = 4;

/// Reads records from a journal file, in file order, one line at a time
/// (memory does not grow with the number of runs; [`tcs_io::fsio::JournalLines`]:
/// no link followed, each line bounded). Blank lines are skipped; a line
/// that is not a whole, valid record (a torn last one included) is a
/// [`RunnerError::Conflict`] naming the line, a failing read an I/O error.
pub fn records(path: &std::path::Path) -> Result<impl Iterator<Item = Result<RunRecord, RunnerError>>, RunnerError> {
    let mut lines = tcs_io::fsio::JournalLines::open(path)?
        .ok_or_else(|| RunnerError::Io { path: path.to_path_buf(), source: std::io::ErrorKind::NotFound.into() })?;
    let mut failed = false;
    // Each index's first line: a repeat is skipped, another content for it
    // refused.
    let mut one = crate::run::runner::OneResult::default();
    let path = lines.path().to_path_buf();
    Ok(std::iter::from_fn(move || loop {
        if failed {
            return None;
        }
        let line = match lines.next_line() {
            Ok(Some(l)) => l,
            Ok(None) => return None,
            Err(e) => {
                failed = true;
                return Some(Err(e.into()));
            }
        };
        if line.is_blank() {
            continue;
        }
        let no = line.no;
        let r = match RunRecord::from_line(line.bytes) {
            Ok(rec) => match one.see(&path, no, rec.index, line.bytes) {
                Ok(true) => Ok(rec),
                Ok(false) => continue,
                Err(e) => Err(e),
            },
            Err(e) => Err(RunnerError::Conflict(format!("{}:{no}: {e}", path.display()))),
        };
        failed = r.is_err();
        return Some(r);
    }))
}

/// Reads every record of a journal file into memory.
pub fn read_records(path: &std::path::Path) -> Result<Vec<RunRecord>, RunnerError> {
    records(path)?.collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::sampling::Sampler;

    /// The paired table from synthetic records of 2 variants × 1 level × 6
    /// samples, collisions (reference, variant) per sample: (y, y), (y, n),
    /// (n, y), (n, y), (n, n), and sample 5 failed in the variant: 5 pairs,
    /// both 1, reference only 1, variant only 2, neither 1; McNemar's p for
    /// b = 1, c = 2 is 2·(1 + 3)/8 = 1 (capped). The failed run counts in the
    /// variant's `numerical_failures`, not in its pairs.
    #[test]
    fn pairs_leave_failed_runs_out() {
        let file: crate::design::spec::CampaignFile = serde_json::from_str(
            r#"{"name": "p", "seed": 1, "samples": 6, "thrust_n": [1],
                "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}},
                "variants": [{"name": "r"}, {"name": "v", "overrides": {"params.node_mass_kg": 2}}]}"#,
        )
        .unwrap();
        let c = Campaign::new(file).unwrap();
        let sampler = Sampler::new(&c);
        let flags = [(true, true), (true, false), (false, true), (false, true), (false, false), (true, true)];
        let mut records = Vec::new();
        for (v, name) in ["r", "v"].iter().enumerate() {
            for (j, f) in flags.iter().enumerate() {
                let spec = sampler.run(c.index_of(v, 0, j as u64));
                assert_eq!((spec.variant, spec.sample), (v, j as u64));
                let mut r = RunRecord::planned(&spec);
                r.variant = Some(name.to_string());
                r.status = Status::Ok;
                if [f.0, f.1][v] {
                    r.risks.set(Risk::Collision, Some(1.0));
                }
                if v == 1 && j == 5 {
                    r.status = Status::NumericalFailure;
                    r.risks = Risks::default();
                }
                records.push(r);
            }
        }
        records.reverse(); // any order
        let (map, summary) = build(&c, records);
        let cmp = map.comparison.as_ref().unwrap();
        assert_eq!((cmp.reference.as_str(), cmp.variants.len()), ("r", 1));
        let level = &cmp.variants[0].thrust_levels[0];
        let col = level.risks.iter().find(|r| r.risk == "collision").unwrap();
        assert_eq!((col.n_pairs, col.both, col.reference_only, col.variant_only, col.neither), (5, 1, 1, 2, 1));
        assert_eq!(col.p_reference, Some(0.4));
        assert_eq!(col.p_variant, Some(0.6));
        assert!((col.difference.unwrap() - 0.2).abs() < 1e-15);
        assert_eq!(col.mcnemar_p, 1.0);
        let any = level.risks.last().unwrap();
        assert_eq!((any.risk.as_str(), any.both, any.reference_only, any.variant_only), ("any", 1, 1, 2));
        let vs = map.variants.as_ref().unwrap();
        assert_eq!(vs[0].thrust_levels, map.thrust_levels);
        assert_eq!((vs[1].thrust_levels[0].n, vs[1].thrust_levels[0].numerical_failures), (5, 1));
        assert_eq!(vs[0].thrust_levels[0].risks[Risk::Collision].count, 3);
        assert_eq!(vs[1].thrust_levels[0].risks[Risk::Collision].count, 3);
        assert_eq!(summary.variants.as_ref().unwrap().len(), 2);
        let text = table(&map);
        assert!(text.contains("variant r (reference):") && text.contains("paired against r"), "{text}");
    }
}
