//! `risk_map.json` and `summary.json`, built from the run records.
//!
//! Probabilities are over the runs that completed (`n`); numerical failures
//! and invalid samples are counted apart, never silently dropped. Each
//! probability comes with a 95% Wilson score interval.

use serde::{Deserialize, Serialize};
use tcs_core::{Risk, RiskSet, Risks};

use crate::record::{RunRecord, Status, MARGIN_NAMES};
use crate::runner::{SCHEMA_VERSION, TCS_VERSION};
use crate::spec::{Axis, Campaign, SamplerKind};
use crate::stats::{quantile_sorted, wilson, Z95};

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiskStats {
    pub tether_slack: RiskStat,
    pub bridle_slack: RiskStat,
    pub collision: RiskStat,
    pub rupture: RiskStat,
    pub intertwist: RiskStat,
    pub attitude_loss: RiskStat,
    pub spin: RiskStat,
    pub any: RiskStat,
}

/// Counts of each risk in [`Risk::ALL`] order, then `any`.
type Counts = [u64; Risk::COUNT + 1];

impl RiskStats {
    fn new(counts: &Counts, n: u64) -> Self {
        let s = |i: usize| RiskStat::new(counts[i], n);
        Self {
            tether_slack: s(Risk::TetherSlack.index()),
            bridle_slack: s(Risk::BridleSlack.index()),
            collision: s(Risk::Collision.index()),
            rupture: s(Risk::Rupture.index()),
            intertwist: s(Risk::Intertwist.index()),
            attitude_loss: s(Risk::AttitudeLoss.index()),
            spin: s(Risk::Spin.index()),
            any: s(Risk::COUNT),
        }
    }

    pub fn get(&self, r: Risk) -> RiskStat {
        match r {
            Risk::TetherSlack => self.tether_slack,
            Risk::BridleSlack => self.bridle_slack,
            Risk::Collision => self.collision,
            Risk::Rupture => self.rupture,
            Risk::Intertwist => self.intertwist,
            Risk::AttitudeLoss => self.attitude_loss,
            Risk::Spin => self.spin,
        }
    }

    /// (name, stat) in report order, `any` last.
    pub fn entries(&self) -> [(&'static str, RiskStat); Risk::COUNT + 1] {
        let mut out = [("any", self.any); Risk::COUNT + 1];
        for r in Risk::ALL {
            out[r.index()] = (r.name(), self.get(r));
        }
        out
    }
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
    pub thrust_levels: Vec<ThrustLevel>,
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

/// Builds the risk map and the summary from records (any order).
pub fn build(c: &Campaign, records: impl IntoIterator<Item = RunRecord>) -> (RiskMap, Summary) {
    let ncells: usize = c.axes.iter().map(|a| a.edges.len() - 1).product::<usize>().max(1);
    let mut acc: Vec<Acc> = c
        .file
        .thrust_n
        .iter()
        .map(|_| Acc {
            runs: 0,
            n: 0,
            failures: 0,
            invalid: 0,
            counts: [0; Risk::COUNT + 1],
            cells: vec![(0, [0; Risk::COUNT + 1]); if c.axes.is_empty() { 0 } else { ncells }],
            outside: 0,
            margins: vec![Vec::new(); MARGIN_NAMES.len()],
            first: Default::default(),
            ends: Default::default(),
            steps: 0,
            rhs: 0,
        })
        .collect();
    for r in records {
        let level = (r.index / c.samples) as usize;
        let a = &mut acc[level];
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
                Cell { index, bounds, n: *n, risks: RiskStats::new(counts, *n) }
            })
            .collect();
        levels.push(ThrustLevel {
            thrust_n: *f,
            runs: a.runs,
            n: a.n,
            numerical_failures: a.failures,
            invalid_samples: a.invalid,
            risks: RiskStats::new(&a.counts, a.n),
            outside_map: a.outside,
            cells,
        });
        let margins = MARGIN_NAMES.iter().zip(a.margins).map(|(n, v)| (n.to_string(), MarginStats::new(v))).collect();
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
    let map = RiskMap {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.to_string(),
        campaign: info.clone(),
        risk_names: Risk::ALL.iter().map(|r| r.name().to_string()).collect(),
        risk_classes: Risk::ALL.iter().map(|r| (r.name().to_string(), r.class().name().to_string())).collect(),
        counted_risks: c.counted.names(),
        axes: c.axes.iter().map(|a| AxisOut { field: a.field.clone(), edges: a.edges.clone() }).collect(),
        thrust_levels: levels,
    };
    let summary = Summary {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.to_string(),
        campaign: info,
        thrust_levels: summary_levels,
    };
    (map, summary)
}

/// A readable table of a risk map that fits in 100 columns: one column per
/// thrust level (in blocks of [`TABLE_LEVELS`]), one row per risk and
/// `any`, each cell `p% [lo-hi]` (95% Wilson); first the completed runs
/// (the denominator) and, in parentheses, the failed ones.
pub fn table(map: &RiskMap) -> String {
    let mut out = String::new();
    for (b, block) in map.thrust_levels.chunks(TABLE_LEVELS).enumerate() {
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

/// Thrust levels per block of [`table`]: 13 + 4 × 21 = 97 columns.
pub const TABLE_LEVELS: usize = 4;

/// Reads records from a journal file, in file order, one line at a time
/// (memory does not grow with the number of runs).
pub fn records(path: &std::path::Path) -> std::io::Result<impl Iterator<Item = std::io::Result<RunRecord>>> {
    use std::io::BufRead;
    let file = std::fs::File::open(path)?;
    let p = path.to_path_buf();
    Ok(std::io::BufReader::new(file)
        .lines()
        .enumerate()
        .filter(|(_, l)| l.as_ref().map_or(true, |l| !l.trim().is_empty()))
        .map(move |(i, l)| {
            let l = l?;
            serde_json::from_str(&l).map_err(|e| std::io::Error::other(format!("{}:{}: {e}", p.display(), i + 1)))
        }))
}

/// Reads every record of a journal file into memory.
pub fn read_records(path: &std::path::Path) -> std::io::Result<Vec<RunRecord>> {
    records(path)?.collect()
}
