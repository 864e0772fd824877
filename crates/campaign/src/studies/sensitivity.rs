//! What drives a result: variance-based (Sobol') sensitivity indices and
//! rank correlations.
//!
//! - [`sobol_indices`]: first-order and total indices of f(x), x uniform on
//!   the unit cube, by Saltelli's sampling scheme (Saltelli et al. 2010,
//!   *Variance based sensitivity analysis of model output*, Computer
//!   Physics Communications 181): two N × d matrices A and B, and for each
//!   input i the matrix A_B^(i) = A with its column i from B; N(d + 2)
//!   evaluations. First order S_i = mean((f(B) − f̄)·(f(A_B^(i)) − f(A)))/V
//!   (Saltelli 2010, with f(B) centred), total S_Ti = mean((f(A) − f(A_B^(i)))²)/(2V)
//!   (Jansen 1999), V the variance of f over A and B together. A and B are
//!   the two halves of a digitally shifted Sobol' sequence in 2d dimensions
//!   (Joe–Kuo directions, as the campaign sampler), so the estimates
//!   converge faster than with independent draws; beyond 10 inputs (the
//!   shipped directions cover 21 dimensions) two independent Latin
//!   hypercubes. 95% intervals by a
//!   bootstrap over the rows (percentile method), with a keyed stream.
//! - [`spearman`]: Spearman's rank correlation (average ranks for ties),
//!   a first ranking of inputs from a finished campaign without new runs.
//!
//! Why written here: the estimators are a few lines each, and no Rust crate
//! offers them with this sampling scheme and deterministic bootstrap.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::design::qmc::{sobol_directions, sobol_point, Permutation, SOBOL_MAX_DIMS};
use crate::studies::EstimateError;

/// Sobol' indices of one output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SobolIndices {
    pub first: Vec<f64>,
    pub total: Vec<f64>,
    pub first_ci95: Vec<[f64; 2]>,
    pub total_ci95: Vec<[f64; 2]>,
    /// Var f over the 2N base points.
    pub variance: f64,
    pub evaluations: u64,
}

/// At most this many inputs.
pub const MAX_INPUTS: usize = 64;

fn key(seed: u64, what: &[u8; 8]) -> [u8; 32] {
    let mut k = [0u8; 32];
    k[0..8].copy_from_slice(&seed.to_le_bytes());
    k[8..16].copy_from_slice(what);
    k
}

/// The base matrices A and B (rows of the unit cube, open interval): the
/// two halves of a digitally shifted Sobol' sequence in 2d dimensions
/// while 2d ≤ 21 (the direction numbers shipped), else two independent
/// Latin hypercubes (a keyed permutation of the N strata per column and a
/// keyed uniform inside each), which converge at the Monte Carlo rate
/// with less spread.
fn base(d: usize, n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    if 2 * d > SOBOL_MAX_DIMS {
        let matrix = |m: u8| -> Vec<Vec<f64>> {
            let cols: Vec<Vec<f64>> = (0..d)
                .map(|k| {
                    // A full-width key per (matrix, column): permutations whose
                    // keys differ in a few bytes only come out correlated.
                    let kk = crate::design::sampling::key(&[
                        &seed.to_le_bytes(),
                        b"lhsbase",
                        &[m],
                        &(k as u64).to_le_bytes(),
                    ]);
                    let perm = Permutation::new(n as u64, kk);
                    let mut r = ChaCha8Rng::from_seed(kk);
                    (0..n)
                        .map(|j| (perm.apply(j as u64) as f64 + r.random::<f64>().clamp(1e-12, 1.0 - 1e-12)) / n as f64)
                        .collect()
                })
                .collect();
            (0..n).map(|j| (0..d).map(|k| cols[k][j]).collect()).collect()
        };
        return (matrix(0), matrix(1));
    }
    let mut r = ChaCha8Rng::from_seed(key(seed, b"sobolshf"));
    let dims: Vec<([u32; 32], u32)> = (0..2 * d).map(|k| (sobol_directions(k), r.random::<u32>())).collect();
    let point = |j: u64, k: usize| (f64::from(sobol_point(&dims[k].0, j) ^ dims[k].1) + 0.5) / 4_294_967_296.0;
    // Skip the sequence's first point (all zeros before the shift).
    let a = (0..n).map(|j| (0..d).map(|k| point(j as u64 + 1, k)).collect()).collect();
    let b = (0..n).map(|j| (0..d).map(|k| point(j as u64 + 1, d + k)).collect()).collect();
    (a, b)
}

