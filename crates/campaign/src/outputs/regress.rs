//! Regression of risk statistics: did the risk probabilities or the margins
//! of a campaign change between two runs of the same campaign — a change
//! of the physics, not the engine's own chaos?
//!
//! - **Proportions.** For every thrust level, every risk (and `any`) and
//!   every risk-map cell, the change of the proportion is tested (pooled
//!   two-proportion z-test, or Fisher's exact test when an expected count
//!   is below 5).
//! - **Paired tests**, where both sides hold their runs (`runs.jsonl`) and
//!   the runs are index-matched (the same draws): McNemar's exact test on
//!   each risk's verdicts per level, and Wilcoxon's signed-rank test on
//!   each margin's paired differences per level, with the differences
//!   inside twice the accuracy contract's tolerance for that margin set
//!   to zero (what any contract-keeping numerics may move). Chaos moves
//!   single runs far but both ways; a change of the physics moves them
//!   one way.
//! - The family of all these tests is corrected with Holm–Bonferroni at
//!   `alpha`.
//! - **Margin quantiles** (p05, p50, p95 of each margin) drift when
//!   |current − baseline| exceeds a bound. With a chaos calibration of
//!   the baseline ([`Chaos`], `chaos.json`: how far each quantile moves
//!   when every run's initial state is perturbed by 1e-9 relative, the
//!   engine's own chaos), the bound is the larger of [`CHAOS_FACTOR`] ×
//!   that spread and, where the baseline's runs are at hand, a resampling
//!   bound: √2 × the half-width of the quantile's distribution-free
//!   confidence interval from the baseline's order statistics, at the
//!   family-wise level `alpha` over all the quantiles checked (Bonferroni)
//!   — how far a quantile moves when its chaotic runs decorrelate
//!   altogether, which a change of tolerance does to more runs than a
//!   1e-9 perturbation. The decision contract's 1e-3 relative is added.
//!   Without a calibration the bound is the fixed `quantile_rel_tol`,
//!   tol·max(|baseline|, |current|). `abs_tol` is added to both. The
//!   quantile bounds are the coarse check; a systematic change of a margin
//!   is what the paired signed-rank test finds.
//!
//! A campaign with variants is compared variant by variant (each variant's
//! levels against the same variant's): the family holds them all.

use serde::{Deserialize, Serialize};

use crate::outputs::report::{RiskMap, Summary, SummaryLevel, ThrustLevel};
use crate::outputs::stats::{holm, mcnemar_exact_p, proportion_change_p, signed_rank_p};
use crate::run::record::{Margin, RunRecord, Status};

#[derive(Debug, Clone)]
pub struct Options {
    pub alpha: f64,
    /// The fixed relative bound on a quantile's change, where the baseline
    /// has no chaos calibration.
    pub quantile_rel_tol: f64,
    pub quantile_abs_tol: f64,
    /// The baseline's chaos calibration, if it has one.
    pub chaos: Option<Chaos>,
    /// The two campaigns differ in their tolerance only (checked by the
    /// caller): their hashes differ, their draws do not.
    pub across_tolerances: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self { alpha: 0.05, quantile_rel_tol: 0.05, quantile_abs_tol: 1e-6, chaos: None, across_tolerances: false }
    }
}

/// The name of a baseline's chaos calibration in its folder.
pub const CHAOS_FILE: &str = "chaos.json";
/// A quantile may move by this many times its chaos spread.
pub const CHAOS_FACTOR: f64 = 2.0;
/// And by the decision contract's relative tolerance on top.
pub const CHAOS_REL_FLOOR: f64 = 1e-3;

/// A baseline's chaos calibration: for each margin quantile, the largest
/// distance from the baseline's value over `members` replicas of the
/// campaign whose every run's initial state was perturbed by
/// `perturbation_rel` (the accuracy contract's conditioning ensembles,
/// applied to the whole campaign).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chaos {
    pub campaign_hash: String,
    pub perturbation_rel: f64,
    pub members: u64,
    pub spreads: Vec<QuantileSpread>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuantileSpread {
    /// The variant (absent in a campaign without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    pub thrust_n: f64,
    pub margin: String,
    pub quantile: String,
    pub spread: f64,
}

