//! Small failure probabilities: subset simulation (Au & Beck, 2001,
//! *Estimation of small failure probabilities in high dimensions by subset
//! simulation*, Probabilistic Engineering Mechanics 16), in standard normal
//! space.
//!
//! The problem is a performance function g(u) of independent standard normal
//! inputs u (a campaign's dispersions map to them through the
//! isoprobabilistic transform x = F⁻¹(Φ(u)) of each distribution); failure
//! is g(u) ≥ 0. Subset simulation writes P(g ≥ 0) as a product of
//! conditional probabilities of nested events F_i = {g ≥ b_i}, b_1 < b_2 <
//! … < 0, each adaptively set so that P(F_{i+1} | F_i) = p0:
//!
//! 1. N independent samples; b_1 is the (1 − p0) sample quantile of g.
//! 2. The p0·N samples above b_i seed as many Markov chains, each run for
//!    1/p0 states by a sampler that leaves the standard normal invariant
//!    (component-wise moves, [`Mcmc`]), a candidate kept only if it stays
//!    in F_i; this gives N samples distributed as u | F_i.
//! 3. Repeat until at least p0·N samples fail (g ≥ 0):
//!    P = p0^m · (failing fraction of the last level).
//!
//! The coefficient of variation follows Au & Beck's eq. (29): per level
//! δ_i² = (1 − p_i)/(N p_i) · (1 + γ_i), with γ_i from the correlation of
//! the failure indicators along the chains (γ_0 = 0 for the independent
//! first level), and δ² = Σ δ_i² (the levels' correlation left out, as
//! there). The reported interval is log-normal, P·exp(±1.96 σ) with
//! σ² = ln(1 + δ²): the estimator is a product of ratios, skewed for small
//! P.
//!
//! The chains are made by adaptive conditional sampling ([`Mcmc`]; the
//! modified Metropolis sampler is an option). Measured on a linear limit
//! state with exact P (tests below, N = 1000 per level, 100 seeds): the
//! estimate is unbiased within its spread, the interval covers the exact
//! value in 94 / 94 / 95 of 100 seeds at P = 1e-3 / 1e-5 / 1e-6 with 3 200
//! / 5 100 / 6 000 evaluations, and the estimated CoV is within 25% of the
//! observed one at 1e-6 and closer above. The levels' correlation, left
//! out of eq. (29), makes the estimated CoV somewhat optimistic from four
//! levels on; with the modified Metropolis sampler, whose chains are more
//! correlated, the coverage falls to 85 of 100.
//!
//! A second method, [`importance_sampling`], finds the most probable
//! failure point by FORM (the Hasofer–Lind–Rackwitz–Fiessler iteration)
//! and samples a unit normal centred there; it is sharp when the failure
//! domain is concentrated near one design point and loses efficiency when
//! it widens away from it (the parabolic test below), where subset
//! simulation does not care.
//!
//! Why written here: no Rust crate offers subset simulation (the
//! reliability toolkits that do are C++/Python/MATLAB); the algorithm is
//! short, and owning it keeps it deterministic: every sample's random
//! stream is keyed by (seed, level, chain), so the result is the same on
//! any number of threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Identifies one evaluation of g inside an estimate: (level, chain,
/// step) for subset simulation (level 0: (0, sample, 0)), ([`FORM_LEVEL`],
/// iteration, probe) for the design-point search and ([`IS_LEVEL`], 0,
/// sample) for importance sampling. The same options always ask for the
/// same keys with the same u, so a journal of (key, g) replays an
/// interrupted estimate exactly.
pub type Key = [u64; 3];

pub use crate::studies::EstimateError;

/// The `level` of the design-point search's keys.
pub const FORM_LEVEL: u64 = u64::MAX - 1;
/// The `level` of importance sampling's keys.
pub const IS_LEVEL: u64 = u64::MAX;

/// A performance function: g(u) ≥ 0 is failure. An `Err` stops the
/// estimate (the engine's evaluator returns one for a run that failed
/// numerically, naming it).
pub type LimitState<'a> = dyn Fn(&[f64], Key) -> Result<f64, EstimateError> + Sync + 'a;

/// The Markov chain sampler that populates each conditional level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mcmc {
    /// Au & Beck's modified Metropolis: per component a candidate
    /// u_j + s·w (s = `proposal_std`), accepted with the ratio of the
    /// standard normal densities; the candidate vector is then kept only if
    /// it stays in the level.
    ModifiedMetropolis,
    /// Papaioannou et al.'s adaptive conditional sampling (2015, *MCMC
    /// algorithms for subset simulation*, Probabilistic Engineering
    /// Mechanics 41): per component v_j = ρ_j u_j + σ_j w with
    /// σ_j = min(1, λ·ŝ_j) (ŝ_j the spread of the level's seeds along j) and
    /// ρ_j = √(1 − σ_j²), a move that leaves the standard normal invariant
    /// without an acceptance test; the candidate is kept if it stays in the
    /// level. λ is adapted after every tenth of the chains towards an
    /// acceptance rate of 0.44 (their eq. 27) and carried to the next
    /// level. It mixes better than the modified Metropolis in many
    /// dimensions and on the engine.
    #[default]
    AdaptiveConditional,
}

/// Settings of a subset simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubsetOptions {
    /// Samples per level, N (a multiple of the number of chains p0·N).
    pub samples_per_level: usize,
    /// Conditional probability of each intermediate level.
    pub p0: f64,
    /// The sampler of the conditional levels.
    pub mcmc: Mcmc,
    /// Spread s of the modified Metropolis proposal; the starting scale λ
    /// of adaptive conditional sampling.
    pub proposal_std: f64,
    /// At most this many intermediate levels (then the last level's failing
    /// fraction is taken as it is, flagged `converged: false`).
    pub max_levels: usize,
    pub seed: u64,
}