/// First-order indices, total indices and the variance.
type Estimate = (Vec<f64>, Vec<f64>, f64);

/// The indices from the evaluations on a set of rows.
fn estimate(fa: &[f64], fb: &[f64], fab: &[Vec<f64>], rows: &[usize]) -> Estimate {
    let n = rows.len() as f64;
    let mean = rows.iter().map(|&j| fa[j] + fb[j]).sum::<f64>() / (2.0 * n);
    let var = rows.iter().map(|&j| (fa[j] - mean).powi(2) + (fb[j] - mean).powi(2)).sum::<f64>() / (2.0 * n - 1.0);
    // f(B) centred on the mean: the same expectation (E[f(A_B) − f(A)] = 0),
    // a far smaller spread for an output with a large mean (a distance of
    // ~100 m gave bootstrap intervals of ±7 on a first-order index).
    let first =
        fab.iter().map(|f| rows.iter().map(|&j| (fb[j] - mean) * (f[j] - fa[j])).sum::<f64>() / n / var).collect();
    let total =
        fab.iter().map(|f| rows.iter().map(|&j| (fa[j] - f[j]).powi(2)).sum::<f64>() / (2.0 * n) / var).collect();
    (first, total, var)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn check(d: usize, n: usize) -> Result<(), EstimateError> {
    if d == 0 || d > MAX_INPUTS {
        return Err(EstimateError::Settings(format!("needs 1 to {MAX_INPUTS} inputs, got {d}")));
    }
    if n < 2 {
        return Err(EstimateError::Settings(format!("needs at least 2 base points, got {n}")));
    }
    Ok(())
}

/// Saltelli's design on the unit cube: N(d + 2) points, in the order A (N
/// rows), B (N rows), then A_B^(i) (A with column i from B) for i = 1..d.
pub fn saltelli_points(d: usize, n: usize, seed: u64) -> Result<Vec<Vec<f64>>, EstimateError> {
    check(d, n)?;
    let (a, b) = base(d, n, seed);
    let mut out = Vec::with_capacity(n * (d + 2));
    out.extend(a.iter().cloned());
    out.extend(b.iter().cloned());
    for i in 0..d {
        for j in 0..n {
            let mut x = a[j].clone();
            x[i] = b[j][i];
            out.push(x);
        }
    }
    Ok(out)
}

/// The indices from the values of f on [`saltelli_points`] (same order),
/// with `bootstrap` resamples for the intervals.
pub fn sobol_from_values(
    d: usize,
    n: usize,
    values: &[f64],
    seed: u64,
    bootstrap: usize,
) -> Result<SobolIndices, EstimateError> {
    check(d, n)?;
    if values.len() != n * (d + 2) {
        return Err(EstimateError::Settings(format!("needs {} values, got {}", n * (d + 2), values.len())));
    }
    if let Some(x) = values.iter().find(|x| !x.is_finite()) {
        return Err(EstimateError::Stopped(format!("a value is not finite ({x})")));
    }
    let (fa, rest) = values.split_at(n);
    let (fb, rest) = rest.split_at(n);
    let fab: Vec<Vec<f64>> = rest.chunks(n).map(<[f64]>::to_vec).collect();
    let all: Vec<usize> = (0..n).collect();
    let (first, total, variance) = estimate(fa, fb, &fab, &all);
    if !(variance.is_finite() && variance > 0.0) {
        return Err(EstimateError::Stopped(format!("the output's variance is {variance}: no index is defined")));
    }
    let mut r = ChaCha8Rng::from_seed(key(seed, b"bootstrp"));
    let resamples: Vec<Vec<usize>> = (0..bootstrap).map(|_| (0..n).map(|_| r.random_range(0..n)).collect()).collect();
    let boots: Vec<Estimate> = resamples.par_iter().map(|rows| estimate(fa, fb, &fab, rows)).collect();
    let ci = |pick: &dyn Fn(&Estimate) -> f64| {
        let mut v: Vec<f64> = boots.iter().map(pick).filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return [f64::NAN, f64::NAN];
        }
        [percentile(&mut v, 0.025), percentile(&mut v, 0.975)]
    };
    let first_ci95 = (0..d).map(|i| ci(&|b| b.0[i])).collect();
    let total_ci95 = (0..d).map(|i| ci(&|b| b.1[i])).collect();
    Ok(SobolIndices { first, total, first_ci95, total_ci95, variance, evaluations: (n * (d + 2)) as u64 })
}