impl Chaos {
    /// The spreads of `members` (the perturbed replicas' summaries) about
    /// `base` (the baseline's own).
    pub fn from_summaries(base: &Summary, members: &[Summary], perturbation_rel: f64) -> Chaos {
        let mut spreads = Vec::new();
        let groups = summary_groups(base);
        for (gi, (variant, levels)) in groups.iter().enumerate() {
            for (li, l) in levels.iter().enumerate() {
                for (name, q) in &l.margins {
                    for (qn, get) in QUANTILES {
                        let Some(b) = get(q) else { continue };
                        let spread = members
                            .iter()
                            .filter_map(|m| summary_groups(m).get(gi).and_then(|g| g.1.get(li)).cloned())
                            .filter_map(|ml| ml.margins.get(name).and_then(get))
                            .map(|x| (x - b).abs())
                            .fold(0.0, f64::max);
                        spreads.push(QuantileSpread {
                            variant: variant.map(|v| v.1.to_string()),
                            thrust_n: l.thrust_n,
                            margin: name.clone(),
                            quantile: qn.into(),
                            spread,
                        });
                    }
                }
            }
        }
        Chaos { campaign_hash: base.campaign.hash.clone(), perturbation_rel, members: members.len() as u64, spreads }
    }

    fn spread(&self, variant: Option<&str>, thrust_n: f64, margin: &str, quantile: &str) -> Option<f64> {
        self.spreads
            .iter()
            .find(|s| {
                s.variant.as_deref() == variant
                    && s.thrust_n.to_bits() == thrust_n.to_bits()
                    && s.margin == margin
                    && s.quantile == quantile
            })
            .map(|s| s.spread)
    }
}

type QuantileOf = fn(&crate::outputs::report::MarginStats) -> Option<f64>;
/// The quantiles the gate checks.
const QUANTILES: [(&str, QuantileOf); 3] = [("p05", |q| q.p05), ("p50", |q| q.p50), ("p95", |q| q.p95)];

/// One paired test: McNemar's on a risk's verdicts, or Wilcoxon's
/// signed-rank on a margin's differences, over the index-matched runs of
/// one level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedTest {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    pub thrust_n: f64,
    /// A risk (McNemar) or a margin (signed rank).
    pub quantity: String,
    /// `mcnemar` or `signed_rank`.
    pub test: String,
    /// Runs that are `ok` on both sides.
    pub pairs: u64,
    /// McNemar: [baseline only, current only]; signed rank: [lower,
    /// higher] in the current among the differences past the floor.
    pub discordant: [u64; 2],
    /// Signed rank: the median of the differences past the floor
    /// (current − baseline).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_difference: Option<f64>,
    pub p_value: f64,
    pub significant: bool,
}

/// The runs of both sides, for the paired tests.
#[derive(Debug, Clone, Copy)]
pub struct Runs<'a> {
    pub baseline: &'a [RunRecord],
    pub current: &'a [RunRecord],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProportionTest {
    /// The variant (absent in a campaign without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    pub thrust_n: f64,
    pub risk: String,
    /// Risk-map cell index, or null for the whole thrust level.
    pub cell: Option<Vec<usize>>,
    pub baseline: [u64; 2],
    pub current: [u64; 2],
    pub p_value: f64,
    pub test: String,
    pub significant: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantileDrift {
    /// The variant (absent in a campaign without variants).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    pub thrust_n: f64,
    pub margin: String,
    pub quantile: String,
    pub baseline: f64,
    pub current: f64,
    /// The change allowed: from the chaos calibration, or the fixed tolerance.
    pub bound: f64,
    pub drifted: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub campaign: String,
    pub hash: String,
    pub alpha: f64,
    /// Proportion and paired tests in the Holm family.
    pub tests: usize,
    pub significant: Vec<ProportionTest>,
    /// Paired tests run (0 where a side has no runs.jsonl).
    pub paired_tests: usize,
    pub paired_significant: Vec<PairedTest>,
    /// The quantile bounds came from the baseline's chaos calibration.
    pub chaos_calibrated: bool,
    pub drifts: Vec<QuantileDrift>,
    pub quantiles_checked: usize,
}

