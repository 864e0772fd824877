//! Regression of risk statistics: did the risk probabilities or the margin
//! quantiles of a campaign change between two runs of the same campaign?
//!
//! For every thrust level, every risk (and `any`) and every risk-map cell,
//! the change of the proportion is tested (pooled two-proportion z-test, or
//! Fisher's exact test when an expected count is below 5); the family of all
//! these tests is corrected with Holm–Bonferroni at `alpha`. Margin
//! quantiles (p05, p50, p95 of each margin) drift when
//! |current − baseline| > tol·max(|baseline|, |current|) + abs_tol.
//!
//! A campaign with variants is compared variant by variant (each variant's
//! levels against the same variant's): the family holds them all.

use serde::{Deserialize, Serialize};

use crate::outputs::report::{RiskMap, Summary, SummaryLevel, ThrustLevel};
use crate::outputs::stats::{holm, proportion_change_p};

#[derive(Debug, Clone)]
pub struct Options {
    pub alpha: f64,
    pub quantile_rel_tol: f64,
    pub quantile_abs_tol: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self { alpha: 0.05, quantile_rel_tol: 0.05, quantile_abs_tol: 1e-6 }
    }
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
    pub drifted: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub campaign: String,
    pub hash: String,
    pub alpha: f64,
    pub tests: usize,
    pub significant: Vec<ProportionTest>,
    pub drifts: Vec<QuantileDrift>,
    pub quantiles_checked: usize,
}

impl Comparison {
    pub fn changed(&self) -> bool {
        !self.significant.is_empty() || !self.drifts.is_empty()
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
                c.index.len() == m.axes.len() && c.index.iter().zip(&m.axes).all(|(i, a)| *i + 1 < a.edges.len());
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

/// Compares two outputs of the same campaign; `Err` when not comparable.
#[expect(clippy::too_many_lines, reason = "the tests of one comparison in the order regress.txt reports them")]
pub fn compare(
    base: (&RiskMap, &Summary),
    cur: (&RiskMap, &Summary),
    o: &Options,
) -> Result<Comparison, NotComparable> {
    let both = |field: &str, message: String| NotComparable { side: String::new(), field: field.into(), message };
    let (ma, sa) = base;
    let (mb, sb) = cur;
    check_output("baseline", ma, sa)?;
    check_output("current", mb, sb)?;
    if ma.schema_version != mb.schema_version {
        return Err(both(
            "schema_version",
            format!("schema versions differ: {} vs {}", ma.schema_version, mb.schema_version),
        ));
    }
    if ma.campaign.hash != mb.campaign.hash {
        return Err(both(
            "campaign.hash",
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
        return Err(both("campaign.hash", "a summary.json and its risk_map.json belong to different campaigns".into()));
    }
    let (ga, gb) = (map_groups(ma), map_groups(mb));
    let (gsa, gsb) = (summary_groups(sa), summary_groups(sb));
    if ga.iter().map(|g| g.0).ne(gb.iter().map(|g| g.0)) {
        return Err(both("variants", "the two sides hold different variants".into()));
    }
    let thrusts = |ls: &[ThrustLevel]| ls.iter().map(|l| l.thrust_n).collect::<Vec<_>>();
    if ga.iter().zip(&gb).any(|(a, b)| thrusts(a.1) != thrusts(b.1)) || ma.axes != mb.axes {
        return Err(both("thrust_levels", "thrust levels or risk-map axes differ".into()));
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
    let sig = holm(&tests.iter().map(|t| t.p_value).collect::<Vec<_>>(), o.alpha);
    for (t, s) in tests.iter_mut().zip(sig) {
        t.significant = s;
    }
    let mut drifts = Vec::new();
    let mut checked = 0;
    for (variant, la, lb) in &summary_pairs {
        for (name, qa) in &la.margins {
            let Some(qb) = lb.margins.get(name) else { continue };
            for (q, a, b) in [("p05", qa.p05, qb.p05), ("p50", qa.p50, qb.p50), ("p95", qa.p95, qb.p95)] {
                if let (Some(a), Some(b)) = (a, b) {
                    checked += 1;
                    let drifted = (b - a).abs() > o.quantile_rel_tol * a.abs().max(b.abs()) + o.quantile_abs_tol;
                    if drifted {
                        drifts.push(QuantileDrift {
                            variant: variant.clone(),
                            thrust_n: la.thrust_n,
                            margin: name.clone(),
                            quantile: q.into(),
                            baseline: a,
                            current: b,
                            drifted,
                        });
                    }
                }
            }
        }
    }
    let n_tests = tests.len();
    Ok(Comparison {
        campaign: ma.campaign.name.clone(),
        hash: ma.campaign.hash.clone(),
        alpha: o.alpha,
        tests: n_tests,
        significant: tests.into_iter().filter(|t| t.significant).collect(),
        drifts,
        quantiles_checked: checked,
    })
}

/// A readable table of what changed.
pub fn table(c: &Comparison, o: &Options) -> String {
    let mut s = format!(
        "campaign {} ({}): {} proportion tests (Holm–Bonferroni, family-wise α = {}), {} margin quantiles (tolerance {}% + {})\n",
        c.campaign,
        crate::run::runner::short_hash(&c.hash),
        c.tests,
        c.alpha,
        c.quantiles_checked,
        100.0 * o.quantile_rel_tol,
        o.quantile_abs_tol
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
    if !c.drifts.is_empty() {
        s += &format!(
            "{:>8}  {:<24} {:<5} {:>14} {:>14} {:>9}\n",
            "thrust_n", "margin", "q", "baseline", "current", "change"
        );
        for d in &c.drifts {
            s += &format!(
                "{:>8}  {:<24} {:<5} {:>14.6} {:>14.6} {:>8.1}%\n",
                d.thrust_n,
                d.variant.as_ref().map_or(d.margin.clone(), |v| format!("{v}/{}", d.margin)),
                d.quantile,
                d.baseline,
                d.current,
                100.0 * (d.current - d.baseline) / d.baseline.abs().max(1e-300)
            );
        }
    }
    s
}
