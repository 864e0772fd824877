//! Sampling: run index → thrust level and deviations, deterministically.
//!
//! Run `i` is thrust level `i / samples` and sample `j = i % samples`
//! (with `variants`: variant `i / (levels × samples)`, then thrust level and
//! sample of `i % (levels × samples)` the same way). Its
//! deviations are a pure function of (seed, j, and the draw key: the hash of
//! sampler, samples and dispersions): every thrust
//! level sees the same deviations (common random numbers, so thrust levels
//! compare on equal draws), variants of the base scenario keep their draws,
//! and no draw depends on thread order or on which other runs exist. Each sampler produces a point of the unit cube, which
//! the distributions' quantile functions map to values:
//!
//! - `random`: a ChaCha8 stream keyed by SHA-256(draw key, seed, j);
//! - `latin_hypercube`: stratum `π_k(j)` of dimension k plus a uniform offset
//!   from the run's stream, with `π_k` a keyed Feistel permutation of
//!   `0..samples` (cycle walking): no table, so memory does not grow with the
//!   number of samples;
//! - `sobol`: Sobol' point j (Gray-code order, Joe–Kuo `new-joe-kuo-6.21201`
//!   direction numbers, up to 21 dimensions) with a keyed random digital shift;
//! - `grid`: the full factorial of the `grid` axes, the last path fastest.

use rand::RngCore;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use sha2::{Digest, Sha256};
use tcs_core::Scenario;

use crate::design::normal::{normal_quantile, truncated_standard};
use crate::design::paths;
use crate::design::qmc::{sobol_directions, sobol_point, Permutation};
use crate::design::spec::{Campaign, Distribution, NormalSpec, SamplerKind};

pub(crate) fn key(parts: &[&[u8]]) -> [u8; 32] {
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize().into()
}

/// Maps u in (0, 1) to the distribution's value.
pub fn quantile(d: &Distribution, u: f64) -> f64 {
    match d {
        Distribution::Uniform([lo, hi]) => lo + u * (hi - lo),
        Distribution::LogUniform([lo, hi]) => (lo.ln() + u * (hi.ln() - lo.ln())).exp(),
        Distribution::Normal(NormalSpec { mean, std, truncate }) => match truncate {
            Some([lo, hi]) => {
                (mean + std * truncated_standard(u, (lo - mean) / std, (hi - mean) / std)).clamp(*lo, *hi)
            }
            None => mean + std * normal_quantile(u),
        },
        Distribution::Grid(v) => v[((u * v.len() as f64) as usize).min(v.len() - 1)],
        Distribution::Fixed(x) => *x,
    }
}

/// A run to make: its thrust level and the applied values.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    pub index: u64,
    /// The variant (0 without variants): its base scenario, never its draws.
    pub variant: usize,
    pub thrust_index: usize,
    pub thrust_n: f64,
    pub sample: u64,
    /// (path, value) for every dispersion, fixed ones included, in path order.
    pub values: Vec<(String, f64)>,
}

/// Turns run indices into [`RunSpec`]s and scenarios.
#[derive(Debug, Clone)]
pub struct Sampler<'a> {
    c: &'a Campaign,
    sobol: Vec<([u32; 32], u32)>,
    lhs: Vec<Permutation>,
}

/// A uniform in (0, 1) from 53 random bits, never 0 or 1.
fn unit(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
}

impl<'a> Sampler<'a> {
    /// The campaign's counted risks.
    pub fn counted(&self) -> tcs_core::RiskSet {
        self.c.counted
    }

    pub fn new(c: &'a Campaign) -> Self {
        let seed = c.file.seed.to_le_bytes();
        let mut sobol = Vec::new();
        let mut lhs = Vec::new();
        for k in 0..c.dims.len() {
            let kb = (k as u64).to_le_bytes();
            match c.file.sampler {
                SamplerKind::Sobol => {
                    let key = key(&[c.draw_key.as_bytes(), &seed, b"sobol-shift", &kb]);
                    sobol.push((sobol_directions(k), u32::from_le_bytes(key[0..4].try_into().unwrap())));
                }
                SamplerKind::LatinHypercube => {
                    lhs.push(Permutation::new(c.samples, key(&[c.draw_key.as_bytes(), &seed, b"lhs", &kb])));
                }
                _ => {}
            }
        }
        Self { c, sobol, lhs }
    }