impl Comparison {
    pub fn changed(&self) -> bool {
        !self.significant.is_empty() || !self.paired_significant.is_empty() || !self.drifts.is_empty()
    }
}

/// Why two outputs cannot be compared, or why one is not a consistent tcs
/// output: the side (`baseline`, `current`, a folder; empty for both), the
/// file and field, and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}field `{field}`: {message}", if side.is_empty() { String::new() } else { format!("{side}: ") })]
pub struct NotComparable {
    pub side: String,
    pub field: String,
    pub message: String,
}

/// Checks that a risk map and summary read from files are a consistent tcs
/// output: counts ≤ n ≤ runs ≤ the limit of runs, finite edges and margin
/// quantiles, cells inside the map, summary levels matching the map's.
/// `which` names the folder in the message, which names the field.
pub fn check_output(which: &str, m: &RiskMap, s: &Summary) -> Result<(), NotComparable> {
    let bad = |field: String, message: String| Err(NotComparable { side: which.to_string(), field, message });
    check_map(which, m)?;
    if s.variants.as_ref().is_some_and(|v| v.first().is_none_or(|r| r.thrust_levels != s.thrust_levels)) {
        return bad("summary.json thrust_levels".into(), "are not the reference variant's (variants[0])".into());
    }
    let (mg, sg) = (map_groups(m), summary_groups(s));
    if mg.iter().map(|g| g.0).ne(sg.iter().map(|g| g.0)) {
        return bad("summary.json variants".into(), "do not match risk_map.json's variants".into());
    }
    for ((prefix, ml), (_, sl)) in mg.iter().zip(&sg) {
        let at = prefix.map_or(String::new(), |(k, _)| format!("variants[{k}]."));
        if sl.len() != ml.len() || sl.iter().zip(ml.iter()).any(|(a, b)| a.thrust_n.to_bits() != b.thrust_n.to_bits()) {
            return bad(format!("summary.json {at}thrust_levels"), "do not match risk_map.json's thrust levels".into());
        }
        for (li, l) in sl.iter().enumerate() {
            for (name, q) in &l.margins {
                let all = [q.mean, q.min, q.p01, q.p05, q.p25, q.p50, q.p75, q.p95, q.p99, q.max];
                if all.iter().flatten().any(|x| !x.is_finite()) {
                    return bad(format!("summary.json {at}thrust_levels[{li}].margins.{name}"), "not finite".into());
                }
            }
        }
    }
    Ok(())
}

/// A group of levels to compare: ((position, name) of its variant, or None
/// without variants; the levels).
type Group<'a, L> = (Option<(usize, &'a str)>, &'a [L]);

/// The risk map's levels: each variant's, or the top level's without variants.
fn map_groups(m: &RiskMap) -> Vec<Group<'_, ThrustLevel>> {
    match &m.variants {
        Some(v) => {
            v.iter().enumerate().map(|(k, v)| (Some((k, v.name.as_str())), v.thrust_levels.as_slice())).collect()
        }
        None => vec![(None, m.thrust_levels.as_slice())],
    }
}

/// The summary's levels, grouped as [`map_groups`].
fn summary_groups(s: &Summary) -> Vec<Group<'_, SummaryLevel>> {
    match &s.variants {
        Some(v) => {
            v.iter().enumerate().map(|(k, v)| (Some((k, v.name.as_str())), v.thrust_levels.as_slice())).collect()
        }
        None => vec![(None, s.thrust_levels.as_slice())],
    }
}

