//! Statistics: binomial confidence intervals and quantiles, and the paired
//! comparison of two designs on the same runs (McNemar's exact test,
//! Newcombe's interval of a paired difference).

/// z of a two-sided 95% interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// Wilson score interval for k successes in n trials at confidence z.
/// Returns None for n = 0.
pub fn wilson(k: u64, n: u64, z: f64) -> Option<[f64; 2]> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let center = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    // At k = 0 (k = n) the bound is exactly 0 (1); the formula leaves rounding.
    let lo = if k == 0.0 { 0.0 } else { (center - half).max(0.0) };
    let hi = if k == n { 1.0 } else { (center + half).min(1.0) };
    Some([lo, hi])
}

/// Quantile of sorted data by linear interpolation between order statistics
/// (Hyndman & Fan type 7, numpy's default).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

fn ln_choose(n: u64, k: u64) -> f64 {
    libm::lgamma(n as f64 + 1.0) - libm::lgamma(k as f64 + 1.0) - libm::lgamma((n - k) as f64 + 1.0)
}

/// P(X ≤ k) for X ~ Binomial(n, p).
pub fn binomial_cdf(k: u64, n: u64, p: f64) -> f64 {
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return if k >= n { 1.0 } else { 0.0 };
    }
    let (lp, lq) = (p.ln(), (1.0 - p).ln());
    (0..=k.min(n)).map(|i| (ln_choose(n, i) + i as f64 * lp + (n - i) as f64 * lq).exp()).sum::<f64>().min(1.0)
}

