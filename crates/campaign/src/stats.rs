//! Statistics: binomial confidence intervals and quantiles.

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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn quantile_type7() {
        let d = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&d, 0.5), Some(2.5));
        assert_eq!(quantile_sorted(&d, 0.0), Some(1.0));
        assert_eq!(quantile_sorted(&d, 1.0), Some(4.0));
        assert!((quantile_sorted(&d, 0.25).unwrap() - 1.75).abs() < 1e-15);
    }
}