impl Default for SubsetOptions {
    fn default() -> Self {
        Self { samples_per_level: 1000, p0: 0.1, mcmc: Mcmc::default(), proposal_std: 0.6, max_levels: 20, seed: 1 }
    }
}

impl SubsetOptions {
    /// Number of chains p0·N and their length 1/p0, checked.
    pub fn chains(&self) -> Result<(usize, usize), EstimateError> {
        let n = self.samples_per_level;
        if !(self.p0 > 0.0 && self.p0 < 1.0) {
            return Err(EstimateError::Settings(format!("p0 must be in (0, 1), got {}", tcs_core::Num(self.p0))));
        }
        let nc = (self.p0 * n as f64).round() as usize;
        if nc == 0 || n % nc != 0 || nc == n {
            return Err(EstimateError::Settings(format!(
                "samples_per_level = {n} must be a multiple of p0·N = {nc}, with at least 2 chain steps"
            )));
        }
        if !(self.proposal_std.is_finite() && self.proposal_std > 0.0) {
            return Err(EstimateError::Settings(format!(
                "proposal_std must be > 0, got {}",
                tcs_core::Num(self.proposal_std)
            )));
        }
        if self.max_levels == 0 {
            return Err(EstimateError::Settings("max_levels must be at least 1".into()));
        }
        Ok((nc, n / nc))
    }
}

/// One level. A value that is not a number (the CoV of a level with no
/// failing sample) is written as null, and read back as NaN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetLevel {
    /// b_i: the level of g that defines F_i (0 for the failure level).
    #[serde(deserialize_with = "f64_or_nan")]
    pub threshold: f64,
    /// P(F_i | F_{i−1}) as estimated (p0 for the intermediate levels).
    #[serde(deserialize_with = "f64_or_nan")]
    pub conditional_probability: f64,
    /// Correlation factor γ_i of the chains (0 at the first level).
    #[serde(deserialize_with = "f64_or_nan")]
    pub gamma: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub cov: f64,
    /// Fraction of the chain moves that stayed in the previous level (the
    /// moves that made this level's samples; 1 at the first level).
    #[serde(deserialize_with = "f64_or_nan")]
    pub acceptance: f64,
}

/// A number, or null (serde_json's writing of a NaN) as NaN.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A failure sample: its key, standard normal coordinates and g.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureSample {
    pub key: Key,
    pub u: Vec<f64>,
    pub g: f64,
}

/// The estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetResult {
    pub probability: f64,
    pub cov: f64,
    /// Log-normal 95% interval.
    pub ci95: [f64; 2],
    /// The intermediate levels, then the failure level (threshold 0).
    pub levels: Vec<SubsetLevel>,
    /// Evaluations of g.
    pub evaluations: u64,
    /// False when `max_levels` was reached before p0·N samples failed, or
    /// the thresholds stopped moving.
    pub converged: bool,
    /// The thresholds stopped moving ([`stalled`]): the levels ended there,
    /// within the budget, and only P(g ≥ the last threshold) bounds P.
    pub stalled: bool,
    pub failures: Vec<FailureSample>,
}

/// Subset simulation has stalled when its last two intermediate levels
/// together closed less than 1% of the gap to failure: thresholds b_{i−2},
/// b_{i−1}, b_i with b_i − b_{i−2} < 0.01·(0 − b_{i−2}). A performance that
/// saturates below its failure value (a swing that physics caps, a margin
/// pre-empted by another risk) does that; more levels would spend runs
/// without coming nearer, and the rule of three on their strongly
/// correlated samples would claim a bound they cannot support.
pub fn stalled(levels: &[SubsetLevel]) -> bool {
    let n = levels.len();
    if n < 3 {
        return false;
    }
    let (a, c) = (levels[n - 3].threshold, levels[n - 1].threshold);
    a < 0.0 && c - a < 0.01 * -a
}

/// A sample: key, standard normal coordinates and g.
#[derive(Clone)]
struct Sample {
    key: Key,
    u: Vec<f64>,
    g: f64,
}

fn rng(seed: u64, level: u64, chain: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[0..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&level.to_le_bytes());
    key[16..24].copy_from_slice(&chain.to_le_bytes());
    key[24..32].copy_from_slice(b"subset01");
    ChaCha8Rng::from_seed(key)
}

/// Au & Beck's γ for chains of failure indicators (each chain a row), with
/// p the fraction of ones.
fn gamma(ind: &[Vec<bool>], p: f64) -> f64 {
    let nc = ind.len();
    let ns = ind.first().map_or(0, Vec::len);
    let r0 = p * (1.0 - p);
    if r0 <= 0.0 || ns < 2 {
        return 0.0;
    }
    let n = (nc * ns) as f64;
    let mut g = 0.0;
    for k in 1..ns {
        let mut s = 0.0;
        for c in ind {
            for l in 0..ns - k {
                if c[l] && c[l + k] {
                    s += 1.0;
                }
            }
        }
        let rk = s / (n - (k * nc) as f64) - p * p;
        g += 2.0 * (1.0 - k as f64 / ns as f64) * rk / r0;
    }
    g.max(0.0)
}

fn cov_of(p: f64, n: usize, gamma: f64) -> f64 {
    if p <= 0.0 {
        return f64::INFINITY;
    }
    ((1.0 - p) / (n as f64 * p) * (1.0 + gamma)).sqrt()
}

/// Evaluates g on many points in parallel; the first error by position is
/// returned, so that the error too is the same on any thread count.
fn eval_all(g: &LimitState, points: Vec<(Key, Vec<f64>)>) -> Result<Vec<Sample>, EstimateError> {
    let out: Vec<Result<Sample, EstimateError>> =
        points.into_par_iter().map(|(key, u)| g(&u, key).map(|v| Sample { key, u, g: v })).collect();
    out.into_iter().collect()
}

/// A chain's states, evaluations and accepted moves.
type Chain = (Vec<Sample>, u64, u64);