    /// The point of the unit cube behind sample j.
    fn unit_point(&self, j: u64) -> Vec<f64> {
        let c = self.c;
        let d = c.dims.len();
        let mut rng =
            ChaCha8Rng::from_seed(key(&[c.draw_key.as_bytes(), &c.file.seed.to_le_bytes(), b"run", &j.to_le_bytes()]));
        match c.file.sampler {
            SamplerKind::Random => (0..d).map(|_| unit(rng.next_u64())).collect(),
            SamplerKind::LatinHypercube => {
                let n = c.samples as f64;
                self.lhs.iter().map(|p| (p.apply(j) as f64 + unit(rng.next_u64())) / n).collect()
            }
            SamplerKind::Sobol => self
                .sobol
                .iter()
                .map(|(dirs, shift)| (f64::from(sobol_point(dirs, j) ^ shift) + 0.5) / 4_294_967_296.0)
                .collect(),
            SamplerKind::Grid => {
                let mut u = vec![0.0; d];
                let mut rest = j;
                for k in (0..d).rev() {
                    let len = match &c.dims[k].dist {
                        Distribution::Grid(v) => v.len() as u64,
                        _ => 1,
                    };
                    u[k] = ((rest % len) as f64 + 0.5) / len as f64;
                    rest /= len;
                }
                u
            }
        }
    }

    /// Whether the campaign's runs stop at their first counted risk.
    pub fn stops_at_first_risk(&self) -> bool {
        self.c.file.stop_at_first_risk
    }

    /// The hash of the campaign whose runs this sampler makes.
    pub fn campaign_hash(&self) -> &str {
        &self.c.hash
    }

    pub fn run(&self, index: u64) -> RunSpec {
        let c = self.c;
        let (variant, thrust_index, sample) = c.layout(index);
        let mut u = self.unit_point(sample);
        if let Some(r) = &c.correlation {
            r.correlate_unit(&mut u);
        }
        let mut values: Vec<(String, f64)> =
            c.dims.iter().zip(&u).map(|(d, u)| (d.path.clone(), quantile(&d.dist, *u))).collect();
        values.extend(c.fixed.iter().cloned());
        values.sort_by(|a, b| a.0.cmp(&b.0));
        RunSpec { index, variant, thrust_index, thrust_n: c.file.thrust_n[thrust_index], sample, values }
    }

    /// The name of variant `v` (None without variants).
    pub fn variant_name(&self, v: usize) -> Option<String> {
        self.c.variant_name(v).map(str::to_string)
    }

    /// The scenario of a run: the base (its variant's overrides applied) with
    /// the thrust level and the values applied. A value that makes the
    /// scenario non-physical is an error naming the field.
    pub fn scenario(&self, spec: &RunSpec) -> Result<Scenario, InvalidSample> {
        let mut v: Value = self.c.variant_base(spec.variant).clone();
        v["thrust_n"] = Value::from(spec.thrust_n);
        for (path, x) in &spec.values {
            paths::set(&mut v, path, *x).map_err(|e| InvalidSample(e.to_string()))?;
        }
        let s: Scenario = serde_json::from_value(v).map_err(|e| InvalidSample(e.to_string()))?;
        s.validate().map_err(|e| InvalidSample(e.to_string()))?;
        Ok(s)
    }
}

/// A drawn sample that gives no valid scenario (a non-physical value):
/// recorded as that run's `invalid_sample`, its message the reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidSample(pub String);

impl tcs_core::Classified for InvalidSample {
    fn kind(&self) -> tcs_core::ErrorKind {
        tcs_core::ErrorKind::BadInput
    }
}

#[cfg(test)]
mod tests {

