//! The cables as force sources: the tether and the four bridles are
//! spring-dampers that only pull (eqs. (15)–(18)); one cable's geometry,
//! rates, switching function and tension. Their Jacobian blocks are
//! assembled in [`Model::jacobian`], where each feeds the rows of the
//! bodies it pulls.

use nalgebra::Vector3;

use super::Model;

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