/// One-sided Clopper–Pearson upper confidence bound on p after k successes
/// in n trials: the p with P(X ≤ k | p) = 1 − conf. For k = 0 this is
/// 1 − (1 − conf)^(1/n) exactly (1 − 0.05^(1/n) at 95%).
pub fn clopper_pearson_upper(k: u64, n: u64, conf: f64) -> f64 {
    let alpha = 1.0 - conf;
    if n == 0 || k >= n {
        return 1.0;
    }
    if k == 0 {
        return 1.0 - alpha.powf(1.0 / n as f64);
    }
    let (mut lo, mut hi) = (k as f64 / n as f64, 1.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if binomial_cdf(k, n, m) > alpha {
            lo = m;
        } else {
            hi = m;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    hi
}

/// Two-sided p-value of the pooled two-proportion z-test of k1/n1 against k2/n2.
pub fn two_proportion_p(k1: u64, n1: u64, k2: u64, n2: u64) -> f64 {
    if n1 == 0 || n2 == 0 {
        return 1.0;
    }
    let (p1, p2) = (k1 as f64 / n1 as f64, k2 as f64 / n2 as f64);
    let p = (k1 + k2) as f64 / (n1 + n2) as f64;
    let se = (p * (1.0 - p) * (1.0 / n1 as f64 + 1.0 / n2 as f64)).sqrt();
    if se == 0.0 {
        return 1.0;
    }
    libm::erfc(((p1 - p2) / se).abs() / std::f64::consts::SQRT_2)
}

/// Two-sided p-value of Fisher's exact test of k1/n1 against k2/n2: the
/// probability, with all margins fixed, of a table no more likely than the
/// one observed.
pub fn fisher_exact_p(k1: u64, n1: u64, k2: u64, n2: u64) -> f64 {
    let (n, c) = (n1 + n2, k1 + k2);
    if n == 0 {
        return 1.0;
    }
    let ln_p = |x: u64| ln_choose(n1, x) + ln_choose(n2, c - x) - ln_choose(n, c);
    let lo = c.saturating_sub(n2);
    let hi = c.min(n1);
    let observed = ln_p(k1);
    let mut p = 0.0;
    for x in lo..=hi {
        let lx = ln_p(x);
        if lx <= observed + 1e-7 {
            p += lx.exp();
        }
    }
    p.min(1.0)
}

/// The p-value of a change in a proportion: the z-test when every expected
/// count of the 2×2 table is at least 5, Fisher's exact test otherwise.
pub fn proportion_change_p(k1: u64, n1: u64, k2: u64, n2: u64) -> (f64, &'static str) {
    let (n, c) = ((n1 + n2) as f64, (k1 + k2) as f64);
    if n == 0.0 {
        return (1.0, "none");
    }
    let expected = [n1 as f64 * c / n, n1 as f64 * (n - c) / n, n2 as f64 * c / n, n2 as f64 * (n - c) / n];
    if expected.iter().all(|e| *e >= 5.0) {
        (two_proportion_p(k1, n1, k2, n2), "z")
    } else {
        (fisher_exact_p(k1, n1, k2, n2), "fisher")
    }
}

/// Two-sided p-value of McNemar's exact test: the discordant pairs of a
/// paired 2×2 table, `b` (first design only) and `c` (second design only),
/// under H₀ that either kind is equally likely: with m = b + c,
/// p = min(1, 2·Σ_{i ≤ min(b, c)} C(m, i)/2^m), and 1 when m = 0.
///
/// Up to m = [`MCNEMAR_DIRECT_MAX`] the terms are built upward from
/// 2^−m (a power of two, exact) by C(m, i)/C(m, i−1) = (m − i + 1)/i: small
/// tables come out exact (b = 10, c = 2 gives 158/4096 to the bit). Beyond,
/// 2^−m would underflow: the largest term (i = min(b, c)) is taken from
/// `lgamma` in log space and the others summed downward by the inverse
/// ratio, so m = 10⁶ is fine (relative error ~1e-9, that of lgamma's
/// ~1e7-sized logarithms).
pub fn mcnemar_exact_p(b: u64, c: u64) -> f64 {
    let m = b + c;
    let k = b.min(c);
    if m == 0 || 2 * k == m {
        return 1.0;
    }
    let sum = if m <= MCNEMAR_DIRECT_MAX {
        let mut term = 0.5f64.powi(m as i32);
        let mut sum = term;
        for i in 1..=k {
            term *= (m - i + 1) as f64 / i as f64;
            sum += term;
        }
        sum
    } else {
        let ln_top = ln_choose(m, k) - m as f64 * std::f64::consts::LN_2;
        let (mut sum, mut ratio) = (1.0f64, 1.0f64);
        let mut i = k;
        while i > 0 {
            ratio *= i as f64 / (m - i + 1) as f64;
            sum += ratio;
            if ratio < sum * 1e-17 {
                break;
            }
            i -= 1;
        }
        (ln_top + sum.ln()).exp()
    };
    (2.0 * sum).min(1.0)
}

/// The largest number of discordant pairs that [`mcnemar_exact_p`] sums
/// from 2^−m upward (2^−1000 is a normal double).
pub const MCNEMAR_DIRECT_MAX: u64 = 1000;

/// Newcombe's (1998) hybrid score interval ("method 10") of a paired
/// difference of proportions p₁ − p₂, from the paired 2×2 table: `both`
/// (a), `first_only` (b), `second_only` (c), `neither` (d), with
/// p₁ = (a + b)/n and p₂ = (a + c)/n. Each proportion's Wilson interval at
/// `z` is combined with the table's φ correlation:
/// δ = √((p₁ − l₁)² − 2φ(p₁ − l₁)(u₂ − p₂) + (u₂ − p₂)²),
/// ε = √((u₁ − p₁)² − 2φ(u₁ − p₁)(p₂ − l₂) + (p₂ − l₂)²),
/// interval [p₁ − p₂ − δ, p₁ − p₂ + ε]; φ = 0 where a margin is empty.
/// None for n = 0.
pub fn newcombe_paired_difference(
    both: u64,
    first_only: u64,
    second_only: u64,
    neither: u64,
    z: f64,
) -> Option<[f64; 2]> {
    let (a, b, c, d) = (both as f64, first_only as f64, second_only as f64, neither as f64);
    let n = both + first_only + second_only + neither;
    let [l1, u1] = wilson(both + first_only, n, z)?;
    let [l2, u2] = wilson(both + second_only, n, z)?;
    let nf = n as f64;
    let (p1, p2) = ((a + b) / nf, (a + c) / nf);
    let margins = (a + b) * (c + d) * (a + c) * (b + d);
    let phi = if margins > 0.0 { (a * d - b * c) / margins.sqrt() } else { 0.0 };
    let delta = ((p1 - l1).powi(2) - 2.0 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2).powi(2)).max(0.0).sqrt();
    let eps = ((u1 - p1).powi(2) - 2.0 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2).powi(2)).max(0.0).sqrt();
    let diff = p1 - p2;
    Some([(diff - delta).max(-1.0), (diff + eps).min(1.0)])
}