    /// A normal truncated far in its upper tail: mean 0, std 1 on [9, 10].
    /// Its median solves Φ̄(z) = (Φ̄(9) + Φ̄(10))/2; Φ̄(10) is 7e-5 of Φ̄(9),
    /// so z = Φ̄⁻¹(Φ̄(9)/2) = 9.0757 to 1e-4 (the tail is nearly
    /// exponential with rate ~9.1: median ≈ 9 + ln 2/9.1). The draws were all
    /// 10 before (Φ near 1 had lost its digits); the mirror case is exact.
    #[test]
    fn far_upper_tail_truncation_keeps_its_shape() {
        let d = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([9.0, 10.0]) });
        let m = quantile(&d, 0.5);
        let exact = -normal_quantile(0.5 * normal_cdf(-9.0));
        assert!((m - exact).abs() < 1e-4 && (m - 9.0757).abs() < 1e-3, "{m} vs {exact}");
        let lower = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([-10.0, -9.0]) });
        assert!((quantile(&lower, 0.5) + m).abs() < 1e-9);
        let us = [1e-6, 0.1, 0.5, 0.9, 1.0 - 1e-6];
        let xs: Vec<f64> = us.iter().map(|u| quantile(&d, *u)).collect();
        assert!(xs.windows(2).all(|w| w[0] < w[1]) && xs[0] >= 9.0 && xs[4] <= 10.0, "{xs:?}");
        // An interval with no probability in double precision is refused.
        assert!(standard_mass(40.0, 41.0) == 0.0 && standard_mass(9.0, 10.0) > 0.0);
    }

    use super::*;
    use crate::design::normal::*;
    use crate::design::qmc::SOBOL_MAX_DIMS;
    use proptest::prelude::*;

    /// Beyond 37.7σ every draw was NaN (the quantile's Halley step
    /// overflowed) and the NaN, written as null, left runs.jsonl unreadable.
    /// In logarithms: each draw lies in the interval, grows with u, and
    /// solves Q(x) = Q(a) − u(Q(a) − Q(b)) checked against the asymptotic
    /// series ln Q(x) = −x²/2 − ln(x√(2π)) + ln(1 − x⁻² + 3x⁻⁴ − 15x⁻⁶)
    /// (A&S 26.2.12; its next term, 105x⁻⁸, is 3e-11 at 38.4), which does not use
    /// the code's erfcx; its median with b = ∞ is near a + ln2/a (an
    /// exponential tail of rate ≈ a).
    #[test]
    fn tails_beyond_37_sigma_are_sampled_not_nan() {
        let series = |x: f64| {
            let x2 = x * x;
            -0.5 * x2 - (x * (2.0 * std::f64::consts::PI).sqrt()).ln()
                + (1.0 - 1.0 / x2 + 3.0 / (x2 * x2) - 15.0 / (x2 * x2 * x2)).ln()
        };
        for (a, b) in [(38.4, 39.0), (38.0, 40.0), (38.0, 1e308), (30.0, 31.0), (45.0, 1e5)] {
            let d = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([a, b]) });
            let us = [1e-9, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0 - 1e-9];
            let xs: Vec<f64> = us.iter().map(|u| quantile(&d, *u)).collect();
            assert!(xs.iter().all(|x| x.is_finite() && *x >= a && *x <= b), "[{a}, {b}]: {xs:?}");
            assert!(xs.windows(2).all(|w| w[0] < w[1]), "[{a}, {b}]: {xs:?}");
            let (la, lb) = (series(a), if b > 1e4 { f64::NEG_INFINITY } else { series(b) });
            for (u, x) in us.iter().zip(&xs) {
                // Q(x)/Q(a) = 1 − u(1 − Q(b)/Q(a)).
                let want = (-u * (1.0 - (lb - la).exp())).ln_1p();
                assert!(((series(*x) - la) - want).abs() < 1e-9, "[{a}, {b}] u {u}: {x}");
            }
            if b > 1e4 {
                let m = xs[3];
                assert!((m - a - std::f64::consts::LN_2 / a).abs() < 2.0 / (a * a * a), "median {m} at {a}");
            }
            // The mirror image below the mean.
            let lower = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([-b, -a]) });
            assert!((quantile(&lower, 0.5) + xs[3]).abs() <= 1e-12 * xs[3], "[{a}, {b}] mirrored");
        }
        // Scaled like the failing campaign: std 0.001 on [0.0384, 0.039].
        let d = Distribution::Normal(NormalSpec { mean: 0.0, std: 0.001, truncate: Some([0.0384, 0.039]) });
        let x = quantile(&d, 0.5);
        assert!(x > 0.0384 && x < 0.039, "{x}");
    }

    /// A sampled value written to runs.jsonl parses back to the same bits,
    /// so that the sample reruns exactly as a scenario file (without
    /// serde_json's `float_roundtrip` the value of nightly run 169 came
    /// back 1 ulp off, and that chaotic run changed its collision verdict).
    #[test]
    fn sampled_values_round_trip_through_json() {
        let mut xs = vec![-1.9163755819899961_f64, 0.1 + 0.2, 1e-300, -5.635125581989996];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        xs.extend(
            (0..10_000).map(|_| (rand::RngCore::next_u64(&mut rng) >> 11) as f64 / (1u64 << 53) as f64 * 20.0 - 10.0),
        );
        for x in xs {
            let back: f64 = serde_json::from_str(&serde_json::to_string(&x).unwrap()).unwrap();
            assert_eq!(x.to_bits(), back.to_bits(), "{x:?} came back as {back:?}");
        }
    }

    /// Φ(Φ⁻¹(p)) = p to near double precision, and known quantiles.
    #[test]
    fn normal_quantile_inverts_cdf() {
        for p in [1e-12, 1e-6, 0.001, 0.02425, 0.1, 0.3, 0.5, 0.7, 0.975, 0.999999] {
            let x = normal_quantile(p);
            assert!((normal_cdf(x) - p).abs() < 1e-15_f64.max(p * 1e-13), "p={p} x={x}");
        }
        assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-13);
        assert_eq!(normal_quantile(0.5), 0.0);
    }

    /// The first 2^m Sobol' points of every dimension hit each of the 2^m
    /// equal intervals exactly once (each one-dimensional projection is a
    /// (0, m, 1)-net), and dimensions 1–2 form a (0, m, 2)-net: 2^m points
    /// in 2^(m/2) × 2^(m/2) boxes, one each.
    #[test]
    fn sobol_stratification() {
        let m = 10;
        let n = 1u64 << m;
        for d in 0..SOBOL_MAX_DIMS {
            let dirs = sobol_directions(d);
            let mut seen = vec![false; n as usize];
            for j in 0..n {
                let cell = (sobol_point(&dirs, j) >> (32 - m)) as usize;
                assert!(!seen[cell], "dim {d}: cell {cell} twice");
                seen[cell] = true;
            }
        }
        let (da, db) = (sobol_directions(0), sobol_directions(1));
        let mut seen = vec![false; n as usize];
        for j in 0..n {
            let ca = (sobol_point(&da, j) >> (32 - m / 2)) as usize;
            let cb = (sobol_point(&db, j) >> (32 - m / 2)) as usize;
            let cell = (ca << (m / 2)) | cb;
            assert!(!seen[cell], "box {cell} twice");
            seen[cell] = true;
        }
    }

    /// The `correlation` block recovered from 100 000 draws of each
    /// sampler: three normal fields (σ 0.05, 0.2, 1) and one uniform, with
    /// normal-score correlations 0.6, −0.3, 0.2 and 0.5. The normals' sample
    /// correlations lie within 0.015 of the matrix (the standard error of a
    /// correlation estimate from 10⁵ pairs is (1 − ρ²)/√n ≤ 0.0032: 0.015
    /// is over 4.6 of them), their means and standard deviations within 1%
    /// of σ; the uniform stays in its bounds with mean ½ and correlates
    /// with its partner by (6/π)·asin(ρ/2) (Pearson of uniform values is
    /// Spearman of the scores; 0.483 for ρ = 0.5). Campaigns without the
    /// block draw what they drew before (their draw key is unchanged).
    #[test]
    fn correlated_draws_recover_their_matrix() {
        let text = |sampler: &str, block: bool| {
            format!(
                r#"{{"name": "c", "seed": 9, "samples": 100000, "thrust_n": [1], "sampler": "{sampler}",
                  "dispersions": {{"deviation.rel_velocity_m_s.x": {{"normal": {{"mean": 0, "std": 0.05}}}},
                                   "deviation.rel_velocity_m_s.y": {{"normal": {{"mean": 0.1, "std": 0.2}}}},
                                   "deviation.target_rate_deg_s.z": {{"normal": {{"mean": 1, "std": 1}}}},
                                   "deviation.tug_rate_deg_s.x": {{"uniform": [2, 4]}}}}{}}}"#,
                if block {
                    r#", "correlation": {"fields": ["deviation.rel_velocity_m_s.x", "deviation.rel_velocity_m_s.y",
                        "deviation.target_rate_deg_s.z", "deviation.tug_rate_deg_s.x"],
                        "matrix": [[1, 0.6, -0.3, 0], [0.6, 1, 0.2, 0], [-0.3, 0.2, 1, 0.5], [0, 0, 0.5, 1]]}"#
                } else {
                    ""
                }
            )
        };
        let r = [[1.0, 0.6, -0.3, 0.0], [0.6, 1.0, 0.2, 0.0], [-0.3, 0.2, 1.0, 0.5], [0.0, 0.0, 0.5, 1.0]];
        for sampler in ["random", "latin_hypercube", "sobol"] {
            let c = Campaign::new(serde_json::from_str(&text(sampler, true)).unwrap()).unwrap();
            let plain = Campaign::new(serde_json::from_str(&text(sampler, false)).unwrap()).unwrap();
            assert_ne!(c.draw_key, plain.draw_key);
            let s = Sampler::new(&c);
            let paths = [
                "deviation.rel_velocity_m_s.x",
                "deviation.rel_velocity_m_s.y",
                "deviation.target_rate_deg_s.z",
                "deviation.tug_rate_deg_s.x",
            ];
            let n = c.samples;
            let x: Vec<[f64; 4]> = (0..n)
                .map(|j| {
                    let v = s.run(j).values;
                    let mut out = [0.0; 4];
                    for (k, p) in paths.iter().enumerate() {
                        out[k] = v.iter().find(|(q, _)| q == p).unwrap().1;
                    }
                    out
                })
                .collect();
            let mean = |k: usize| x.iter().map(|v| v[k]).sum::<f64>() / n as f64;
            let m: Vec<f64> = (0..4).map(mean).collect();
            let sd: Vec<f64> = (0..4)
                .map(|k| (x.iter().map(|v| (v[k] - m[k]).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt())
                .collect();
            let corr = |a: usize, b: usize| {
                x.iter().map(|v| (v[a] - m[a]) * (v[b] - m[b])).sum::<f64>() / ((n - 1) as f64 * sd[a] * sd[b])
            };
            for (k, (mu, sigma)) in [(0.0, 0.05), (0.1, 0.2), (1.0, 1.0)].into_iter().enumerate() {
                assert!(
                    (m[k] - mu).abs() < 0.01 * sigma && (sd[k] / sigma - 1.0).abs() < 0.01,
                    "{sampler} {k}: {} {}",
                    m[k],
                    sd[k]
                );
            }
            for (a, row) in r.iter().enumerate().take(3) {
                for (b, rab) in row.iter().enumerate().take(3).skip(a + 1) {
                    assert!((corr(a, b) - rab).abs() < 0.015, "{sampler} ({a}, {b}): {}", corr(a, b));
                }
            }
            assert!(x.iter().all(|v| (2.0..=4.0).contains(&v[3])) && (m[3] - 3.0).abs() < 0.01, "{sampler}: {}", m[3]);
            let spearman = 6.0 / std::f64::consts::PI * (0.25_f64).asin();
            assert!((corr(2, 3) - spearman).abs() < 0.015, "{sampler}: {} vs {spearman}", corr(2, 3));
            assert!(corr(0, 3).abs() < 0.015 && corr(1, 3).abs() < 0.015, "{sampler}");
        }
    }

    proptest! {
        /// The keyed permutation is a bijection of 0..n.
        #[test]
        fn permutation_is_bijection(n in 1u64..3000, seed in any::<u64>()) {
            let mut key = [0u8; 32];
            key[..8].copy_from_slice(&seed.to_le_bytes());
            let p = Permutation::new(n, key);
            let mut seen = vec![false; n as usize];
            for j in 0..n {
                let x = p.apply(j);
                prop_assert!(x < n);
                prop_assert!(!seen[x as usize]);
                seen[x as usize] = true;
            }
        }

        /// Quantiles stay inside their supports.
        #[test]
        fn quantiles_in_support(u in 1e-12f64..(1.0 - 1e-12)) {
            prop_assert!((0.0..=2.0).contains(&quantile(&Distribution::Uniform([0.0, 2.0]), u)));
            let t = Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: Some([-0.5, 2.0]) });
            let x = quantile(&t, u);
            prop_assert!((-0.5..=2.0).contains(&x));
            let l = quantile(&Distribution::LogUniform([0.1, 10.0]), u);
            prop_assert!((0.1..=10.0 + 1e-12).contains(&l));
        }
    }
}