/// The risk-map part of [`check_output`] (also used by `tcs report`).
pub fn check_map(which: &str, m: &RiskMap) -> Result<(), NotComparable> {
    let bad = |field: String, message: String| Err(NotComparable { side: which.to_string(), field, message });
    if m.axes.len() > 2 {
        return bad("risk_map.json axes".into(), format!("at most two axes, got {}", m.axes.len()));
    }
    if m.variants.is_some() != m.comparison.is_some() {
        return bad(
            "risk_map.json comparison".into(),
            "a campaign with variants writes their paired comparison, one without writes neither: this map holds one of the two".into(),
        );
    }
    for (k, a) in m.axes.iter().enumerate() {
        let span_ok = a.edges.len() >= 2 && (a.edges[a.edges.len() - 1] - a.edges[0]).is_finite();
        if a.edges.len() > tcs_io::limits::MAX_BINS + 1
            || !span_ok
            || a.edges.iter().any(|x| !x.is_finite())
            || a.edges.windows(2).any(|w| w[0] >= w[1])
        {
            return bad(
                format!("risk_map.json axes[{k}].edges"),
                "need 2 to MAX_BINS + 1 finite, strictly increasing edges over a finite span".into(),
            );
        }
    }
    if let Some(v) = &m.variants {
        if v.is_empty() || v.len() > tcs_io::limits::MAX_VARIANTS {
            return bad(
                "risk_map.json variants".into(),
                format!("1 to {} variants, got {}", tcs_io::limits::MAX_VARIANTS, v.len()),
            );
        }
        // The top level is the reference's: a file where it is not would
        // leave it out of the comparison.
        if v[0].thrust_levels != m.thrust_levels {
            return bad("risk_map.json thrust_levels".into(), "are not the reference variant's (variants[0])".into());
        }
    }
    let cells_expected: u64 = m.axes.iter().map(|a| a.edges.len() as u64 - 1).product();
    let groups = map_groups(m);
    let levels = groups.iter().flat_map(|(v, ls)| {
        let at = v.map_or(String::new(), |(k, _)| format!("variants[{k}]."));
        ls.iter().enumerate().map(move |(li, l)| (format!("{at}thrust_levels[{li}]"), l))
    });
    for (at, l) in levels {
        let f = format!("risk_map.json {at}");
        if !l.thrust_n.is_finite() {
            return bad(format!("{f}.thrust_n"), "not a finite number".into());
        }
        if l.runs > tcs_io::limits::MAX_RUNS || l.n > l.runs {
            return bad(
                format!("{f}.n"),
                format!("n {} must be ≤ runs {} ≤ {}", l.n, l.runs, tcs_io::limits::MAX_RUNS),
            );
        }
        for (name, r) in l.risks.entries() {
            if r.count > l.n {
                return bad(format!("{f}.risks.{name}.count"), format!("{} > n {}", r.count, l.n));
            }
        }
        if !m.axes.is_empty() && l.cells.len() as u64 != cells_expected {
            return bad(format!("{f}.cells"), format!("{} cells, the axes give {cells_expected}", l.cells.len()));
        }
        for (ci, c) in l.cells.iter().enumerate() {
            let inside =
                c.index.len() == m.axes.len() && c.index.iter().zip(&m.axes).all(|(i, a)| *i < a.edges.len() - 1);
            if !inside {
                return bad(format!("{f}.cells[{ci}].index"), format!("{:?} is not a cell of the axes", c.index));
            }
            if c.n > l.n {
                return bad(format!("{f}.cells[{ci}].n"), format!("{} > the level's n {}", c.n, l.n));
            }
            for (name, r) in c.risks.entries() {
                if r.count > c.n {
                    return bad(format!("{f}.cells[{ci}].risks.{name}.count"), format!("{} > n {}", r.count, c.n));
                }
            }
        }
    }
    Ok(())
}

/// Compares two outputs of the same campaign without their runs (no
/// paired tests); `Err` when not comparable.
pub fn compare(
    base: (&RiskMap, &Summary),
    cur: (&RiskMap, &Summary),
    o: &Options,
) -> Result<Comparison, NotComparable> {
    compare_runs(base, cur, None, o)
}

/// The run pairs of one (variant, thrust bits) group.
type PairGroup<'a> = ((Option<String>, u64), Vec<(&'a RunRecord, &'a RunRecord)>);