/// Holm–Bonferroni step-down: which of the p-values are significant at
/// family-wise level `alpha`.
pub fn holm(p: &[f64], alpha: f64) -> Vec<bool> {
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|a, b| p[*a].total_cmp(&p[*b]));
    let m = p.len();
    let mut out = vec![false; m];
    for (rank, &i) in idx.iter().enumerate() {
        if p[i] <= alpha / (m - rank) as f64 {
            out[i] = true;
        } else {
            break;
        }
    }
    out
}

/// Two-sided p-value of Wilcoxon's signed-rank test that the paired
/// differences `d` are symmetric about 0. Zero (and non-finite)
/// differences are dropped, Wilcoxon's convention; tied |d| share their
/// mid-rank. Exact up to [`SIGNED_RANK_EXACT_MAX`] non-zero differences
/// (the null distribution of W⁺ counted over the 2ⁿ sign patterns, on
/// doubled ranks so that mid-ranks stay integers), the normal
/// approximation with the tie-corrected variance and a continuity
/// correction above (Hollander & Wolfe, *Nonparametric Statistical
/// Methods*, §3.1). Written here: statrs has no signed-rank test.
pub fn signed_rank_p(d: &[f64]) -> f64 {
    let mut a: Vec<(f64, bool)> =
        d.iter().filter(|x| **x != 0.0 && x.is_finite()).map(|x| (x.abs(), *x > 0.0)).collect();
    let n = a.len();
    if n == 0 {
        return 1.0;
    }
    a.sort_by(|x, y| x.0.total_cmp(&y.0));
    // Doubled mid-ranks, and the tie groups' sizes.
    let mut r2 = vec![0usize; n];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && a[j + 1].0 == a[i].0 {
            j += 1;
        }
        r2[i..=j].iter_mut().for_each(|r| *r = i + j + 2);
        ties.push((j - i + 1) as f64);
        i = j + 1;
    }
    let w2: usize = (0..n).filter(|&k| a[k].1).map(|k| r2[k]).sum();
    let total2: usize = r2.iter().sum();
    let low = w2.min(total2 - w2);
    if n <= SIGNED_RANK_EXACT_MAX {
        let mut dist = vec![0.0f64; total2 + 1];
        dist[0] = 1.0;
        let mut top = 0;
        for &r in &r2 {
            for s in (0..=top).rev() {
                let v = dist[s];
                dist[s + r] += v;
            }
            top += r;
            dist[..=top].iter_mut().for_each(|x| *x *= 0.5);
        }
        return (2.0 * dist[..=low].iter().sum::<f64>()).min(1.0);
    }
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties.iter().map(|t| t * t * t - t).sum::<f64>() / 48.0;
    if var <= 0.0 {
        return 1.0;
    }
    let z = ((low as f64 / 2.0 - mean).abs() - 0.5).max(0.0) / var.sqrt();
    libm::erfc(z / std::f64::consts::SQRT_2).min(1.0)
}

/// Up to this many non-zero differences [`signed_rank_p`] is exact.
pub const SIGNED_RANK_EXACT_MAX: usize = 100;

#[cfg(test)]
mod tests {
    use super::*;

    /// The signed-rank test's exact null distribution by hand: n = 5, all
    /// positive, W⁺ = 15 is the one pattern of 32 at the top (two-sided
    /// p = 2/32); one negative at rank 1, W⁺ = 14: P(W⁺ ≥ 14) = 2/32
    /// (patterns {} and {1} below 2), two-sided 4/32. Mid-ranks of a tie:
    /// [2, −2, 3] ranks 1.5, 1.5, 3, W⁺ = 4.5 of 6; the 8 patterns give
    /// W⁺ ∈ {0, 1.5, 1.5, 3, 3, 4.5, 4.5, 6}, two-sided 2·P(W⁺ ≤ 1.5) = 6/8.
    /// Zeros are dropped.
    #[test]
    fn signed_rank_exact_known_values() {
        assert!((signed_rank_p(&[1.0, 2.0, 3.0, 4.0, 5.0]) - 2.0 / 32.0).abs() < 1e-15);
        assert!((signed_rank_p(&[-1.0, 2.0, 3.0, 4.0, 5.0]) - 4.0 / 32.0).abs() < 1e-15);
        assert!((signed_rank_p(&[2.0, -2.0, 3.0, 0.0]) - 0.75).abs() < 1e-15);
        assert_eq!(signed_rank_p(&[0.0, 0.0]), 1.0);
        // Symmetric differences: W⁺ at its mean.
        assert_eq!(signed_rank_p(&[-1.0, 1.0, -2.0, 2.0]), 1.0);
    }

