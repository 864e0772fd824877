//! Time-weighted means of the tether's tension and elongation over the
//! last 10% of a run, on each step's dense output.

/// Time-weighted means over the last 10% of the run.
pub(super) struct SteadyMeans {
    cum_t: f64,
    cum_dl: f64,
    /// (t, ∫T dt, ∫Δl dt) checkpoints, thinned to keep at most `CAP`.
    checkpoints: Vec<(f64, f64, f64)>,
    stride: u64,
    count: u64,
    /// The exact cumulative values at a known window start, if any.
    pinned: Option<(f64, f64, f64)>,
}

impl SteadyMeans {
    const CAP: usize = 4096;

    pub(super) fn new() -> Self {
        Self { cum_t: 0.0, cum_dl: 0.0, checkpoints: vec![(0.0, 0.0, 0.0)], stride: 1, count: 0, pinned: None }
    }

    /// Adds ∫T dt and ∫Δl dt over [a, b] by three-point Gauss–Legendre
    /// quadrature (exact for degree 5) of `f` = (T, Δl) on the step's dense
    /// output. A step never straddles a cable switch, so T is smooth on it;
    /// the trapezoidal rule on the step ends left an O(h²) error that no
    /// tolerance of the integrator controls (S1's steady tension 2.6e-5
    /// relative off the tight run at rtol 3e-9, S3's 1.0e-4 with the node
    /// weight at 0.01).
    pub(super) fn add(&mut self, a: f64, b: f64, mut f: impl FnMut(f64) -> (f64, f64)) {
        const X: f64 = 0.774_596_669_241_483_4; // √(3/5)
        const W_END: f64 = 5.0 / 18.0;
        const W_MID: f64 = 8.0 / 18.0;
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        let (t0, e0) = f(m - r * X);
        let (t1, e1) = f(m);
        let (t2, e2) = f(m + r * X);
        let dt = b - a;
        self.cum_t += dt * (W_END * (t0 + t2) + W_MID * t1);
        self.cum_dl += dt * (W_END * (e0 + e2) + W_MID * e1);
        self.count += 1;
        if self.count % self.stride == 0 {
            self.checkpoints.push((b, self.cum_t, self.cum_dl));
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
                // Linear interpolation of the cumulative integrals.
                let k = self.checkpoints.partition_point(|c| c.0 <= tw);
                if k == 0 {
                    self.checkpoints[0]
                } else if k >= self.checkpoints.len() {
                    *self.checkpoints.last().unwrap()
                } else {
                    let (ta, at, ad) = self.checkpoints[k - 1];
                    let (tb, bt, bd) = self.checkpoints[k];
                    let w = if tb > ta { (tw - ta) / (tb - ta) } else { 0.0 };
                    (tw, at + w * (bt - at), ad + w * (bd - ad))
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
}
