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

    #[test]
    fn quantile_type7() {
        let d = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&d, 0.5), Some(2.5));
        assert_eq!(quantile_sorted(&d, 0.0), Some(1.0));
        assert_eq!(quantile_sorted(&d, 1.0), Some(4.0));
        assert!((quantile_sorted(&d, 0.25).unwrap() - 1.75).abs() < 1e-15);
    }
}