    /// Past the exact range the normal approximation takes over. Closed
    /// form for d_k = +k (k odd), −k (k even), k = 1…101: W⁺ = 51² = 2601
    /// of 5151, mean 2575.5, variance 101·102·203/24, so with the
    /// continuity correction z = 0.084691 and p = erfc(z/√2) = 0.932507.
    /// 150 all-positive differences are far beyond chance.
    #[test]
    fn signed_rank_normal_branch() {
        let d: Vec<f64> = (1..=101).map(|k| if k % 2 == 1 { k as f64 } else { -(k as f64) }).collect();
        let p = signed_rank_p(&d);
        assert!((p - 0.932_507_1).abs() < 1e-6, "{p}");
        let all: Vec<f64> = (1..=150).map(|k| k as f64).collect();
        assert!(signed_rank_p(&all) < 1e-20);
    }

    /// Wilson (1927) interval, checked against the closed form at k = 0:
    /// [0, z²/(n + z²)], and a textbook case: 10 of 100 → [0.0552, 0.1744].
    #[test]
    fn wilson_known_values() {
        let [lo, hi] = wilson(0, 50, Z95).unwrap();
        assert_eq!(lo, 0.0);
        assert!((hi - Z95 * Z95 / (50.0 + Z95 * Z95)).abs() < 1e-15);
        assert_eq!(wilson(50, 50, Z95).unwrap()[1], 1.0);
        let [lo, hi] = wilson(10, 100, Z95).unwrap();
        assert!((lo - 0.0552).abs() < 1e-4 && (hi - 0.1744).abs() < 1e-4, "{lo} {hi}");
        assert!(wilson(0, 0, Z95).is_none());
    }

    /// 1 − 0.05^(1/n) at k = 0; at k = 1 of 10 the bound is 0.3942 (the
    /// 0.95 quantile of Beta(2, 9)); Fisher's lady tasting tea: 4/4 vs 0/4
    /// gives p = 2/70.
    #[test]
    fn bounds_and_tests_known_values() {
        assert!((clopper_pearson_upper(0, 50, 0.95) - (1.0 - 0.05f64.powf(1.0 / 50.0))).abs() < 1e-15);
        assert!((clopper_pearson_upper(1, 10, 0.95) - 0.39416).abs() < 1e-4, "{}", clopper_pearson_upper(1, 10, 0.95));
        assert!((fisher_exact_p(4, 4, 0, 4) - 2.0 / 70.0).abs() < 1e-12);
        assert!((fisher_exact_p(3, 10, 3, 10) - 1.0).abs() < 1e-9);
        // z-test: 50/100 vs 30/100 → z = 2.8868, p = 0.003892.
        assert!((two_proportion_p(50, 100, 30, 100) - 0.003892).abs() < 2e-6, "{}", two_proportion_p(50, 100, 30, 100));
        assert_eq!(holm(&[0.01, 0.04, 0.03], 0.05), vec![true, false, false]);
        assert_eq!(holm(&[0.001, 0.012, 0.02], 0.05), vec![true, true, true]);
    }

