//! The standard normal distribution: Φ, Φ⁻¹ to full double precision, the
//! mass of an interval, and the truncated normal's quantile out to any
//! number of σ (logarithmic tails beyond 30σ).
//!
//! Written here rather than taken from `statrs`: the sampler's values must
//! be bit-identical across releases (resume, merge and rerun compare them),
//! and the far tails need an erfcx that no small crate gives; only `erfc`
//! comes from `libm`.

/// Standard normal CDF Φ.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Standard normal quantile Φ⁻¹(p), p in (0, 1): Acklam's rational
/// approximation (1.2e-9 relative) refined by one Halley step on Φ computed
/// from `erfc`, which brings it to full double precision.
#[allow(clippy::excessive_precision)] // Acklam's published coefficients, as printed
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    const P_LOW: f64 = 0.02425;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let x = if p < P_LOW {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let e = normal_cdf(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// The standard normal truncated to [a, b] at u in (0, 1), increasing in u.
/// An interval above the mean is sampled as the mirror image of its lower
/// tail: Φ near 1 has lost the digits that set the draw (beyond ~8σ every
/// draw would land on b). Beyond [`LOG_TAIL_FROM`]σ the tail is sampled in
/// logarithms ([`far_tail`]): there Φ(−a) nears the smallest doubles and
/// the quantile's refinement overflows (e^{a²/2}; every draw was NaN from
/// 37.7σ on).
pub fn truncated_standard(u: f64, a: f64, b: f64) -> f64 {
    if a >= LOG_TAIL_FROM {
        far_tail(u, a, b)
    } else if b <= -LOG_TAIL_FROM {
        -far_tail(1.0 - u, -b, -a)
    } else if a > 0.0 {
        let (pa, pb) = (normal_cdf(-b), normal_cdf(-a));
        -normal_quantile(pb - u * (pb - pa))
    } else {
        let (pa, pb) = (normal_cdf(a), normal_cdf(b));
        normal_quantile(pa + u * (pb - pa))
    }
}

/// Where [`truncated_standard`] turns to logarithms (in σ from the mean).
const LOG_TAIL_FROM: f64 = 30.0;
const _: () = assert!(LOG_TAIL_FROM / std::f64::consts::SQRT_2 >= 20.0);

/// ln Q(x) for x ≥ [`LOG_TAIL_FROM`], Q = 1 − Φ the upper tail:
/// ln(½ erfcx(x/√2)) − x²/2 with the scaled complement
/// erfcx(z) = e^{z²} erfc(z) ([`erfcx_large`]); −∞ where x² overflows.
fn ln_upper_tail(x: f64) -> f64 {
    (0.5 * erfcx_large(x / std::f64::consts::SQRT_2)).ln() - 0.5 * x * x
}

/// φ(x)/Q(x), the inverse Mills ratio (−d ln Q/dx), for x ≥ [`LOG_TAIL_FROM`].
fn inverse_mills(x: f64) -> f64 {
    (2.0 / std::f64::consts::PI).sqrt() / erfcx_large(x / std::f64::consts::SQRT_2)
}

/// erfcx(z) = e^{z²} erfc(z) for z ≥ 20 (x ≥ 28.3σ) by its continued fraction
/// (Abramowitz & Stegun 7.1.14): erfcx(z) = (1/√π) / (z + ½/(z + 1/(z +
/// (3/2)/(z + …)))); the n-th partial numerator is n/2, so at z ≥ 20 the
/// 40 terms evaluated here leave far less than one rounding. (libm has no
/// erfcx; this is the one place that needs it.)
fn erfcx_large(z: f64) -> f64 {
    let mut k = z;
    for n in (1..=40).rev() {
        k = z + (n as f64 * 0.5) / k;
    }
    1.0 / (std::f64::consts::PI.sqrt() * k)
}

/// The standard normal truncated to [a, b], a ≥ [`LOG_TAIL_FROM`], at u:
/// the x with Q(x) = Q(a) − u·(Q(a) − Q(b)), i.e.
/// ln Q(x) = ln Q(a) + ln(1 + u·expm1(ln Q(b) − ln Q(a))), solved by
/// Newton's method on ln Q (concave and decreasing: from x = a the first
/// step lands at or beyond the root, and the iterates then fall to it
/// monotonically), kept in [a, b].
fn far_tail(u: f64, a: f64, b: f64) -> f64 {
    let la = ln_upper_tail(a);
    let d = ln_upper_tail(b) - la;
    let target = la + (u * d.exp_m1()).ln_1p();
    let mut x = a;
    for _ in 0..100 {
        let g = ln_upper_tail(x) - target;
        let next = (x + g / inverse_mills(x)).clamp(a, b);
        if !next.is_finite() || (next - x).abs() <= 4.0 * f64::EPSILON * x {
            x = if next.is_finite() { next } else { x };
            break;
        }
        x = next;
    }
    x
}

/// The probability the standard normal puts in [a, b], computed in the
/// tail that keeps its digits.
pub fn standard_mass(a: f64, b: f64) -> f64 {
    if a > 0.0 {
        normal_cdf(-a) - normal_cdf(-b)
    } else {
        normal_cdf(b) - normal_cdf(a)
    }
}