/// The paired tests over index-matched runs: per level, McNemar on each
/// risk and the signed-rank test on each margin. A run index on one side
/// only, or with other draws (sample, thrust), is not comparable.
pub fn paired_tests(runs: Runs<'_>) -> Result<Vec<PairedTest>, NotComparable> {
    let both = |field: &str, message: String| NotComparable { side: String::new(), field: field.into(), message };
    fn index(rs: &[RunRecord]) -> std::collections::BTreeMap<u64, &RunRecord> {
        rs.iter().map(|r| (r.index, r)).collect()
    }
    let (a, b) = (index(runs.baseline), index(runs.current));
    if a.len() != b.len() || a.keys().ne(b.keys()) {
        return Err(both("runs.jsonl", "the two sides hold different runs (index sets differ)".into()));
    }
    // Groups (variant, thrust) in index order of their first run.
    let mut groups: Vec<PairGroup<'_>> = Vec::new();
    for (i, ra) in &a {
        let rb = b[i];
        if ra.sample != rb.sample || ra.thrust_n.to_bits() != rb.thrust_n.to_bits() || ra.variant != rb.variant {
            return Err(both(
                "runs.jsonl",
                format!("run {i} has other draws on the two sides (sample, thrust or variant)"),
            ));
        }
        if ra.status != Status::Ok || rb.status != Status::Ok {
            continue;
        }
        let key = (ra.variant.clone(), ra.thrust_n.to_bits());
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push((ra, rb)),
            None => groups.push((key, vec![(ra, rb)])),
        }
    }
    let mut out = Vec::new();
    for ((variant, bits), pairs) in groups {
        let thrust_n = f64::from_bits(bits);
        let n = pairs.len() as u64;
        for r in tcs_core::Risk::ALL {
            let (mut only_a, mut only_b) = (0u64, 0u64);
            for (x, y) in &pairs {
                match (x.risks.get(r).is_some(), y.risks.get(r).is_some()) {
                    (true, false) => only_a += 1,
                    (false, true) => only_b += 1,
                    _ => {}
                }
            }
            out.push(PairedTest {
                variant: variant.clone(),
                thrust_n,
                quantity: r.name().into(),
                test: "mcnemar".into(),
                pairs: n,
                discordant: [only_a, only_b],
                median_difference: None,
                p_value: mcnemar_exact_p(only_a, only_b),
                significant: false,
            });
        }
        for m in Margin::ALL {
            let mut d: Vec<f64> = pairs
                .iter()
                .filter_map(|(x, y)| Some((m.of(x.margins.as_ref()?), m.of(y.margins.as_ref()?))))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(x, y)| {
                    // What two contract-keeping runs may differ by is no change.
                    let floor = 2.0 * crate::outputs::tolerance::margin_tol(m, x.abs().max(y.abs()));
                    if (y - x).abs() <= floor {
                        0.0
                    } else {
                        y - x
                    }
                })
                .collect();
            let p = signed_rank_p(&d);
            d.retain(|x| *x != 0.0);
            d.sort_by(f64::total_cmp);
            let lower = d.iter().filter(|x| **x < 0.0).count() as u64;
            out.push(PairedTest {
                variant: variant.clone(),
                thrust_n,
                quantity: m.name().into(),
                test: "signed_rank".into(),
                pairs: n,
                discordant: [lower, d.len() as u64 - lower],
                median_difference: crate::outputs::stats::quantile_sorted(&d, 0.5),
                p_value: p,
                significant: false,
            });
        }
    }
    Ok(out)
}

