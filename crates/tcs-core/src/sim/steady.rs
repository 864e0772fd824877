//! Time-weighted means of the tether's tension and elongation over the
//! last 10% of a run, on each step's dense output.

/// Time-weighted means over the last 10% of the run.
pub(super) struct SteadyMeans {
    cum_t: f64,
    cum_dl: f64,
    /// Checkpoints at step ends, thinned to keep at most `CAP`: each holds
    /// its step, so a window start inside it is integrated on the step's
    /// quadrature values, not interpolated linearly.
    checkpoints: Vec<Checkpoint>,
    stride: u64,
    count: u64,
    /// The exact cumulative values at a known window start, if any.
    pinned: Option<(f64, f64, f64)>,
}

/// √(3/5): the outer Gauss–Legendre nodes on [−1, 1].
const X: f64 = 0.774_596_669_241_483_4;

/// One step [a, b] at the end of which the cumulative integrals were kept:
/// their values at a and b, and (T, Δl) at the step's three Gauss–Legendre
/// nodes.
#[derive(Clone, Copy)]
struct Checkpoint {
    a: f64,
    b: f64,
    at_a: (f64, f64),
    at_b: (f64, f64),
    nodes: [(f64, f64); 3],
}

impl Checkpoint {
    /// The cumulative integrals at x in [a, b]: at a plus the integral from
    /// a to x of the quadratic through the node values (exact for a
    /// quadratic integrand; the whole step's integral is the quadrature's).
    fn at(&self, x: f64) -> (f64, f64) {
        let (m, r) = (0.5 * (self.a + self.b), 0.5 * (self.b - self.a));
        if r <= 0.0 {
            return self.at_a;
        }
        let v = ((x - m) / r).clamp(-1.0, 1.0);
        // ∫ from −1 to v of the Lagrange basis at u = −X, 0, X.
        let p = |u: f64| {
            [
                (u.powi(3) / 3.0 - X * u * u / 2.0) / (2.0 * X * X),
                (X * X * u - u.powi(3) / 3.0) / (X * X),
                (u.powi(3) / 3.0 + X * u * u / 2.0) / (2.0 * X * X),
            ]
        };
        let (hi, lo) = (p(v), p(-1.0));
        let w: [f64; 3] = std::array::from_fn(|i| r * (hi[i] - lo[i]));
        let n = &self.nodes;
        (
            self.at_a.0 + w[0] * n[0].0 + w[1] * n[1].0 + w[2] * n[2].0,
            self.at_a.1 + w[0] * n[0].1 + w[1] * n[1].1 + w[2] * n[2].1,
        )
    }
}

impl SteadyMeans {
    const CAP: usize = 4096;

    pub(super) fn new() -> Self {
        let start = Checkpoint { a: 0.0, b: 0.0, at_a: (0.0, 0.0), at_b: (0.0, 0.0), nodes: [(0.0, 0.0); 3] };
        Self { cum_t: 0.0, cum_dl: 0.0, checkpoints: vec![start], stride: 1, count: 0, pinned: None }
    }

    /// Adds ∫T dt and ∫Δl dt over [a, b] by three-point Gauss–Legendre
    /// quadrature (exact for degree 5) of `f` = (T, Δl) on the step's dense
    /// output. A step never straddles a cable switch, so T is smooth on it;
    /// the trapezoidal rule on the step ends left an O(h²) error that no
    /// tolerance of the integrator controls (S1's steady tension 2.6e-5
    /// relative off the tight run at rtol 3e-9, S3's 1.0e-4 with the node
    /// weight at 0.01).
    pub(super) fn add(&mut self, a: f64, b: f64, mut f: impl FnMut(f64) -> (f64, f64)) {
        const W_END: f64 = 5.0 / 18.0;
        const W_MID: f64 = 8.0 / 18.0;
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        let (t0, e0) = f(m - r * X);
        let (t1, e1) = f(m);
        let (t2, e2) = f(m + r * X);
        let dt = b - a;
        let at_a = (self.cum_t, self.cum_dl);
        self.cum_t += dt * (W_END * (t0 + t2) + W_MID * t1);
        self.cum_dl += dt * (W_END * (e0 + e2) + W_MID * e1);
        self.count += 1;
        if self.count % self.stride == 0 {
            let nodes = [(t0, e0), (t1, e1), (t2, e2)];
            self.checkpoints.push(Checkpoint { a, b, at_a, at_b: (self.cum_t, self.cum_dl), nodes });
            if self.checkpoints.len() > Self::CAP {
                let thinned: Vec<_> = self.checkpoints.iter().copied().step_by(2).collect();
                self.checkpoints = thinned;
                self.stride *= 2;
            }
        }
    }