/// One chain from `seed`, conditional on g > b: `ns` states (the seed
/// first). Returns the chain, the evaluations and the accepted moves.
#[allow(clippy::too_many_arguments)]
fn chain(
    g: &LimitState,
    o: &SubsetOptions,
    level: u64,
    ci: u64,
    seed: Sample,
    ns: usize,
    b: f64,
    acs: Option<(&[f64], &[f64])>,
) -> Result<Chain, EstimateError> {
    let mut r = rng(o.seed, level, ci);
    let mut out = vec![seed];
    let (mut evals, mut accepted) = (0u64, 0u64);
    for step in 1..ns {
        let cur = out.last().expect("seeded").clone();
        let mut cand = cur.u.clone();
        let mut moved = false;
        match acs {
            None => {
                for (j, x) in cand.iter_mut().enumerate() {
                    let w: f64 = r.sample(StandardNormal);
                    let xi = cur.u[j] + o.proposal_std * w;
                    let ratio = (-0.5 * (xi * xi - cur.u[j] * cur.u[j])).exp();
                    if r.random::<f64>() < ratio.min(1.0) {
                        *x = xi;
                        moved = true;
                    }
                }
            }
            Some((rho, sigma)) => {
                for (j, x) in cand.iter_mut().enumerate() {
                    let w: f64 = r.sample(StandardNormal);
                    *x = rho[j] * cur.u[j] + sigma[j] * w;
                }
                moved = true;
            }
        }
        let key = [level, ci, step as u64];
        let next = if moved {
            evals += 1;
            let gv = g(&cand, key)?;
            if gv > b {
                accepted += 1;
                Sample { key, u: cand, g: gv }
            } else {
                cur
            }
        } else {
            cur
        };
        out.push(next);
    }
    Ok((out, evals, accepted))
}