/// Compares two outputs of the same campaign, with the paired tests where
/// `runs` holds both sides' runs; `Err` when not comparable.
#[expect(clippy::too_many_lines, reason = "the tests of one comparison in the order regress.txt reports them")]
pub fn compare_runs(
    base: (&RiskMap, &Summary),
    cur: (&RiskMap, &Summary),
    runs: Option<Runs<'_>>,
    o: &Options,
) -> Result<Comparison, NotComparable> {
    let both = |field: &str, message: String| NotComparable { side: String::new(), field: field.into(), message };
    let (ma, sa) = base;
    let (mb, sb) = cur;
    check_output("baseline", ma, sa)?;
    check_output("current", mb, sb)?;
    if ma.schema_version != mb.schema_version {
        return Err(both(
            "risk_map.json schema_version",
            format!("schema versions differ: {} vs {}", ma.schema_version, mb.schema_version),
        ));
    }
    if ma.campaign.hash != mb.campaign.hash && !o.across_tolerances {
        return Err(both(
            "risk_map.json campaign.hash",
            format!(
                "different campaigns: baseline `{}` (hash {}) vs current `{}` (hash {})",
                ma.campaign.name,
                crate::run::runner::short_hash(&ma.campaign.hash),
                mb.campaign.name,
                crate::run::runner::short_hash(&mb.campaign.hash)
            ),
        ));
    }
    if sa.campaign.hash != ma.campaign.hash || sb.campaign.hash != mb.campaign.hash {
        return Err(both(
            "summary.json campaign.hash",
            "a summary.json and its risk_map.json belong to different campaigns".into(),
        ));
    }
    let (ga, gb) = (map_groups(ma), map_groups(mb));
    let (gsa, gsb) = (summary_groups(sa), summary_groups(sb));
    if ga.iter().map(|g| g.0).ne(gb.iter().map(|g| g.0)) {
        return Err(both("risk_map.json variants", "the two sides hold different variants".into()));
    }
    let thrusts = |ls: &[ThrustLevel]| ls.iter().map(|l| l.thrust_n).collect::<Vec<_>>();
    if ga.iter().zip(&gb).any(|(a, b)| thrusts(a.1) != thrusts(b.1)) || ma.axes != mb.axes {
        return Err(both("risk_map.json thrust_levels", "thrust levels or risk-map axes differ".into()));
    }
    // Level pairs (variant, baseline, current) of every group.
    let level_pairs: Vec<(Option<String>, &ThrustLevel, &ThrustLevel)> = ga
        .iter()
        .zip(&gb)
        .flat_map(|(a, b)| a.1.iter().zip(b.1).map(|(la, lb)| (a.0.map(|v| v.1.to_string()), la, lb)))
        .collect();
    let summary_pairs: Vec<(Option<String>, &SummaryLevel, &SummaryLevel)> = gsa
        .iter()
        .zip(&gsb)
        .flat_map(|(a, b)| a.1.iter().zip(b.1).map(|(la, lb)| (a.0.map(|v| v.1.to_string()), la, lb)))
        .collect();
    // The same cells and the same margins on both sides: a test dropped
    // from one side must not pass as "no significant change".
    for (li, (_, la, lb)) in level_pairs.iter().enumerate() {
        let ia: Vec<&Vec<usize>> = la.cells.iter().map(|c| &c.index).collect();
        let ib: Vec<&Vec<usize>> = lb.cells.iter().map(|c| &c.index).collect();
        if ia != ib {
            return Err(both(
                &format!("risk_map.json thrust_levels[{li}].cells"),
                "the two sides hold different cells".into(),
            ));
        }
    }
    for (li, (_, la, lb)) in summary_pairs.iter().enumerate() {
        if la.margins.keys().ne(lb.margins.keys()) {
            return Err(both(
                &format!("summary.json thrust_levels[{li}].margins"),
                "the two sides hold different margins".into(),
            ));
        }
    }
    let mut tests = Vec::new();
    for (variant, la, lb) in &level_pairs {
        for ((name, a), (_, b)) in la.risks.entries().iter().zip(lb.risks.entries()) {
            let (p, t) = proportion_change_p(a.count, la.n, b.count, lb.n);
            tests.push(ProportionTest {
                variant: variant.clone(),
                thrust_n: la.thrust_n,
                risk: name.to_string(),
                cell: None,
                baseline: [a.count, la.n],
                current: [b.count, lb.n],
                p_value: p,
                test: t.into(),
                significant: false,
            });
        }
        for (ca, cb) in la.cells.iter().zip(&lb.cells) {
            if ca.n == 0 || cb.n == 0 {
                continue;
            }
            for ((name, a), (_, b)) in ca.risks.entries().iter().zip(cb.risks.entries()) {
                let (p, t) = proportion_change_p(a.count, ca.n, b.count, cb.n);
                tests.push(ProportionTest {
                    variant: variant.clone(),
                    thrust_n: la.thrust_n,
                    risk: name.to_string(),
                    cell: Some(ca.index.clone()),
                    baseline: [a.count, ca.n],
                    current: [b.count, cb.n],
                    p_value: p,
                    test: t.into(),
                    significant: false,
                });
            }
        }
    }
    let mut paired = match runs {
        Some(r) => paired_tests(r)?,
        None => Vec::new(),
    };
    let p_values: Vec<f64> = tests.iter().map(|t| t.p_value).chain(paired.iter().map(|t| t.p_value)).collect();
    let sig = holm(&p_values, o.alpha);
    let (sig_prop, sig_paired) = sig.split_at(tests.len());
    for (t, s) in tests.iter_mut().zip(sig_prop) {
        t.significant = *s;
    }
    for (t, s) in paired.iter_mut().zip(sig_paired) {
        t.significant = *s;
    }
    if let Some(ch) = &o.chaos {
        if ch.campaign_hash != ma.campaign.hash {
            return Err(NotComparable {
                side: "baseline".into(),
                field: format!("{CHAOS_FILE} campaign_hash"),
                message: "the chaos calibration is of another campaign".into(),
            });
        }
    }
    // The baseline's sorted margins per (variant, thrust, margin), for the
    // resampling bound.
    let mut sorted: std::collections::BTreeMap<(Option<String>, u64, &str), Vec<f64>> = Default::default();
    if let (Some(r), Some(_)) = (runs, &o.chaos) {
        for rec in r.baseline.iter().filter(|x| x.status == Status::Ok) {
            let Some(mg) = &rec.margins else { continue };
            for m in Margin::ALL {
                let v = m.of(mg);
                if v.is_finite() {
                    sorted.entry((rec.variant.clone(), rec.thrust_n.to_bits(), m.name())).or_default().push(v);
                }
            }
        }
        sorted.values_mut().for_each(|v| v.sort_by(f64::total_cmp));
    }
    let quantiles_total: usize = summary_pairs
        .iter()
        .map(|(_, la, lb)| la.margins.keys().filter(|k| lb.margins.contains_key(*k)).count() * QUANTILES.len())
        .sum();
    let z = crate::design::normal::normal_quantile(1.0 - o.alpha / (2.0 * quantiles_total.max(1) as f64));
    let mut drifts = Vec::new();
    let mut checked = 0;
    for (variant, la, lb) in &summary_pairs {
        for (name, qa) in &la.margins {
            let Some(qb) = lb.margins.get(name) else { continue };
            for (q, get) in QUANTILES {
                if let (Some(a), Some(b)) = (get(qa), get(qb)) {
                    checked += 1;
                    let scale = a.abs().max(b.abs());
                    let bound = match &o.chaos {
                        Some(ch) => {
                            let spread = ch.spread(variant.as_deref(), la.thrust_n, name, q).unwrap_or(0.0);
                            let p = quantile_level(q);
                            let resample = sorted
                                .get(&(variant.clone(), la.thrust_n.to_bits(), name.as_str()))
                                .map_or(0.0, |v| std::f64::consts::SQRT_2 * order_statistic_half_width(v, p, z));
                            (CHAOS_FACTOR * spread).max(resample) + CHAOS_REL_FLOOR * scale + o.quantile_abs_tol
                        }
                        None => o.quantile_rel_tol * scale + o.quantile_abs_tol,
                    };
                    let drifted = (b - a).abs() > bound;
                    if drifted {
                        drifts.push(QuantileDrift {
                            variant: variant.clone(),
                            thrust_n: la.thrust_n,
                            margin: name.clone(),
                            quantile: q.into(),
                            baseline: a,
                            current: b,
                            bound,
                            drifted,
                        });
                    }
                }
            }
        }
    }
    let n_tests = tests.len() + paired.len();
    Ok(Comparison {
        campaign: ma.campaign.name.clone(),
        hash: ma.campaign.hash.clone(),
        alpha: o.alpha,
        tests: n_tests,
        significant: tests.into_iter().filter(|t| t.significant).collect(),
        paired_tests: paired.len(),
        paired_significant: paired.into_iter().filter(|t| t.significant).collect(),
        chaos_calibrated: o.chaos.is_some(),
        drifts,
        quantiles_checked: checked,
    })
}