    pub(super) fn pin(&mut self, t: f64) {
        self.pinned = Some((t, self.cum_t, self.cum_dl));
    }

    /// Means over [0.9·t_end, t_end].
    pub(super) fn means(&self, t_end: f64) -> (f64, f64) {
        let tw = 0.9 * t_end;
        let (t0, i_t, i_dl) = match self.pinned {
            Some(p) if (p.0 - tw).abs() <= 1e-9 * t_end.max(1.0) => p,
            _ => {
                // The first checkpoint whose step ends after the window start.
                let k = self.checkpoints.partition_point(|c| c.b <= tw);
                let last = self.checkpoints.last().expect("the start is a checkpoint");
                if k >= self.checkpoints.len() {
                    (last.b, last.at_b.0, last.at_b.1)
                } else {
                    let c = &self.checkpoints[k];
                    if tw >= c.a {
                        // Inside the kept step: on its quadrature values.
                        let (it, idl) = c.at(tw);
                        (tw, it, idl)
                    } else {
                        // Between thinned checkpoints: linear in the
                        // cumulative integrals from the previous one's end
                        // to this one's step start.
                        let p = &self.checkpoints[k - 1];
                        let w = if c.a > p.b { (tw - p.b) / (c.a - p.b) } else { 0.0 };
                        (tw, p.at_b.0 + w * (c.at_a.0 - p.at_b.0), p.at_b.1 + w * (c.at_a.1 - p.at_b.1))
                    }
                }
            }
        };
        let span = t_end - t0;
        if span <= 0.0 {
            return (f64::NAN, f64::NAN);
        }
        ((self.cum_t - i_t) / span, (self.cum_dl - i_dl) / span)
    }
}

#[cfg(test)]
mod tests {
    use super::SteadyMeans;

    /// The steady means' quadrature is three-point Gauss–Legendre: exact
    /// (to rounding) for degree 5 on uneven steps, with the window start
    /// pinned inside a step (closed form: the mean of t⁵ over [0.9, 1] is
    /// (1 − 0.9⁶)/(6·0.1), of t⁴ (1 − 0.9⁵)/(5·0.1)).
    #[test]
    fn steady_means_exact_for_quintics() {
        let f = |t: f64| (t.powi(5), t.powi(4));
        let mut m = SteadyMeans::new();
        let cuts = [0.0, 0.13, 0.5, 0.87, 0.95, 1.0];
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a < 0.9 && 0.9 <= b {
                m.add(a, 0.9, f);
                m.pin(0.9);
                m.add(0.9, b, f);
            } else {
                m.add(a, b, f);
            }
        }
        let (t, dl) = m.means(1.0);
        let exact_t = (1.0 - 0.9f64.powi(6)) / 0.6;
        let exact_dl = (1.0 - 0.9f64.powi(5)) / 0.5;
        assert!((t - exact_t).abs() < 1e-14, "{t} vs {exact_t}");
        assert!((dl - exact_dl).abs() < 1e-14, "{dl} vs {exact_dl}");
    }

    /// A run that ends early (a rupture, a collision) has no pinned window
    /// start: the start 0.9·t_end falls inside a step, and the part of
    /// that step in the window is integrated on its quadrature values
    /// (exact for quadratics; closed form: the mean of t² over [0.9, 1] is
    /// (1 − 0.9³)/(3·0.1), of 3t + 1 is 3.85). Linear interpolation of the
    /// cumulative integrals across the step was 1.6e-3 off on Case A's
    /// rupture in the independent comparison.
    #[test]
    fn steady_means_of_an_early_end_are_over_its_last_tenth() {
        let f = |t: f64| (t * t, 3.0 * t + 1.0);
        let mut m = SteadyMeans::new();
        for w in [0.0, 0.3, 0.7, 0.85, 0.97, 1.0].windows(2) {
            m.add(w[0], w[1], f);
        }
        let (t, dl) = m.means(1.0);
        let exact_t = (1.0 - 0.9f64.powi(3)) / 0.3;
        assert!((t - exact_t).abs() < 1e-13, "{t} vs {exact_t}");
        assert!((dl - 3.85).abs() < 1e-13, "{dl}");
    }
}
