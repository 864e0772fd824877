//! A first ranking of what drives each margin and risk, from a finished
//! campaign's runs, without new runs (`tcs campaign rank`).
//!
//! Per thrust level and dispersed input:
//! - Spearman's rank correlation of every margin with the input
//!   ([`crate::studies::sensitivity::spearman`]): monotone influence, whatever the
//!   scale;
//! - a logistic fit of each risk's occurrence (and of "any" counted risk)
//!   on all inputs together, each standardised to zero mean and unit
//!   spread over the level's runs, so that a coefficient is the change of
//!   the log-odds of the risk per standard deviation of the input. The fit
//!   is ridge-regularised (penalty ½·λ·Σβ², λ = 1, intercept free), so that
//!   a risk the inputs separate perfectly still gets finite coefficients
//!   (they are then shrunk, and their order is what counts). Solved by
//!   iteratively reweighted least squares (Newton's method on the penalised
//!   log-likelihood; nalgebra's Cholesky for the normal equations).
//!
//! Why written here: a logistic fit with a ridge penalty is twenty lines of
//! Newton iteration; the Rust crates that offer one (linfa) bring a
//! machine-learning framework for it.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use tcs_core::Risk;

use crate::design::spec::Campaign;
use crate::run::record::{Margin, RunRecord, Status};
use crate::run::runner::{SCHEMA_VERSION, TCS_VERSION};
use crate::studies::sensitivity::spearman;

/// The ridge penalty λ of the logistic fits (on standardised inputs).
pub const RIDGE: f64 = 1.0;

/// A logistic fit of one risk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogisticFit {
    /// Runs in which the risk occurred.
    pub occurred: u64,
    pub intercept: Option<f64>,
    /// Log-odds per standard deviation of each input.
    pub coefficients: BTreeMap<String, f64>,
    /// Inputs by decreasing |coefficient|.
    pub ranking: Vec<String>,
    /// Why there is no fit (the risk occurred in no run or in every run).
    pub note: Option<String>,
}

/// The rank correlations of one margin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarginRanks {
    /// Input → Spearman's ρ (null for a constant margin or input).
    pub spearman: BTreeMap<String, Option<f64>>,
    /// Inputs by decreasing |ρ|.
    pub ranking: Vec<String>,
}

/// One thrust level of `rank.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelRanks {
    /// The variant (absent in a campaign without variants): each variant's
    /// levels are ranked on their own runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    pub thrust_n: f64,
    /// Completed runs used.
    pub runs: u64,
    /// Runs left out (numerical failure, invalid sample).
    pub failed_runs: u64,
    pub margins: BTreeMap<String, MarginRanks>,
    /// Per risk name, and `any`.
    pub risks: BTreeMap<String, LogisticFit>,
}

/// `rank.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankReport {
    pub schema_version: u32,
    pub tcs_version: String,
    pub campaign: String,
    pub campaign_hash: String,
    pub inputs: Vec<String>,
    pub ridge_lambda: f64,
    pub counted_risks: Vec<String>,
    pub levels: Vec<LevelRanks>,
}

fn order_by_abs(m: &BTreeMap<String, f64>) -> Vec<String> {
    let mut v: Vec<(&String, f64)> = m.iter().map(|(k, x)| (k, *x)).collect();
    v.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()).then(a.0.cmp(b.0)));
    v.into_iter().map(|(k, _)| k.clone()).collect()
}

/// Ridge-regularised logistic regression of y ∈ {0, 1} on the columns of
/// `x` (standardised), with a free intercept. Returns (intercept,
/// coefficients) or why not.
pub fn logistic_fit(x: &[Vec<f64>], y: &[bool], lambda: f64) -> Result<(f64, Vec<f64>), String> {
    let n = y.len();
    let d = x.len();
    if n == 0 || x.iter().any(|c| c.len() != n) {
        return Err("no runs".into());
    }
    let k = y.iter().filter(|v| **v).count();
    if k == 0 || k == n {
        return Err(format!("occurred in {k} of {n} runs: nothing to fit"));
    }
    let design = DMatrix::from_fn(n, d + 1, |i, j| if j == 0 { 1.0 } else { x[j - 1][i] });
    let yv = DVector::from_fn(n, |i, _| f64::from(u8::from(y[i])));
    let mut beta = DVector::zeros(d + 1);
    beta[0] = (k as f64 / (n - k) as f64).ln();
    let pen = DVector::from_fn(d + 1, |j, _| if j == 0 { 0.0 } else { lambda });
    for _ in 0..100 {
        let eta = &design * &beta;
        let p = eta.map(|e| 1.0 / (1.0 + (-e).exp()));
        let w = p.map(|q| (q * (1.0 - q)).max(1e-12));
        let grad = design.transpose() * (&yv - &p) - pen.component_mul(&beta);
        // XᵀWX with the rows of X scaled by w (not an n × n diagonal).
        let mut wx = design.clone();
        for (i, mut row) in wx.row_iter_mut().enumerate() {
            row *= w[i];
        }
        let mut h = design.transpose() * wx;
        for j in 0..=d {
            h[(j, j)] += pen[j];
        }
        let chol = h.cholesky().ok_or("the fit's normal equations are singular")?;
        let step = chol.solve(&grad);
        beta += &step;
        if step.amax() < 1e-10 * (1.0 + beta.amax()) {
            return Ok((beta[0], beta.iter().skip(1).copied().collect()));
        }
    }
    Err("the logistic fit did not converge in 100 Newton steps".into())
}