/// How far the indices of one output can be trusted: the weight of its
/// tails and how much the indices move between half the base points and
/// all of them. Saltelli's estimators are means of products of output
/// values; on a heavy-tailed output a few runs carry most of the
/// variance, the estimates converge slowly and the bootstrap over rows
/// understates their spread (the top 1% of runs of a tumbling angle's
/// maximum carry a third of its variance, and its first-order interval
/// at N = 512 excluded the value three independent estimators agree on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Robustness {
    /// Excess kurtosis of the output over the 2N base points (0 for a
    /// normal output, −1.2 for a uniform; above [`HEAVY_KURTOSIS`]
    /// heavy-tailed).
    pub excess_kurtosis: f64,
    /// The share of the output's variance (sum of squared deviations over
    /// the base points) carried by its most extreme 1% of runs (about 0.1
    /// for a normal output).
    pub top_1pct_share: f64,
    /// The largest change of any first-order or total index between the
    /// first N/2 base points and all N.
    pub half_sample_drift: f64,
    /// The base points (2N) the tail figures are over.
    pub base_points: usize,
}

/// Base points from which the top-1% share is read as a tail weight (at
/// least 4 runs in that 1%; below, one run is the whole top and its share
/// is large for any output).
pub const MIN_POINTS_FOR_SHARE: usize = 400;

/// Excess kurtosis above which an output is called heavy-tailed (a
/// Student t with 5 degrees of freedom has 6; the tumbling angle
/// ≈ 40).
pub const HEAVY_KURTOSIS: f64 = 10.0;
/// Variance share of the top 1% of runs above which an output is called
/// heavy-tailed (a normal output gives about 0.1).
pub const HEAVY_TOP_SHARE: f64 = 0.25;
/// Half-sample drift above which the indices are called unconverged.
pub const MAX_DRIFT: f64 = 0.1;

/// [`Robustness`] of the values of f on [`saltelli_points`] (same order
/// and checks as [`sobol_from_values`]), whose indices over all N base
/// points are `full`; `None` for a constant output.
pub fn robustness(d: usize, n: usize, values: &[f64], full: &SobolIndices) -> Option<Robustness> {
    if check(d, n).is_err() || values.len() != n * (d + 2) || values.iter().any(|x| !x.is_finite()) || n < 4 {
        return None;
    }
    let base = &values[..2 * n];
    let m = base.iter().sum::<f64>() / base.len() as f64;
    let dev2: Vec<f64> = base.iter().map(|x| (x - m).powi(2)).collect();
    let m2 = dev2.iter().sum::<f64>() / base.len() as f64;
    if m2.is_nan() || m2 <= 0.0 {
        return None;
    }
    let m4 = dev2.iter().map(|x| x * x).sum::<f64>() / base.len() as f64;
    let mut sorted = dev2.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let top = base.len().div_ceil(100);
    let top_1pct_share = sorted[..top].iter().sum::<f64>() / sorted.iter().sum::<f64>();
    let (fa, rest) = values.split_at(n);
    let (fb, rest) = rest.split_at(n);
    let fab: Vec<Vec<f64>> = rest.chunks(n).map(<[f64]>::to_vec).collect();
    let half: Vec<usize> = (0..n / 2).collect();
    let (f2, t2, _) = estimate(fa, fb, &fab, &half);
    let half_sample_drift = (full.first.iter().zip(&f2))
        .chain(full.total.iter().zip(&t2))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0_f64, f64::max);
    Some(Robustness { excess_kurtosis: m4 / (m2 * m2) - 3.0, top_1pct_share, half_sample_drift, base_points: 2 * n })
}

/// The values replaced by their ranks over all evaluations, scaled to
/// (0, 1) (rank/(n + 1), ties at their average rank): Sobol' indices of
/// the ranks say which inputs order the output, robust to its tails.
pub fn rank_transform(values: &[f64]) -> Vec<f64> {
    let n = values.len() as f64;
    ranks(values).into_iter().map(|r| r / (n + 1.0)).collect()
}