/// Estimates P(g(u) ≥ 0) for u standard normal in `dim` dimensions.
#[expect(
    clippy::too_many_lines,
    reason = "subset simulation's level loop with its seeds, chains and stopping rule in one place"
)]
pub fn subset_simulation(dim: usize, g: &LimitState, o: &SubsetOptions) -> Result<SubsetResult, EstimateError> {
    let (nc, ns) = o.chains()?;
    let n = o.samples_per_level;
    // Level 0: independent samples, one stream per sample.
    let points = (0..n)
        .map(|k| {
            let mut r = rng(o.seed, 0, k as u64);
            let u: Vec<f64> = (0..dim).map(|_| r.sample(StandardNormal)).collect();
            ([0, k as u64, 0], u)
        })
        .collect();
    let mut chains: Vec<Vec<Sample>> = eval_all(g, points)?.into_iter().map(|s| vec![s]).collect();
    let mut evaluations = n as u64;
    let mut levels = Vec::new();
    let mut p = 1.0_f64;
    let mut cov2 = 0.0_f64;
    let mut lambda = o.proposal_std;
    let mut acceptance = 1.0;
    for level in 0..=o.max_levels {
        let all: Vec<&Sample> = chains.iter().flatten().collect();
        let failing = all.iter().filter(|s| s.g >= 0.0).count();
        // The correlation of this level's samples (chains of length ns
        // after the first level).
        let gamma_for = |b: f64| if level == 0 { 0.0 } else { gamma(&indicators(&chains, b), frac(&chains, b)) };
        let stuck = failing < nc && stalled(&levels);
        if failing >= nc || level == o.max_levels || stuck {
            let pf = failing as f64 / n as f64;
            let gm = gamma_for(0.0);
            let c = cov_of(pf, n, gm);
            levels.push(SubsetLevel { threshold: 0.0, conditional_probability: pf, gamma: gm, cov: c, acceptance });
            p *= pf;
            cov2 += c * c;
            let failures = all
                .iter()
                .filter(|s| s.g >= 0.0)
                .map(|s| FailureSample { key: s.key, u: s.u.clone(), g: s.g })
                .collect();
            let sigma = (1.0 + cov2).ln().sqrt();
            return Ok(SubsetResult {
                probability: p,
                cov: cov2.sqrt(),
                ci95: [p * (-1.96 * sigma).exp(), p * (1.96 * sigma).exp()],
                levels,
                evaluations,
                converged: failing >= nc,
                stalled: stuck,
                failures,
            });
        }
        // The next threshold: half-way between the nc-th and (nc+1)-th
        // largest g, so that exactly nc samples lie above it (ties at the
        // threshold are kept out of the level: g > b).
        let mut order: Vec<usize> = (0..all.len()).collect();
        order.sort_by(|&a, &b| all[b].g.total_cmp(&all[a].g).then(a.cmp(&b)));
        let b = 0.5 * (all[order[nc - 1]].g + all[order[nc]].g);
        if !b.is_finite() {
            return Err(EstimateError::Stopped(format!(
                "the intermediate threshold is not finite ({b}): g returned a non-finite value"
            )));
        }
        let pi = frac(&chains, b);
        let gm = gamma_for(b);
        let c = cov_of(pi, n, gm);
        levels.push(SubsetLevel { threshold: b, conditional_probability: pi, gamma: gm, cov: c, acceptance });
        p *= pi;
        cov2 += c * c;
        let mut seeds: Vec<Sample> = order[..nc].iter().map(|&i| all[i].clone()).collect();
        // Seeds in a keyed random order: the adaptation must not see them
        // sorted by g.
        let next_level = level as u64 + 1;
        let mut r = rng(o.seed, next_level, u64::MAX);
        for i in (1..seeds.len()).rev() {
            seeds.swap(i, r.random_range(0..=i));
        }
        let (next, evals, acc) = match o.mcmc {
            Mcmc::ModifiedMetropolis => {
                let res: Vec<Result<Chain, EstimateError>> = seeds
                    .into_par_iter()
                    .enumerate()
                    .map(|(ci, s)| chain(g, o, next_level, ci as u64, s, ns, b, None))
                    .collect();
                let mut out = Vec::with_capacity(nc);
                let (mut e, mut a) = (0, 0);
                for x in res {
                    let (c, ev, ac) = x?;
                    out.push(c);
                    e += ev;
                    a += ac;
                }
                (out, e, a)
            }
            Mcmc::AdaptiveConditional => {
                // The seeds' spread along each axis.
                let m = seeds.len() as f64;
                let spread: Vec<f64> = (0..dim)
                    .map(|j| {
                        if seeds.len() < 2 {
                            return 1.0;
                        }
                        let mean = seeds.iter().map(|s| s.u[j]).sum::<f64>() / m;
                        (seeds.iter().map(|s| (s.u[j] - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt()
                    })
                    .collect();
                let group = (nc / 10).max(1);
                let mut out = Vec::with_capacity(nc);
                let (mut e, mut a) = (0, 0);
                for (gi, chunk) in seeds.chunks(group).enumerate() {
                    let sigma: Vec<f64> = spread.iter().map(|s| (lambda * s).min(1.0)).collect();
                    let rho: Vec<f64> = sigma.iter().map(|s| (1.0 - s * s).sqrt()).collect();
                    let first = gi * group;
                    let res: Vec<Result<Chain, EstimateError>> = chunk
                        .par_iter()
                        .enumerate()
                        .map(|(k, s)| {
                            chain(g, o, next_level, (first + k) as u64, s.clone(), ns, b, Some((&rho, &sigma)))
                        })
                        .collect();
                    let (mut ge, mut ga) = (0u64, 0u64);
                    for x in res {
                        let (c, ev, ac) = x?;
                        out.push(c);
                        ge += ev;
                        ga += ac;
                    }
                    e += ge;
                    a += ga;
                    let rate = if ge > 0 { ga as f64 / ge as f64 } else { 0.0 };
                    lambda = (lambda.ln() + (rate - 0.44) / ((gi + 1) as f64).sqrt()).exp();
                }
                (out, e, a)
            }
        };
        acceptance = if evals > 0 { acc as f64 / evals as f64 } else { 0.0 };
        evaluations += evals;
        chains = next;
    }
    unreachable!("the loop returns at max_levels")
}

fn indicators(chains: &[Vec<Sample>], b: f64) -> Vec<Vec<bool>> {
    chains.iter().map(|c| c.iter().map(|s| s.g >= b).collect()).collect()
}

fn frac(chains: &[Vec<Sample>], b: f64) -> f64 {
    let (mut k, mut n) = (0usize, 0usize);
    for c in chains {
        for s in c {
            n += 1;
            k += (s.g >= b) as usize;
        }
    }
    k as f64 / n as f64
}

/// The most probable failure point u* of g(u) ≥ 0 in standard normal space
/// (FORM: the point of the limit state g = 0 nearest to the origin) by the
/// Hasofer–Lind–Rackwitz–Fiessler iteration with central-difference
/// gradients of step `fd_step`; each step at most `max_step` long (a
/// trust region: a run's margin is far from linear away from its
/// threshold, and a long first step can land where an input saturates at
/// its bound and the gradient vanishes), and step-halved when it does not
/// bring g closer to 0. Converged when a step moves less than
/// tol·(1 + ‖u‖) and g is 0 to round-off or the limit state is bracketed
/// that closely. Returns (u*, β = ‖u*‖, evaluations).
pub fn design_point(
    dim: usize,
    g: &LimitState,
    max_iter: usize,
    fd_step: f64,
    max_step: f64,
    tol: f64,
) -> Result<(Vec<f64>, f64, u64), EstimateError> {
    if !(fd_step.is_finite() && fd_step > 0.0) {
        return Err(EstimateError::Settings(format!("fd_step must be > 0, got {}", tcs_core::Num(fd_step))));
    }
    if !(max_step.is_finite() && max_step > 0.0) {
        return Err(EstimateError::Settings(format!("max_step must be > 0, got {}", tcs_core::Num(max_step))));
    }
    let mut u = vec![0.0; dim];
    let mut evals = 0u64;
    let mut gu = g(&u, [FORM_LEVEL, 0, 0])?;
    evals += 1;
    if gu >= 0.0 {
        // The median point fails: the design point is the origin.
        return Ok((u, 0.0, evals));
    }
    let sub = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<f64>>();
    for it in 1..=max_iter as u64 {
        // G = −g: the HL-RF step for a limit state G ≤ 0 = failure. The
        // iterates stay on the safe side (g < 0): a run's performance is
        // flat (0) inside the failure domain of a risk that ends the run,
        // so a probe that fails gives no slope; that coordinate then takes
        // the one-sided difference from the safe side.
        let h = fd_step * (1.0 + norm(&u));
        let probes = (0..dim)
            .flat_map(|j| {
                let (mut a, mut b) = (u.clone(), u.clone());
                a[j] += h;
                b[j] -= h;
                [([FORM_LEVEL, it, 1 + 2 * j as u64], a), ([FORM_LEVEL, it, 2 + 2 * j as u64], b)]
            })
            .collect();
        let s = eval_all(g, probes)?;
        let grad: Vec<f64> = (0..dim)
            .map(|j| {
                let (ga, gb) = (s[2 * j].g, s[2 * j + 1].g);
                let dg = if ga >= 0.0 && gb < 0.0 {
                    (gu - gb) / h
                } else if gb >= 0.0 && ga < 0.0 {
                    (ga - gu) / h
                } else {
                    (ga - gb) / (2.0 * h)
                };
                -dg
            })
            .collect();
        evals += 2 * dim as u64;
        let n2: f64 = grad.iter().map(|x| x * x).sum();
        if !(n2.is_finite() && n2 > 0.0) {
            return Err(EstimateError::Stopped(format!(
                "the design-point search stopped: the gradient of g vanished or is not finite at u = {u:?} (g = {gu}); an input may sit at a bound of its distribution"
            )));
        }
        let gdotu: f64 = grad.iter().zip(&u).map(|(a, b)| a * b).sum();
        let c = (gdotu - (-gu)) / n2;
        let mut target: Vec<f64> = grad.iter().map(|x| c * x).collect();
        let len = norm(&sub(&target, &u));
        if len > max_step {
            let k = max_step / len;
            target = u.iter().zip(&target).map(|(a, b)| a + k * (b - a)).collect();
        }
        // Step-halving on |g| (the iteration can overshoot on curved g); a
        // step that lands in the failure domain is bisected back to the
        // limit state, keeping its safe end.
        let mut step = 1.0;
        let mut attempt = 0u64;
        let mut width = f64::INFINITY;
        let mut key = || {
            attempt += 1;
            [FORM_LEVEL, it, 2 * dim as u64 + attempt]
        };
        let (mut next, mut gn);
        loop {
            next = u.iter().zip(&target).map(|(a, b)| a + step * (b - a)).collect::<Vec<f64>>();
            gn = g(&next, key())?;
            evals += 1;
            if gn >= 0.0 {
                let (mut safe, mut gs, mut fail) = (u.clone(), gu, next.clone());
                for _ in 0..BISECTIONS {
                    let mid: Vec<f64> = safe.iter().zip(&fail).map(|(a, b)| 0.5 * (a + b)).collect();
                    let gm = g(&mid, key())?;
                    evals += 1;
                    if gm >= 0.0 {
                        fail = mid;
                    } else {
                        (safe, gs) = (mid, gm);
                    }
                }
                width = norm(&sub(&fail, &safe));
                (next, gn) = (safe, gs);
                break;
            }
            if gn.abs() <= gu.abs() + 1e-12 || step < 1e-3 {
                break;
            }
            step *= 0.5;
        }
        if !gn.is_finite() {
            return Err(EstimateError::Stopped(format!("g is not finite ({gn}) at u = {next:?}")));
        }
        let moved = norm(&sub(&next, &u));
        u = next;
        gu = gn;
        let tol = tol * (1.0 + norm(&u));
        if moved <= tol && (gu.abs() <= 1e-8 * (1.0 + gu.abs()) + 1e-10 || width <= tol) {
            let beta = norm(&u);
            return Ok((u, beta, evals));
        }
    }
    Err(EstimateError::Stopped(format!("no design point within {max_iter} iterations (last u = {u:?}, g = {gu})")))
}

/// Bisections of a design-point step that lands in the failure domain.
const BISECTIONS: usize = 12;

fn norm(u: &[f64]) -> f64 {
    u.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Settings of an importance-sampling estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportanceOptions {
    /// Samples around the design point.
    pub samples: usize,
    /// Iterations of the design-point search.
    pub max_iter: usize,
    /// Central-difference step of the design-point search (standard normal
    /// units, relative to 1 + ‖u‖).
    pub fd_step: f64,
    /// Longest step of the design-point search (standard normal units).
    pub max_step: f64,
    /// Convergence tolerance of the design-point search (standard normal
    /// units, relative to 1 + ‖u‖).
    pub tol: f64,
    pub seed: u64,
}

impl Default for ImportanceOptions {
    fn default() -> Self {
        Self { samples: 2000, max_iter: 100, fd_step: 1e-5, max_step: 1.0, tol: 1e-8, seed: 1 }
    }
}

/// An importance-sampling estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImportanceResult {
    pub probability: f64,
    pub cov: f64,
    /// Normal 95% interval, clipped at 0.
    pub ci95: [f64; 2],
    pub design_point: Vec<f64>,
    pub beta: f64,
    /// Evaluations of g, the design-point search included.
    pub evaluations: u64,
    /// The samples that failed, with their weights' g.
    pub failures: Vec<FailureSample>,
}

/// P(g(u) ≥ 0) by importance sampling around the design point: u = u* + z,
/// z standard normal, weight φ(u)/φ(z) = exp((‖z‖² − ‖u‖²)/2). Each
/// sample's stream is keyed by (seed, index).
pub fn importance_sampling(
    dim: usize,
    g: &LimitState,
    o: &ImportanceOptions,
) -> Result<ImportanceResult, EstimateError> {
    if o.samples < 2 {
        return Err(EstimateError::Settings(format!("needs at least 2 samples, got {}", o.samples)));
    }
    let (ustar, beta, e0) = design_point(dim, g, o.max_iter, o.fd_step, o.max_step, o.tol)?;
    let points = (0..o.samples)
        .map(|k| {
            let mut r = rng(o.seed, IS_LEVEL, k as u64);
            let z: Vec<f64> = (0..dim).map(|_| r.sample(StandardNormal)).collect();
            let u: Vec<f64> = z.iter().zip(&ustar).map(|(a, b)| a + b).collect();
            ([IS_LEVEL, 0, k as u64], u)
        })
        .collect();
    let s = eval_all(g, points)?;
    let terms: Vec<f64> = s
        .iter()
        .map(|x| {
            if x.g >= 0.0 {
                let z2: f64 = x.u.iter().zip(&ustar).map(|(a, b)| (a - b).powi(2)).sum();
                (0.5 * (z2 - x.u.iter().map(|v| v * v).sum::<f64>())).exp()
            } else {
                0.0
            }
        })
        .collect();
    let n = o.samples as f64;
    let p = terms.iter().sum::<f64>() / n;
    let var = terms.iter().map(|t| (t - p).powi(2)).sum::<f64>() / (n - 1.0);
    let se = (var / n).sqrt();
    let cov = if p > 0.0 { se / p } else { f64::INFINITY };
    let failures = s.into_iter().filter(|x| x.g >= 0.0).map(|x| FailureSample { key: x.key, u: x.u, g: x.g }).collect();
    Ok(ImportanceResult {
        probability: p,
        cov,
        ci95: [(p - 1.96 * se).max(0.0), p + 1.96 * se],
        design_point: ustar,
        beta,
        evaluations: e0 + o.samples as u64,
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::normal::normal_cdf;
    use std::f64::consts::PI;

    /// A plain function of u as a performance function.
    fn ok<F: Fn(&[f64]) -> f64 + Sync>(f: F) -> impl Fn(&[f64], Key) -> Result<f64, EstimateError> + Sync {
        move |u, _| Ok(f(u))
    }

    /// Runs `seeds` subset simulations and returns (mean estimate,
    /// how many intervals cover `exact`, mean estimated CoV, observed CoV
    /// of the estimates, mean evaluations).
    fn spread(
        g: &(dyn Fn(&[f64]) -> f64 + Sync),
        d: usize,
        n: usize,
        seeds: u64,
        exact: f64,
        mcmc: Mcmc,
    ) -> (f64, usize, f64, f64, u64) {
        let runs: Vec<SubsetResult> = (0..seeds)
            .map(|s| {
                let o = SubsetOptions { seed: 1000 + s, samples_per_level: n, mcmc, ..Default::default() };
                subset_simulation(d, &ok(g), &o).unwrap()
            })
            .collect();
        assert!(runs.iter().all(|r| r.converged));
        let covered = runs.iter().filter(|r| r.ci95[0] <= exact && exact <= r.ci95[1]).count();
        let ps: Vec<f64> = runs.iter().map(|r| r.probability).collect();
        let mean = ps.iter().sum::<f64>() / ps.len() as f64;
        let sd = (ps.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (ps.len() - 1) as f64).sqrt();
        let est = runs.iter().map(|r| r.cov).sum::<f64>() / runs.len() as f64;
        let evals = runs.iter().map(|r| r.evaluations).sum::<u64>() / runs.len() as u64;
        (mean, covered, est, sd / mean, evals)
    }

    /// A linear limit state in 6 standard normal dimensions,
    /// g = Σu/√6 − β ≥ 0, has P = Φ(−β) exactly. At β = 3.09, 4.26, 4.75
    /// (P ≈ 1e-3, 1e-5, 1e-6), over 100 seeds of N = 1000 per level with
    /// the default sampler (adaptive conditional): the mean estimate is
    /// within 3 of its standard errors of the exact value (no bias beyond
    /// the spread), the mean estimated CoV is within a factor 1.5 of the
    /// observed spread of the estimates (their standard deviation over
    /// their mean), and the exact value lies within the estimate's own 95%
    /// interval in at least 90 of the 100 seeds (measured: 94, 94, 95;
    /// CoV estimated 0.23 / 0.32 / 0.35 against 0.23 / 0.38 / 0.47
    /// observed; 3 200 / 5 100 / 6 000 evaluations).
    ///
    /// The modified Metropolis sampler (s = 0.6) is also unbiased here but
    /// its chains are more correlated, which the CoV formula, leaving out
    /// the correlation between levels, does not see: it covers in 85, 85,
    /// 85 of 100 (estimated CoV 0.25 / 0.33 / 0.37 against 0.32 / 0.47 /
    /// 0.55 observed). Asserted at ≥ 75 and a factor 1.6, to keep that
    /// measurement honest; it is why it is not the default.
    #[test]
    fn linear_limit_state_coverage_and_cov() {
        let d = 6;
        for (mcmc, min_cover, max_ratio) in [(Mcmc::AdaptiveConditional, 90, 1.5), (Mcmc::ModifiedMetropolis, 75, 1.6)]
        {
            for beta in [3.09, 3.719, 4.26, 4.75] {
                let exact = normal_cdf(-beta);
                let g = move |u: &[f64]| u.iter().sum::<f64>() / (d as f64).sqrt() - beta;
                let (mean, covered, est, obs, evals) = spread(&g, d, 1000, 100, exact, mcmc);
                println!(
                    "{mcmc:?} β = {beta}: exact {exact:.3e}, mean {mean:.3e}, covered {covered}/100, CoV estimated {est:.3} observed {obs:.3}, {evals} evaluations"
                );
                assert!(
                    ((mean - exact) / exact).abs() < 3.0 * obs / 10.0,
                    "{mcmc:?} β = {beta}: mean {mean} vs {exact}"
                );
                let ratio = est / obs;
                assert!(
                    (1.0 / max_ratio..=max_ratio).contains(&ratio),
                    "{mcmc:?} β = {beta}: CoV estimated {est} vs observed {obs}"
                );
                assert!(covered >= min_cover, "{mcmc:?} β = {beta}: covered {covered}/100");
            }
        }
    }

    /// The rare-event issue's performance target, on the observed spread of
    /// 200 estimates of the linear limit state (6 dimensions): P = 1e-4
    /// (β = 3.719) at CoV ≤ 0.3 in at most 5 000 evaluations and P = 1e-6
    /// (β = 4.753) at CoV ≤ 0.5 in at most 10 000, with the study default
    /// N = 1100 per level. Measured: CoV 0.289 in 4 609 evaluations and
    /// 0.43 in 6 584. (N = 1000 gives 0.32 in 4 200 at 1e-4; N = 1200
    /// gives 0.256 but 5 077 evaluations; p0 = 0.2 was no better per
    /// evaluation.)
    #[test]
    fn performance_target() {
        let d = 6;
        for (beta, max_cov, max_evals) in [(3.719, 0.3, 5000), (4.753, 0.5, 10_000)] {
            let exact = normal_cdf(-beta);
            let g = move |u: &[f64]| u.iter().sum::<f64>() / (d as f64).sqrt() - beta;
            let (mean, covered, est, obs, evals) = spread(&g, d, 1100, 200, exact, Mcmc::default());
            println!("β = {beta}: exact {exact:.3e}, mean {mean:.3e}, covered {covered}/200, CoV estimated {est:.3} observed {obs:.3}, {evals} evaluations");
            assert!(obs <= max_cov && evals <= max_evals, "β = {beta}: CoV {obs}, {evals} evaluations");
        }
    }

    /// Correlated inputs keep an exact probability: two normal fields with
    /// normal-score correlation ρ = 0.6 (the campaign's `correlation`
    /// block, applied as the studies apply it: x = L u, u independent) and
    /// failure when x1 + x2 ≥ c. x1 + x2 is N(0, 2 + 2ρ), so P =
    /// Φ(−c/√3.2); c = 3.719·√3.2 gives P = 1.0e-4 (independent inputs
    /// would give Φ(−c/√2) = 1.3e-6). Over 40 seeds of N = 1000 per level
    /// the mean estimate is within 3 of its standard errors of the exact
    /// value and the intervals cover it in at least 34 of 40 (measured:
    /// mean 1.093e-4, 35 of 40 covered, CoV estimated 0.28 against 0.35
    /// observed: the levels' correlation, as in the linear case).
    #[test]
    fn correlated_normals_keep_their_exact_probability() {
        use crate::design::correlation::{Correlation, CorrelationSpec};
        use crate::design::spec::{Dim, Distribution, NormalSpec, SamplerKind};
        let dims: Vec<Dim> = ["a", "b"]
            .iter()
            .map(|p| Dim {
                path: p.to_string(),
                dist: Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: None }),
            })
            .collect();
        let spec =
            CorrelationSpec { fields: vec!["a".into(), "b".into()], matrix: vec![vec![1.0, 0.6], vec![0.6, 1.0]] };
        let r = Correlation::new(&spec, &dims, SamplerKind::Random).unwrap();
        let c = 3.719 * 3.2_f64.sqrt();
        let exact = normal_cdf(-c / 3.2_f64.sqrt());
        let g = move |u: &[f64]| {
            let mut x = u.to_vec();
            r.correlate_normal(&mut x);
            x[0] + x[1] - c
        };
        let (mean, covered, est, obs, evals) = spread(&g, 2, 1000, 40, exact, Mcmc::default());
        println!("correlated: exact {exact:.3e}, mean {mean:.3e}, covered {covered}/40, CoV estimated {est:.3} observed {obs:.3}, {evals} evaluations");
        assert!(((mean - exact) / exact).abs() < 3.0 * obs / 40f64.sqrt(), "{mean} vs {exact}");
        assert!(covered >= 34, "covered {covered}/40");
    }

    /// A nonlinear limit state with an exact answer: outside the sphere
    /// ‖u‖² ≥ c in 4 dimensions, P = e^(−c/2)(1 + c/2) (the χ² survival
    /// function with 4 degrees of freedom). c = 30.4 gives P ≈ 4.1e-6; the
    /// failure domain surrounds the origin, so no single design point
    /// describes it. Over 40 seeds of N = 2000 per level the mean estimate is
    /// within 3 of its standard errors of the exact value, and the
    /// intervals cover it in at least 34 of 40 seeds (measured 38; the
    /// modified Metropolis sampler covered only about 70% here).
    #[test]
    fn spherical_limit_state() {
        let c = 30.4_f64;
        let exact = (-c / 2.0).exp() * (1.0 + c / 2.0);
        let g = move |u: &[f64]| u.iter().map(|x| x * x).sum::<f64>() - c;
        let (mean, covered, est, obs, evals) = spread(&g, 4, 2000, 40, exact, Mcmc::default());
        println!("sphere: exact {exact:.3e}, mean {mean:.3e}, covered {covered}/40, CoV estimated {est:.3} observed {obs:.3}, {evals} evaluations");
        assert!(((mean - exact) / exact).abs() < 3.0 * obs / 40f64.sqrt(), "{mean} vs {exact}");
        assert!(covered >= 34, "covered {covered}/40");
    }

    /// The four-branch series system of the reliability literature
    /// (Waarts 2000; Schöbi et al. 2017): failure when the smallest of
    /// 3 + 0.1(x1 − x2)² ∓ (x1 + x2)/√2 and ±(x1 − x2) + 6/√2 is ≤ 0,
    /// four failure regions around the origin. Published P = 4.460e-3
    /// (Monte Carlo with 10⁸ samples, Schöbi et al. 2017). Over 40 seeds of
    /// N = 2000 per level the mean estimate is within 3 of its standard
    /// errors of it, and the intervals cover it in at least 34 of 40.
    #[test]
    fn four_branch_series_system() {
        let g = |x: &[f64]| {
            let (a, b) = (x[0], x[1]);
            let s2 = std::f64::consts::SQRT_2;
            let f = [
                3.0 + 0.1 * (a - b).powi(2) - (a + b) / s2,
                3.0 + 0.1 * (a - b).powi(2) + (a + b) / s2,
                (a - b) + 6.0 / s2,
                (b - a) + 6.0 / s2,
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
            -f
        };
        let published = 4.460e-3;
        let (mean, covered, est, obs, evals) = spread(&g, 2, 2000, 40, published, Mcmc::default());
        println!("four-branch: published {published:.3e}, mean {mean:.3e}, covered {covered}/40, CoV estimated {est:.3} observed {obs:.3}, {evals} evaluations");
        assert!(((mean - published) / published).abs() < 3.0 * obs / 40f64.sqrt(), "{mean} vs {published}");
        assert!(covered >= 34, "covered {covered}/40");
    }

    /// P(u1 ≥ β − κ u2²) for standard normal u1, u2: a parabolic limit
    /// state, exact up to a 1-D quadrature, P = ∫ φ(t) Φ(κt² − β) dt
    /// (composite Simpson on [−12, 12], 4000 intervals: converged to 1e-12
    /// relative).
    fn parabola_exact(beta: f64, kappa: f64) -> f64 {
        let (a, b, m) = (-12.0_f64, 12.0_f64, 4000);
        let h = (b - a) / m as f64;
        let f = |t: f64| (-0.5 * t * t).exp() / (2.0 * PI).sqrt() * normal_cdf(kappa * t * t - beta);
        let mut s = f(a) + f(b);
        for i in 1..m {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(a + i as f64 * h);
        }
        s * h / 3.0
    }

    /// FORM finds the design point of the linear limit state exactly
    /// (β = 4.26 along the diagonal), and importance sampling around it
    /// estimates Φ(−β) to within its 95% interval, with a CoV below 0.05
    /// from 2000 samples (brute force would need 2e7 for that CoV).
    #[test]
    fn importance_sampling_linear() {
        let d = 6;
        let beta = 4.26;
        let g = move |u: &[f64]| u.iter().sum::<f64>() / (d as f64).sqrt() - beta;
        let r = importance_sampling(d, &ok(g), &ImportanceOptions { seed: 3, ..Default::default() }).unwrap();
        let exact = normal_cdf(-beta);
        println!("IS linear: {:.4e} (CoV {:.3}) vs {exact:.4e}, β {}", r.probability, r.cov, r.beta);
        assert!((r.beta - beta).abs() < 1e-6, "{}", r.beta);
        for x in &r.design_point {
            assert!((x - beta / (d as f64).sqrt()).abs() < 1e-6);
        }
        assert!(r.ci95[0] <= exact && exact <= r.ci95[1]);
        assert!(r.cov < 0.05, "{}", r.cov);
    }

    /// The parabolic limit state u1 ≥ 3.5 − 0.2 u2² (P = 1.201e-3 by
    /// quadrature; FORM's Φ(−β) with β = 3.5 would say 2.3e-4, 5× too
    /// small, as the failure domain widens away from the design point):
    /// over 20 seeds of 2000 samples (per level for subset simulation),
    /// the mean of each method is within 3 standard errors of the exact
    /// value, and the two methods' means agree within their combined 3
    /// standard errors.
    #[test]
    fn parabolic_limit_state_both_methods() {
        let (beta, kappa) = (3.5, 0.2);
        let exact = parabola_exact(beta, kappa);
        let g = move |u: &[f64]| u[0] + kappa * u[1] * u[1] - beta;
        let stats = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
            (m, sd / (v.len() as f64).sqrt())
        };
        let is: Vec<f64> = (0..20)
            .map(|s| {
                importance_sampling(2, &ok(g), &ImportanceOptions { seed: s, ..Default::default() })
                    .unwrap()
                    .probability
            })
            .collect();
        let ss: Vec<f64> = (0..20)
            .map(|s| {
                let o = SubsetOptions { seed: s, samples_per_level: 2000, ..Default::default() };
                subset_simulation(2, &ok(g), &o).unwrap().probability
            })
            .collect();
        let ((mi, ei), (ms, es)) = (stats(&is), stats(&ss));
        println!(
            "parabola: exact {exact:.4e}, IS {mi:.4e} ± {ei:.1e}, SuS {ms:.4e} ± {es:.1e}, FORM Φ(−β) {:.3e}",
            normal_cdf(-beta)
        );
        assert!((exact - 1.201e-3).abs() < 1e-6, "{exact}");
        assert!((mi - exact).abs() < 3.0 * ei, "IS {mi} vs {exact}");
        assert!((ms - exact).abs() < 3.0 * es, "SuS {ms} vs {exact}");
        assert!((mi - ms).abs() < 3.0 * (ei * ei + es * es).sqrt());
    }

    /// A performance that saturates below failure: g = −0.5 − 0.5·e^(−u₀)
    /// (u₀ ≥ 0; −1 below) never reaches 0, so P = 0 exactly. Its thresholds
    /// approach −0.5 ever more slowly: subset simulation stops once two
    /// levels close less than 1% of the gap (here, well inside 20 levels),
    /// says it stalled, and finds no failure. A limit state that keeps
    /// moving (u₀ − 3.5, P = Φ(−3.5) = 2.33e-4) is not stopped by the rule.
    #[test]
    fn a_saturating_performance_stalls_within_its_levels() {
        let g = |u: &[f64]| if u[0] > 0.0 { -0.5 - 0.5 * (-u[0]).exp() } else { -1.0 };
        let o = SubsetOptions { seed: 3, samples_per_level: 500, max_levels: 20, ..Default::default() };
        let r = subset_simulation(2, &ok(g), &o).unwrap();
        assert!(r.stalled && !r.converged, "{:?}", r.levels);
        assert_eq!(r.probability, 0.0);
        let n = r.levels.len();
        assert!(n < 20, "{n} levels: the budget of 20 was spent");
        assert!(stalled(&r.levels[..n - 1]) && !stalled(&r.levels[..n - 2]), "stopped at the first stalled level");
        let b: Vec<f64> = r.levels.iter().map(|l| l.threshold).collect();
        println!("stalled after {n} levels ({} evaluations): thresholds {b:?}", r.evaluations);
        assert!(b[..n - 1].iter().all(|t| *t < -0.5), "{b:?}");
        for seed in 0..5 {
            let moving = subset_simulation(2, &ok(|u: &[f64]| u[0] - 3.5), &SubsetOptions { seed, ..o }).unwrap();
            assert!(moving.converged && !moving.stalled, "seed {seed}: {:?}", moving.levels);
        }
    }

    #[test]
    fn same_result_on_any_thread_count() {
        let g = |u: &[f64]| u[0] + 0.5 * u[1] * u[1] - 4.0;
        let o = SubsetOptions { seed: 7, ..Default::default() };
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let a = one.install(|| subset_simulation(3, &ok(g), &o).unwrap());
        let b = two.install(|| subset_simulation(3, &ok(g), &o).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn options_are_checked() {
        let g = |u: &[f64]| u[0];
        for o in [
            SubsetOptions { p0: 0.0, ..Default::default() },
            SubsetOptions { samples_per_level: 1005, ..Default::default() },
            SubsetOptions { samples_per_level: 0, ..Default::default() },
            SubsetOptions { proposal_std: f64::NAN, ..Default::default() },
        ] {
            assert!(subset_simulation(2, &ok(g), &o).is_err(), "{o:?}");
        }
    }
}