    /// McNemar's exact test. b = 10, c = 2: 2·P(X ≤ 2), X ~ Bin(12, ½),
    /// = 2·(1 + 12 + 66)/4096 = 158/4096 = 0.038574; b = 0, c = 5:
    /// 2/32 = 0.0625; b = 1, c = 6: 2·(1 + 7)/128 = 0.125; b = 2, c = 5:
    /// 2·(1 + 7 + 21)/128; b = 1, c = 2: 2·(1 + 3)/8 = 1; b = c and
    /// b + c = 0 give 1. At b + c = 10⁶ the p-value is finite and falls as the
    /// pairs grow more one-sided; at b + c = 200 it agrees with the sum of
    /// binomial terms of [`binomial_cdf`].
    #[test]
    fn mcnemar_known_values() {
        assert_eq!(mcnemar_exact_p(10, 2), 158.0 / 4096.0);
        assert_eq!(mcnemar_exact_p(2, 10), 158.0 / 4096.0);
        assert_eq!(mcnemar_exact_p(0, 5), 0.0625);
        assert_eq!(mcnemar_exact_p(1, 6), 0.125);
        assert_eq!(mcnemar_exact_p(7, 7), 1.0);
        assert_eq!(mcnemar_exact_p(0, 0), 1.0);
        // b + c = 1: 2·½ = 1.
        assert_eq!(mcnemar_exact_p(0, 1), 1.0);
        assert_eq!(mcnemar_exact_p(1, 2), 1.0);
        assert_eq!(mcnemar_exact_p(2, 5), 2.0 * 29.0 / 128.0);
        for (b, c) in [(80u64, 120u64), (95, 105), (3, 197), (420, 580)] {
            let direct = (2.0 * binomial_cdf(b.min(c), b + c, 0.5)).min(1.0);
            assert!((mcnemar_exact_p(b, c) - direct).abs() <= 1e-11 * direct.max(1e-300), "{b} {c}");
        }
        // The two methods agree where they meet (m = 1000 summed upward,
        // m = 1001 from lgamma) to lgamma's precision.
        let (up, down) = (mcnemar_exact_p(470, 530), mcnemar_exact_p(470, 531));
        let direct = (2.0 * binomial_cdf(470, 1001, 0.5)).min(1.0);
        assert!((down - direct).abs() < 1e-10 * direct && down < up, "{up} {down} {direct}");
        let m = 1_000_000u64;
        let mut last = 1.0;
        for b in [500_000u64, 499_500, 499_000, 498_500, 498_000, 497_000, 490_000] {
            let p = mcnemar_exact_p(b, m - b);
            assert!(p.is_finite() && (0.0..=1.0).contains(&p), "{b}: {p}");
            assert!(p <= last, "{b}: {p} > {last}");
            last = p;
        }
        // z = 1000/√10⁶·… : 499 000 vs 501 000 is z = 2: p ≈ 0.0455 (normal approximation).
        let p = mcnemar_exact_p(499_000, 501_000);
        assert!((p - 0.0455).abs() < 1e-3, "{p}");
        assert!(mcnemar_exact_p(0, m) == 0.0 || mcnemar_exact_p(0, m) < 1e-300);
    }

    /// Newcombe's interval holds the point estimate, stays in [−1, 1], is
    /// symmetric under exchanging the designs, and for many pairs agrees
    /// with the Wald interval of a paired difference,
    /// (b − c)/n ± z·√(b + c − (b − c)²/n)/n, to a few 10⁻⁴. The table
    /// (a, b, c, d) = (12, 9, 2, 21), n = 44 (difference 7/44 = 0.1591) gives
    /// [0.018210, 0.289157] in an independent Python transcription of
    /// Newcombe's method 10 (Stat. Med. 17:2635, 1998), not a published value.
    #[test]
    fn newcombe_paired_interval() {
        let [lo, hi] = newcombe_paired_difference(12, 9, 2, 21, Z95).unwrap();
        let d = 7.0 / 44.0;
        assert!(lo < d && d < hi && lo > -1.0 && hi < 1.0, "{lo} {hi}");
        assert!((lo - 0.018_210_226).abs() < 1e-8 && (hi - 0.289_156_660).abs() < 1e-8, "{lo} {hi}");
        let [lo2, hi2] = newcombe_paired_difference(12, 2, 9, 21, Z95).unwrap();
        assert!((lo + hi2).abs() < 1e-15 && (hi + lo2).abs() < 1e-15);
        let (a, b, c, dd) = (3000u64, 400u64, 520u64, 6080u64);
        let n = (a + b + c + dd) as f64;
        let diff = (b as f64 - c as f64) / n;
        let half = Z95 * ((b + c) as f64 - diff * diff * n).sqrt() / n;
        let [lo, hi] = newcombe_paired_difference(a, b, c, dd, Z95).unwrap();
        assert!((lo - (diff - half)).abs() < 5e-4 && (hi - (diff + half)).abs() < 5e-4, "{lo} {hi} vs {}", diff - half);
        assert_eq!(newcombe_paired_difference(0, 0, 0, 0, Z95), None);
        let [lo, hi] = newcombe_paired_difference(0, 0, 0, 50, Z95).unwrap();
        assert!(lo < 0.0 && hi > 0.0 && lo >= -1.0 && hi <= 1.0);
    }

    #[test]
    fn quantile_type7() {
        let d = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&d, 0.5), Some(2.5));
        assert_eq!(quantile_sorted(&d, 0.0), Some(1.0));
        assert_eq!(quantile_sorted(&d, 1.0), Some(4.0));
        assert!((quantile_sorted(&d, 0.25).unwrap() - 1.75).abs() < 1e-15);
    }
}