/// First-order and total Sobol' indices of `f` on the unit cube [0, 1]^d
/// with N base points and `bootstrap` resamples for the intervals.
pub fn sobol_indices(
    d: usize,
    n: usize,
    f: &(dyn Fn(&[f64]) -> f64 + Sync),
    seed: u64,
    bootstrap: usize,
) -> Result<SobolIndices, EstimateError> {
    let points = saltelli_points(d, n, seed)?;
    let values: Vec<f64> = points.par_iter().map(|x| f(x)).collect();
    sobol_from_values(d, n, &values, seed, bootstrap)
}

/// Ranks 1..=n, ties given their average rank.
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of two samples (the Pearson correlation of
/// their ranks); `None` for fewer than 2 pairs or a constant sample.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

#[cfg(test)]
mod tests {
    /// The diagnostics on outputs with known tails: a normal output
    /// (excess kurtosis 0 ± 0.3 at 2 × 4096 points, the top 1% carrying
    /// about 10% of its variance: E[z²; |z| > 2.576]/1 = 0.099), and a
    /// heavy-tailed one, exp(3z) (log-normal, kurtosis in the thousands),
    /// which both flag; the rank transform of that output has the excess
    /// kurtosis of a uniform, −1.2 (to 0.05).
    #[test]
    fn robustness_sees_heavy_tails() {
        use crate::design::normal::normal_quantile;
        let (d, n) = (2, 4096);
        let points = saltelli_points(d, n, 5).unwrap();
        let normal: Vec<f64> = points.iter().map(|x| normal_quantile(x[0]) + 0.5 * normal_quantile(x[1])).collect();
        let r = robustness(d, n, &normal, &sobol_from_values(d, n, &normal, 5, 0).unwrap()).unwrap();
        assert!(r.excess_kurtosis.abs() < 0.3, "{r:?}");
        assert!((r.top_1pct_share - 0.099).abs() < 0.03, "{r:?}");
        assert!(r.half_sample_drift < MAX_DRIFT, "{r:?}");
        let heavy: Vec<f64> =
            points.iter().map(|x| (3.0 * normal_quantile(x[0])).exp() + normal_quantile(x[1])).collect();
        let h = robustness(d, n, &heavy, &sobol_from_values(d, n, &heavy, 5, 0).unwrap()).unwrap();
        assert!(h.excess_kurtosis > HEAVY_KURTOSIS && h.top_1pct_share > HEAVY_TOP_SHARE, "{h:?}");
        let ranked = rank_transform(&heavy);
        let s = sobol_from_values(d, n, &ranked, 5, 0).unwrap();
        let k = robustness(d, n, &ranked, &s).unwrap();
        assert!((k.excess_kurtosis + 1.2).abs() < 0.05, "{k:?}");
        // Ranks keep the ordering: x0 still drives the ranked output.
        assert!(s.total[0] > s.total[1], "{s:?}");
    }

    use super::*;
    use std::f64::consts::PI;

    /// The Ishigami function f = sin x1 + 7 sin² x2 + 0.1 x3⁴ sin x1 on
    /// [−π, π]³ (Ishigami & Homma 1990) has the analytic indices
    /// S = (0.3139, 0.4424, 0) and S_T = (0.5576, 0.4424, 0.2437): at
    /// N = 10⁴ every estimate is within ±0.02, and each lies within its
    /// bootstrap interval.
    #[test]
    fn ishigami_indices() {
        let f = |u: &[f64]| {
            let x: Vec<f64> = u.iter().map(|v| PI * (2.0 * v - 1.0)).collect();
            x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
        };
        let r = sobol_indices(3, 10_000, &f, 11, 200).unwrap();
        let (s, st) = ([0.3139, 0.4424, 0.0], [0.5576, 0.4424, 0.2437]);
        println!("S {:?} {:?}\nST {:?} {:?}", r.first, r.first_ci95, r.total, r.total_ci95);
        for i in 0..3 {
            assert!((r.first[i] - s[i]).abs() < 0.02, "S{}: {} vs {}", i + 1, r.first[i], s[i]);
            assert!((r.total[i] - st[i]).abs() < 0.02, "ST{}: {} vs {}", i + 1, r.total[i], st[i]);
            assert!(r.first_ci95[i][0] <= r.first[i] && r.first[i] <= r.first_ci95[i][1]);
            assert!(r.total_ci95[i][0] <= r.total[i] && r.total[i] <= r.total_ci95[i][1]);
        }
        assert_eq!(r.evaluations, 50_000);
    }

    /// Beyond 10 inputs the base is two Latin hypercubes: Ishigami's three
    /// inputs plus nine that f ignores (d = 12) at N = 10⁴ give the same
    /// analytic indices to ±0.04 (measured over 20 seeds: unbiased, spread
    /// 0.004–0.013, so ±0.04 is 3 spreads), and the ignored inputs' total
    /// indices below 0.01 (exactly 0: f(A) = f(A_B) then). With column
    /// keys that differed in a few bytes only, the keyed permutations came
    /// out correlated and every index was 3–5% high (S_T1 0.581 ± 0.003).
    #[test]
    fn ishigami_with_many_inputs() {
        let f = |u: &[f64]| {
            let x: Vec<f64> = u.iter().take(3).map(|v| PI * (2.0 * v - 1.0)).collect();
            x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
        };
        let r = sobol_indices(12, 10_000, &f, 4, 0).unwrap();
        let (s, st) = ([0.3139, 0.4424, 0.0], [0.5576, 0.4424, 0.2437]);
        println!("S {:?}\nST {:?}", r.first, r.total);
        for i in 0..3 {
            assert!((r.first[i] - s[i]).abs() < 0.04, "S{}: {} vs {}", i + 1, r.first[i], s[i]);
            assert!((r.total[i] - st[i]).abs() < 0.04, "ST{}: {} vs {}", i + 1, r.total[i], st[i]);
        }
        for i in 3..12 {
            assert!(r.total[i].abs() < 0.01 && r.first[i].abs() < 0.04, "{i}: {} {}", r.first[i], r.total[i]);
        }
    }

    /// An additive linear function f = Σ c_i x_i of independent uniforms
    /// has S_i = S_Ti = c_i² / Σ c_j² (no interactions).
    #[test]
    fn additive_function_indices() {
        let c = [1.0, 2.0, 3.0];
        let f = move |u: &[f64]| u.iter().zip(c).map(|(x, ci)| ci * x).sum::<f64>();
        let r = sobol_indices(3, 4096, &f, 3, 0).unwrap();
        let sum: f64 = c.iter().map(|x| x * x).sum();
        for (i, ci) in c.iter().enumerate() {
            let exact = ci * ci / sum;
            assert!((r.first[i] - exact).abs() < 0.01 && (r.total[i] - exact).abs() < 0.01, "{i}: {r:?}");
        }
    }

    #[test]
    fn spearman_known_values() {
        // A monotone transform has rank correlation 1, its reverse −1.
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y: Vec<f64> = x.iter().map(|v: &f64| v.exp()).collect();
        assert_eq!(spearman(&x, &y), Some(1.0));
        let z: Vec<f64> = x.iter().map(|v| -v * v).collect();
        assert_eq!(spearman(&x, &z), Some(-1.0));
        // Without ties ρ = 1 − 6Σd²/(n(n²−1)): ranks (1,2,3,4,5) vs
        // (2,1,4,3,5), Σd² = 4, ρ = 1 − 24/120 = 0.8.
        let w = [2.0, 1.0, 4.0, 3.0, 5.0];
        assert!((spearman(&x, &w).unwrap() - 0.8).abs() < 1e-12);
        assert_eq!(spearman(&x, &[1.0; 5]), None);
        // Ties take the average rank: (1, 2.5, 2.5, 4).
        assert_eq!(ranks(&[0.0, 1.0, 1.0, 2.0]), vec![1.0, 2.5, 2.5, 4.0]);
    }

    #[test]
    fn deterministic_and_checked() {
        let f = |u: &[f64]| u[0] * u[1];
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let a = one.install(|| sobol_indices(2, 512, &f, 5, 50).unwrap());
        let b = sobol_indices(2, 512, &f, 5, 50).unwrap();
        assert_eq!(a, b);
        assert!(sobol_indices(0, 512, &f, 5, 0).is_err());
        assert!(sobol_indices(MAX_INPUTS + 1, 512, &f, 5, 0).is_err());
        assert!(sobol_indices(2, 1, &f, 5, 0).is_err());
        assert!(sobol_indices(2, 64, &|_: &[f64]| 1.0, 5, 0).is_err());
    }
}
