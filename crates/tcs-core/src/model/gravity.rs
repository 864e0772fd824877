//! Gravity as a force and torque source: point-mass plus J2 on each body,
//! the cancellation-free differential gravity that the relative states
//! need, and the gravity-gradient torque (eq. (11)'s M_d). Its Jacobian
//! terms are left out (μ/r³ ≈ 5e-9 1/s² at GEO: see [`Model::jacobian`]).

use nalgebra::{Matrix3, Vector3};

use super::Model;

/// `g(r + δ) − g(r)` for point-mass gravity `g(r) = −μ r/|r|³`, without
/// catastrophic cancellation for |δ| ≪ |r|:
/// `(r+δ)/s³ − r/r³ = δ/s³ + r·(r³ − s³)/(r³ s³)`, with
/// `r³ − s³ = (r − s)(r² + rs + s²)` and `r − s = −(2r·δ + δ·δ)/(r + s)`.
pub fn point_mass_gravity_difference(mu: f64, r: &Vector3<f64>, delta: &Vector3<f64>) -> Vector3<f64> {
    let rn = r.norm();
    let s = (r + delta).norm();
    let r_minus_s = -(2.0 * r.dot(delta) + delta.dot(delta)) / (rn + s);
    let r3 = rn * rn * rn;
    let s3 = s * s * s;
    let r3_minus_s3 = r_minus_s * (rn * rn + rn * s + s * s);
    let inv_s3 = 1.0 / s3;
    -mu * (delta * inv_s3 + r * (r3_minus_s3 * inv_s3 / r3))
}

impl Model {
    /// Point-mass plus J2 gravity at r (N).
    pub fn gravity(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let mu = self.params.mu_m3_s2;
        let rn2 = r.norm_squared();
        let rn = rn2.sqrt();
        let g = -mu / (rn2 * rn) * r;
        g + self.j2_acceleration(r)
    }

    /// J2 acceleration at r (N), the Earth's pole along N's z.
    pub fn j2_acceleration(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let j2 = self.params.j2;
        if j2 == 0.0 {
            return Vector3::zeros();
        }
        let mu = self.params.mu_m3_s2;
        let re = self.params.earth_radius_m;
        let rn2 = r.norm_squared();
        let rn = rn2.sqrt();
        let z2 = r.z * r.z / rn2;
        let f = -1.5 * j2 * mu * re * re / (rn2 * rn2 * rn);
        Vector3::new(f * r.x * (1.0 - 5.0 * z2), f * r.y * (1.0 - 5.0 * z2), f * r.z * (3.0 - 5.0 * z2))
    }

    /// g(r + δ) − g(r) for point mass (cancellation-free) plus J2. The J2
    /// part is a direct difference: it is 1e-5 of the point-mass term at GEO,
    /// so its rounding (≈1e-21 m/s²) is far below anything that matters.
    pub fn gravity_difference(&self, r: &Vector3<f64>, delta: &Vector3<f64>) -> Vector3<f64> {
        let mut g = point_mass_gravity_difference(self.params.mu_m3_s2, r, delta);
        if self.params.j2 != 0.0 {
            g += self.j2_acceleration(&(r + delta)) - self.j2_acceleration(r);
        }
        g
    }

    /// Gravity-gradient torque in body components: 3μ/|R|⁵ (R_B × I R_B).
    pub(super) fn gravity_gradient_torque(
        &self,
        dcm_n_b: &Matrix3<f64>,
        r_abs: &Vector3<f64>,
        inertia: &Vector3<f64>,
    ) -> Vector3<f64> {
        if !self.params.gravity_gradient_torque {
            return Vector3::zeros();
        }
        let rb = dcm_n_b.transpose() * r_abs;
        let rn2 = rb.norm_squared();
        let f = 3.0 * self.params.mu_m3_s2 / (rn2 * rn2 * rn2.sqrt());
        f * rb.cross(&inertia.component_mul(&rb))
    }
}
