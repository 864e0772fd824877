//! The cables as force sources: the tether and the four bridles are
//! spring-dampers that only pull (eqs. (15)–(18)); one cable's geometry,
//! rates, switching function and tension. Their Jacobian blocks are
//! assembled in [`Model::jacobian`], where each feeds the rows of the
//! bodies it pulls.

use nalgebra::Vector3;

use super::Model;

/// The hysteresis of the cable switches, as a length: ε = k·1 nm.
///
/// A taut cable goes slack where its switching function
/// h = min(k·Δl, k·Δl + c·l̇) falls below −ε; a slack one goes taut where
/// it reaches its natural length while lengthening (exactly, as before:
/// there the tension jumps to c·l̇) or, already stretched, where its
/// spring-damper value T = k·Δl + c·l̇ rises above +ε. Without it, two
/// kinds of trajectory made the driver step them switch by switch.
/// (1) A cable sitting at zero force, a bridle held just above its
/// natural length and relaxing (Δl ≈ 1.4 nm, l̇ = −(k/c)·Δl): its force
/// is continuous there and the trajectory tangent to the surface;
/// 189 282 switches in one 3000 s dispersion run at rtol 3e-9, more than
/// 10⁶ (a failed run) at 5e-9. (2) A cable re-tautened at its natural
/// length: the next point's rounding put it back at Δl = 0, h = 0, slack
/// again (10 000 switches in 2e-6 s, S2 at rtol 1e-4).
///
/// Within the band the model's cable force differs from the exact
/// max(0, T) by at most ε: a taut cable may push with up to ε, a slack
/// stretched one miss a pull of up to ε (a taut cable compressed by up to
/// 1 nm pulls only while lengthening, just after it re-tautened). For
/// Table 1's k = 589 N/m, ε = 5.9e-7 N at this 1 nm, 2.4e-6 N at the
/// default tolerance's 4 nm (below), 42 times below the accuracy
/// contract's 1e-4 N tension floor. The reported tension is always the
/// physical one, max(0, T) while h > 0.
pub const TENSION_BAND_M: f64 = 1e-9;

/// Above the default tolerance the hysteresis grows with it: ε/k =
/// max(1 nm, 0.2·max(atol, rtol)) (4 nm at the default 2e-8). A loose
/// tolerance's own error in a cable's length exceeds a fixed nanometre,
/// and its noise then carried the cable across the band step after step
/// (with a fixed 1 nm, Case 1 at rtol = atol = 1e-2 made 10⁶ switches by
/// t = 200 s, a failed run; now 252 in its 3000 s). Cases 1–3 and the
/// chattering dispersion run complete at every rtol = atol from 1e-1 to
/// 1e-8; switching at h = 0 made 5 of those 16 runs at 1e-8 to 1e-5, and
/// all 12 at 3e-4, 1e-3 and 1e-2, chatter failures. The band shrinks with
/// the tolerance down to its 1 nm floor.
pub const BAND_PER_TOL: f64 = 0.2;

/// Geometry and rates of one cable.
#[derive(Debug, Clone, Copy, Default)]
pub struct CableState {
    /// Unit vector from the cable's far end towards the node P2 (N): the
    /// direction in which the cable pulls the body it is attached to.
    pub n: Vector3<f64>,
    pub length: f64,
    pub rate: f64,
    /// Length minus natural length.
    pub elongation: f64,
    /// k·Δl + c·l̇, the spring-damper value of eqs. (15)–(16).
    pub spring_damper: f64,
    /// Rate of the cable vector (N), whose projection on n is l̇.
    pub vel: Vector3<f64>,
}

impl CableState {
    /// Switching function h = min(k·Δl, k·Δl + c·l̇): the cable is taut iff h > 0.
    pub fn switch_value(&self, k: f64) -> f64 {
        (k * self.elongation).min(self.spring_damper)
    }

    /// The switching function as the driver tests it in mode `taut`, with
    /// the hysteresis `eps` ([`TENSION_BAND_M`]): h + ε when taut (it stays
    /// taut while this is > 0), min(k·Δl, T − ε) when slack (it goes taut
    /// where this is > 0: at exactly its natural length when lengthening,
    /// the tension jumping to c·l̇, or where T rises above ε when already
    /// stretched).
    pub fn banded_switch_value(&self, k: f64, eps: f64, taut: bool) -> f64 {
        if taut {
            self.switch_value(k) + eps
        } else {
            (k * self.elongation).min(self.spring_damper - eps)
        }
    }

    /// Physical tension: spring-damper value when taut, else 0 (a cable never pushes).
    pub fn tension(&self, k: f64) -> f64 {
        if self.switch_value(k) > 0.0 {
            self.spring_damper
        } else {
            0.0
        }
    }
}

impl Model {
    /// Eqs. (17)–(18): length, rate and spring-damper value of cable i.
    pub(super) fn cable(&self, i: usize, vec: &Vector3<f64>, vec_dot: &Vector3<f64>) -> CableState {
        let length = vec.norm();
        let n = vec * (1.0 / length);
        let rate = vec_dot.dot(&n);
        let elongation = length - self.natural[i];
        CableState {
            n,
            length,
            rate,
            elongation,
            spring_damper: self.k[i] * elongation + self.c[i] * rate,
            vel: *vec_dot,
        }
    }
}