/// The level of a quantile's name (`p05` → 0.05).
fn quantile_level(q: &str) -> f64 {
    q.trim_start_matches('p').parse::<f64>().unwrap_or(50.0) / 100.0
}

/// Half the width of the distribution-free confidence interval of the
/// p-quantile of the sorted sample `v`: the order statistics at ranks
/// n·p ∓ z·√(n·p·(1 − p)) (the normal approximation of the binomial count
/// below the quantile), clamped to the sample.
fn order_statistic_half_width(v: &[f64], p: f64, z: f64) -> f64 {
    let n = v.len();
    if n < 2 {
        return 0.0;
    }
    let (nf, sd) = (n as f64, (n as f64 * p * (1.0 - p)).sqrt());
    let rank = |r: f64| (r.clamp(1.0, nf) as usize).clamp(1, n) - 1;
    let (lo, hi) = (rank((nf * p - z * sd).floor()), rank((nf * p + z * sd).ceil()));
    0.5 * (v[hi] - v[lo])
}

/// A readable table of what changed.
pub fn table(c: &Comparison, o: &Options) -> String {
    let bounds = if c.chaos_calibrated {
        format!(
            "bounds max({CHAOS_FACTOR}× the chaos spread, the resampling bound) + {CHAOS_REL_FLOOR} relative + {}",
            o.quantile_abs_tol
        )
    } else {
        format!("tolerance {}% + {}", 100.0 * o.quantile_rel_tol, o.quantile_abs_tol)
    };
    let mut s = format!(
        "campaign {} ({}): {} proportion and {} paired tests (Holm–Bonferroni, family-wise α = {}), {} margin quantiles ({bounds})\n",
        c.campaign,
        crate::run::runner::short_hash(&c.hash),
        c.tests - c.paired_tests,
        c.paired_tests,
        c.alpha,
        c.quantiles_checked,
    );
    if !c.changed() {
        s += "no significant change\n";
        return s;
    }
    if !c.significant.is_empty() {
        s += &format!(
            "{:>8}  {:<14} {:<10} {:>14} {:>14} {:>10} {:>7}\n",
            "thrust_n", "risk", "cell", "baseline", "current", "p", "test"
        );
        for t in &c.significant {
            let cell = t.cell.as_ref().map(|v| format!("{v:?}")).unwrap_or_else(|| "all".into());
            let frac = |x: [u64; 2]| format!("{}/{} ({:.1}%)", x[0], x[1], 100.0 * x[0] as f64 / x[1].max(1) as f64);
            s += &format!(
                "{:>8}  {:<14} {:<10} {:>14} {:>14} {:>10.2e} {:>7}\n",
                t.thrust_n,
                t.variant.as_ref().map_or(t.risk.clone(), |v| format!("{v}/{}", t.risk)),
                cell,
                frac(t.baseline),
                frac(t.current),
                t.p_value,
                t.test
            );
        }
    }
    if !c.paired_significant.is_empty() {
        s += &format!(
            "{:>8}  {:<28} {:<11} {:>6} {:>14} {:>12} {:>10}\n",
            "thrust_n", "paired", "test", "pairs", "discordant", "median diff", "p"
        );
        for t in &c.paired_significant {
            s += &format!(
                "{:>8}  {:<28} {:<11} {:>6} {:>14} {:>12} {:>10.2e}\n",
                t.thrust_n,
                t.variant.as_ref().map_or(t.quantity.clone(), |v| format!("{v}/{}", t.quantity)),
                t.test,
                t.pairs,
                format!("{} / {}", t.discordant[0], t.discordant[1]),
                t.median_difference.map_or("-".to_string(), |m| format!("{m:.4e}")),
                t.p_value
            );
        }
    }
    if !c.drifts.is_empty() {
        s += &format!(
            "{:>8}  {:<24} {:<5} {:>14} {:>14} {:>9} {:>12}\n",
            "thrust_n", "margin", "q", "baseline", "current", "change", "bound"
        );
        for d in &c.drifts {
            s += &format!(
                "{:>8}  {:<24} {:<5} {:>14.6} {:>14.6} {:>8.1}% {:>12.4e}\n",
                d.thrust_n,
                d.variant.as_ref().map_or(d.margin.clone(), |v| format!("{v}/{}", d.margin)),
                d.quantile,
                d.baseline,
                d.current,
                100.0 * (d.current - d.baseline) / d.baseline.abs().max(1e-300),
                d.bound
            );
        }
    }
    s
}