/// Ranks the inputs of a campaign's completed runs.
pub fn rank(c: &Campaign, records: &[RunRecord]) -> RankReport {
    let inputs: Vec<String> = c.dims.iter().map(|d| d.path.clone()).collect();
    let mut levels = Vec::new();
    let level_keys: Vec<(Option<&str>, f64)> = (0..c.variant_count() as usize)
        .flat_map(|v| c.file.thrust_n.iter().map(move |t| (c.variant_name(v), *t)))
        .collect();
    for (variant, thrust) in level_keys {
        let at: Vec<&RunRecord> = records
            .iter()
            .filter(|r| r.thrust_n.to_bits() == thrust.to_bits() && r.variant.as_deref() == variant)
            .collect();
        let ok: Vec<&RunRecord> =
            at.iter().copied().filter(|r| r.status == Status::Ok && r.margins.is_some()).collect();
        let cols: Vec<Vec<f64>> =
            inputs.iter().map(|p| ok.iter().map(|r| r.values.get(p).copied().unwrap_or(f64::NAN)).collect()).collect();
        let mut margins = BTreeMap::new();
        for (k, name) in Margin::NAMES.iter().enumerate() {
            let m: Vec<f64> = ok.iter().map(|r| r.margins.expect("ok").as_array()[k]).collect();
            let rho: BTreeMap<String, Option<f64>> =
                inputs.iter().zip(&cols).map(|(p, x)| (p.clone(), spearman(x, &m))).collect();
            let known: BTreeMap<String, f64> = rho.iter().filter_map(|(k, v)| v.map(|v| (k.clone(), v))).collect();
            margins.insert(name.to_string(), MarginRanks { spearman: rho, ranking: order_by_abs(&known) });
        }
        // Standardised inputs for the fits.
        let z: Vec<Vec<f64>> = cols
            .iter()
            .map(|x| {
                let n = x.len().max(1) as f64;
                let mean = x.iter().sum::<f64>() / n;
                let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
                x.iter().map(|v| if sd > 0.0 { (v - mean) / sd } else { 0.0 }).collect()
            })
            .collect();
        let mut risks = BTreeMap::new();
        let mut targets: Vec<(String, Vec<bool>)> = Risk::ALL
            .iter()
            .map(|r| (r.name().to_string(), ok.iter().map(|x| x.risks.get(*r).is_some()).collect()))
            .collect();
        targets.push(("any".into(), ok.iter().map(|x| x.risks.any_in(c.counted)).collect()));
        for (name, y) in targets {
            let occurred = y.iter().filter(|v| **v).count() as u64;
            let fit = match logistic_fit(&z, &y, RIDGE) {
                Ok((b0, b)) => {
                    let coefficients: BTreeMap<String, f64> = inputs.iter().cloned().zip(b).collect();
                    let ranking = order_by_abs(&coefficients);
                    LogisticFit { occurred, intercept: Some(b0), coefficients, ranking, note: None }
                }
                Err(m) => LogisticFit {
                    occurred,
                    intercept: None,
                    coefficients: BTreeMap::new(),
                    ranking: Vec::new(),
                    note: Some(m),
                },
            };
            risks.insert(name, fit);
        }
        levels.push(LevelRanks {
            variant: variant.map(str::to_string),
            thrust_n: thrust,
            runs: ok.len() as u64,
            failed_runs: (at.len() - ok.len()) as u64,
            margins,
            risks,
        });
    }
    RankReport {
        schema_version: SCHEMA_VERSION,
        tcs_version: TCS_VERSION.into(),
        campaign: c.file.name.clone(),
        campaign_hash: c.hash.clone(),
        inputs,
        ridge_lambda: RIDGE,
        counted_risks: c.counted.names(),
        levels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Data drawn from a known logistic model, P(y) = σ(−1 + 2 z1 − 0.5 z2)
    /// with z3 irrelevant, 20 000 points: the fit with a negligible penalty
    /// recovers the coefficients to ±0.1 (their standard errors are about
    /// 0.03), ranks z1, z2, z3 in that order, and the ridge penalty shrinks
    /// them towards 0 without changing the order.
    #[test]
    fn logistic_fit_recovers_a_known_model() {
        let mut r = ChaCha8Rng::seed_from_u64(5);
        let n = 20_000;
        let x: Vec<Vec<f64>> = (0..3).map(|_| (0..n).map(|_| r.sample(rand_distr::StandardNormal)).collect()).collect();
        let y: Vec<bool> = (0..n)
            .map(|i| {
                let eta = -1.0 + 2.0 * x[0][i] - 0.5 * x[1][i];
                r.random::<f64>() < 1.0 / (1.0 + (-eta).exp())
            })
            .collect();
        let (b0, b) = logistic_fit(&x, &y, 1e-9).unwrap();
        println!("intercept {b0}, coefficients {b:?}");
        assert!((b0 + 1.0).abs() < 0.1 && (b[0] - 2.0).abs() < 0.1 && (b[1] + 0.5).abs() < 0.1 && b[2].abs() < 0.1);
        let (_, shrunk) = logistic_fit(&x, &y, 1000.0).unwrap();
        assert!(shrunk[0] < b[0] && shrunk[0] > shrunk[1].abs() && shrunk[1].abs() > shrunk[2].abs(), "{shrunk:?}");
        // Perfect separation: finite coefficients with the penalty.
        let sep: Vec<bool> = x[0].iter().map(|v| *v > 0.0).collect();
        let (_, s) = logistic_fit(&x, &sep, RIDGE).unwrap();
        assert!(s.iter().all(|v| v.is_finite()) && s[0] > 5.0 * s[1].abs().max(s[2].abs()), "{s:?}");
        assert!(logistic_fit(&x, &vec![false; n], RIDGE).unwrap_err().contains("occurred in 0 of 20000"));
    }
}
