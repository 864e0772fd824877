//! Frames, rotations and the 3-1-2 Euler sequence.
//!
//! Naming follows the `dcm_AB` convention: `dcm_ab` maps components in frame
//! B to components in frame A (`v_A = dcm_ab * v_B`). Frames: N (inertial),
//! H (orbital frame of the tug–target centroid), B1 (tug), B2 (target).
//!
//! The Euler angles of a body relative to H follow docs/model.md:
//! `C(B←H) = R2(γ)·R1(β)·R3(α)` with `Rk(x)` the *frame* rotation about axis
//! k; α is pitch, β yaw, γ roll. With this sequence the body rates obey the
//! paper's eq. (10). Angles are outputs only; attitude is integrated as a
//! quaternion.

use nalgebra::{Matrix3, Vector3};

/// Frame rotation about x by `x` rad (maps old-frame to new-frame components).
pub fn r1(x: f64) -> Matrix3<f64> {
    let (s, c) = x.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Frame rotation about y by `x` rad.
pub fn r2(x: f64) -> Matrix3<f64> {
    let (s, c) = x.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Frame rotation about z by `x` rad.
pub fn r3(x: f64) -> Matrix3<f64> {
    let (s, c) = x.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `C(B←H)` from 3-1-2 Euler angles `[α, β, γ]` (rad).
pub fn dcm_bh_from_euler312(angles_rad: [f64; 3]) -> Matrix3<f64> {
    let [alpha, beta, gamma] = angles_rad;
    r2(gamma) * r1(beta) * r3(alpha)
}

/// 3-1-2 Euler angles `[α, β, γ]` (rad) of `C(B←H)`; α, γ in (−π, π],
/// β in [−π/2, π/2].
///
/// With `C = R2(γ)R1(β)R3(α)`: `C[1][2] = sβ`, `C[1][0] = −cβ sα`,
/// `C[1][1] = cβ cα`, `C[0][2] = −sγ cβ`, `C[2][2] = cγ cβ`.
pub fn euler312_from_dcm_bh(c: &Matrix3<f64>) -> [f64; 3] {
    let beta = c[(1, 2)].clamp(-1.0, 1.0).asin();
    let alpha = (-c[(1, 0)]).atan2(c[(1, 1)]);
    let gamma = (-c[(0, 2)]).atan2(c[(2, 2)]);
    [alpha, beta, gamma]
}

/// Body rates relative to H, in B, from Euler angle rates (the relative part
/// of eq. (10)): `ω_rel = α̇[−sγcβ, sβ, cγcβ] + β̇[cγ, 0, sγ] + γ̇[0, 1, 0]`.
pub fn body_rate_from_euler312_rates(angles_rad: [f64; 3], rates_rad_s: [f64; 3]) -> Vector3<f64> {
    let [_, beta, gamma] = angles_rad;
    let [da, db, dg] = rates_rad_s;
    let (sb, cb) = beta.sin_cos();
    let (sg, cg) = gamma.sin_cos();
    Vector3::new(-da * cb * sg + db * cg, da * sb + dg, da * cb * cg + db * sg)
}

/// The orbital frame H of a point with position `r` and velocity `v` (N):
/// `x̂ = r/|r|`, `ẑ = (r×v)/|r×v|`, `ŷ = ẑ×x̂`. Returns `C(N←H)` (columns are
/// the H axes in N components).
pub fn dcm_nh(r: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let x = r.normalize();
    let z = r.cross(v).normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

/// Rotation matrix `C(N←B)` of the unit quaternion `q = [w, x, y, z]` that
/// maps body components to inertial ones. The quaternion is normalised
/// first, so a slightly drifted norm does not scale the matrix.
pub fn dcm_from_quat(q: [f64; 4]) -> Matrix3<f64> {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let s = 2.0 / n2;
    let [w, x, y, z] = q;
    Matrix3::new(
        1.0 - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        1.0 - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        1.0 - s * (x * x + y * y),
    )
}

/// Unit quaternion `[w, x, y, z]` of a rotation matrix `C(N←B)`
/// (Shepperd's method, numerically safe for every rotation).
pub fn quat_from_dcm(m: &Matrix3<f64>) -> [f64; 4] {
    let tr = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    let q = if tr >= m[(0, 0)] && tr >= m[(1, 1)] && tr >= m[(2, 2)] {
        let s = (1.0 + tr).sqrt() * 2.0;
        [0.25 * s, (m[(2, 1)] - m[(1, 2)]) / s, (m[(0, 2)] - m[(2, 0)]) / s, (m[(1, 0)] - m[(0, 1)]) / s]
    } else if m[(0, 0)] >= m[(1, 1)] && m[(0, 0)] >= m[(2, 2)] {
        let s = (1.0 + m[(0, 0)] - m[(1, 1)] - m[(2, 2)]).sqrt() * 2.0;
        [(m[(2, 1)] - m[(1, 2)]) / s, 0.25 * s, (m[(0, 1)] + m[(1, 0)]) / s, (m[(0, 2)] + m[(2, 0)]) / s]
    } else if m[(1, 1)] >= m[(2, 2)] {
        let s = (1.0 + m[(1, 1)] - m[(0, 0)] - m[(2, 2)]).sqrt() * 2.0;
        [(m[(0, 2)] - m[(2, 0)]) / s, (m[(0, 1)] + m[(1, 0)]) / s, 0.25 * s, (m[(1, 2)] + m[(2, 1)]) / s]
    } else {
        let s = (1.0 + m[(2, 2)] - m[(0, 0)] - m[(1, 1)]).sqrt() * 2.0;
        [(m[(1, 0)] - m[(0, 1)]) / s, (m[(0, 2)] + m[(2, 0)]) / s, (m[(1, 2)] + m[(2, 1)]) / s, 0.25 * s]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n]
}

/// Quaternion kinematics `q̇ = ½ q ⊗ [0, ω_B]` for `q` mapping B to N and
/// `ω_B` the absolute angular velocity in body components.
pub fn quat_rate(q: [f64; 4], w: &Vector3<f64>) -> [f64; 4] {
    let [q0, q1, q2, q3] = q;
    [
        0.5 * (-q1 * w.x - q2 * w.y - q3 * w.z),
        0.5 * (q0 * w.x + q2 * w.z - q3 * w.y),
        0.5 * (q0 * w.y + q3 * w.x - q1 * w.z),
        0.5 * (q0 * w.z + q1 * w.y - q2 * w.x),
    ]
}

/// The cross-product matrix \[v\]×: \[v\]× w = v × w.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The body-frame rotation δθ that a change δq of the (not necessarily
/// unit) quaternion q = [a, u] makes, δθ = Ξ(q) δq (3×4):
/// q + δq = q ⊗ (1, δθ/2) to first order, so δθ = 2 (q̄ ⊗ δq)_vec / |q|² and
/// Ξ = (2/|q|²) \[−u | aI − \[u\]×\]. Ξ q = 0: C(q) does not depend on |q|.
/// With C = [`dcm_from_quat`]`(q)` (body → N, q̇ = ½ q ⊗ ω):
/// ∂(C v)/∂q = −C \[v\]× Ξ and ∂(Cᵀ v)/∂q = \[Cᵀ v\]× Ξ for a fixed v (checked
/// in the tests against the direct gradient and against differences), at
/// the price of one 3×3 product per vector once Ξ is known.
pub fn rotation_of_quat_change(q: [f64; 4]) -> nalgebra::Matrix3x4<f64> {
    let (a, u) = (q[0], Vector3::new(q[1], q[2], q[3]));
    let s = 2.0 / (a * a + u.norm_squared());
    let m = (Matrix3::identity() * a - skew(&u)) * s;
    let mut xi = nalgebra::Matrix3x4::zeros();
    xi.set_column(0, &(-s * u));
    xi.fixed_view_mut::<3, 3>(0, 1).copy_from(&m);
    xi
}

/// Angle between two vectors (rad), accurate near 0 and π.
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(x: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut y = x % two_pi;
    if y > std::f64::consts::PI {
        y -= two_pi;
    } else if y <= -std::f64::consts::PI {
        y += two_pi;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The direct gradient, the reference for [`rotation_of_quat_change`]:
    /// ∂(C v)/∂q (3×4) for C = [`dcm_from_quat`]`(q)` (or its transpose) and a
    /// fixed v, analytic. With q = [a, u], n² = |q|², s = 2/n²:
    /// C v = v + s (a u×v + u×(u×v)) (Cᵀ: a → −a), so
    /// ∂/∂a = ±s u×v + K ∂s/∂a and
    /// ∂/∂u_k = s (±a e_k×v + e_k×(u×v) + u×(e_k×v)) + K ∂s/∂u_k,
    /// with K = ±a u×v + u×(u×v) and ∂s/∂q_k = −2 s q_k/n².
    /// Entries that vanish by symmetry vanish exactly (a difference quotient
    /// would leave rounding noise there that seeds out-of-plane motion).
    fn dcm_times_grad(q: [f64; 4], v: &Vector3<f64>, transpose: bool) -> nalgebra::Matrix3x4<f64> {
        let sign = if transpose { -1.0 } else { 1.0 };
        let a = sign * q[0];
        let u = Vector3::new(q[1], q[2], q[3]);
        let n2 = q[0] * q[0] + u.norm_squared();
        let s = 2.0 / n2;
        let uxv = u.cross(v);
        let k = a * uxv + u.cross(&uxv);
        let ds = |qk: f64| -2.0 * s * qk / n2;
        let mut out = nalgebra::Matrix3x4::zeros();
        out.set_column(0, &(sign * s * uxv + k * ds(q[0])));
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = 1.0;
            let exv = e.cross(v);
            let col = s * (a * exv + e.cross(&uxv) + u.cross(&exv)) + k * ds(u[i]);
            out.set_column(i + 1, &col);
        }
        out
    }

    /// The analytic gradient of C(q)v (and C(q)ᵀv) against central
    /// differences, at a quaternion off the unit sphere (the normalisation
    /// is part of C).
    #[test]
    fn dcm_gradient_matches_difference() {
        let q = [0.8, -0.3, 0.45, 0.2];
        let v = Vector3::new(1.3, -0.7, 2.1);
        for transpose in [false, true] {
            let g = dcm_times_grad(q, &v, transpose);
            for k in 0..4 {
                let eps = 1e-6;
                let (mut qp, mut qm) = (q, q);
                qp[k] += eps;
                qm[k] -= eps;
                let f = |q: [f64; 4]| if transpose { dcm_from_quat(q).transpose() * v } else { dcm_from_quat(q) * v };
                let fd = (f(qp) - f(qm)) / (2.0 * eps);
                assert!((fd - g.column(k)).norm() < 1e-8, "k={k} transpose={transpose}: {fd} vs {}", g.column(k));
            }
        }
    }

    /// ∂(C v)/∂q = −C[v]×Ξ and ∂(Cᵀv)/∂q = [Cᵀv]×Ξ against the direct
    /// gradient (itself checked against differences above), off the unit
    /// sphere.
    #[test]
    fn quat_change_rotation_gives_dcm_gradient() {
        let q = [0.8, -0.3, 0.45, 0.2];
        let v = Vector3::new(1.3, -0.7, 2.1);
        let (c, xi) = (dcm_from_quat(q), rotation_of_quat_change(q));
        let g = -c * skew(&v) * xi;
        let gt = skew(&(c.transpose() * v)) * xi;
        assert!((g - dcm_times_grad(q, &v, false)).abs().max() < 1e-14, "{g}");
        assert!((gt - dcm_times_grad(q, &v, true)).abs().max() < 1e-14, "{gt}");
        let qv = nalgebra::Vector4::from(q);
        assert!((xi * qv).norm() < 1e-15);
    }

    use proptest::prelude::*;

    fn max_abs(m: &Matrix3<f64>) -> f64 {
        m.iter().fold(0.0_f64, |a, &x| a.max(x.abs()))
    }

    proptest! {
        /// Euler 3-1-2 → DCM → Euler is the identity away from the β = ±90° singularity.
        #[test]
        fn euler312_round_trip(a in -3.1f64..3.1, b in -1.5f64..1.5, g in -3.1f64..3.1) {
            let c = dcm_bh_from_euler312([a, b, g]);
            let [a2, b2, g2] = euler312_from_dcm_bh(&c);
            prop_assert!((a - a2).abs() < 1e-12);
            prop_assert!((b - b2).abs() < 1e-12);
            prop_assert!((g - g2).abs() < 1e-12);
        }

        /// DCM → quaternion → DCM is the identity and the quaternion is unit.
        #[test]
        fn quat_dcm_round_trip(a in -3.1f64..3.1, b in -1.5f64..1.5, g in -3.1f64..3.1) {
            let c = dcm_bh_from_euler312([a, b, g]).transpose();
            let q = quat_from_dcm(&c);
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            prop_assert!((n - 1.0).abs() < 1e-14);
            prop_assert!(max_abs(&(dcm_from_quat(q) - c)) < 1e-14);
        }

        /// Eq. (10): the Euler-rate map equals the angular velocity obtained by
        /// differentiating the DCM numerically, Ω× = −Ċ·Cᵀ (B relative to H, in B).
        #[test]
        fn eq10_body_rate_matches_dcm_derivative(
            a in -3.0f64..3.0, b in -1.4f64..1.4, g in -3.0f64..3.0,
            da in -1.0f64..1.0, db in -1.0f64..1.0, dg in -1.0f64..1.0,
        ) {
            let h = 1e-6;
            let cp = dcm_bh_from_euler312([a + da * h, b + db * h, g + dg * h]);
            let cm = dcm_bh_from_euler312([a - da * h, b - db * h, g - dg * h]);
            let c = dcm_bh_from_euler312([a, b, g]);
            let cdot = (cp - cm) / (2.0 * h);
            // For C = C(B←H): Ċ = −[ω×] C, so [ω×] = −Ċ Cᵀ.
            let wx = -cdot * c.transpose();
            let w = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
            let w10 = body_rate_from_euler312_rates([a, b, g], [da, db, dg]);
            prop_assert!((w - w10).norm() < 1e-8, "{w} vs {w10}");
        }
    }

    #[test]
    fn euler312_is_pitch_about_z_first() {
        // A pure pitch α turns the frame about H's z: x_B = [cα, sα, 0] in H.
        let c = dcm_bh_from_euler312([0.3, 0.0, 0.0]);
        let x_b_in_h = c.transpose() * Vector3::x();
        assert!((x_b_in_h - Vector3::new(0.3f64.cos(), 0.3f64.sin(), 0.0)).norm() < 1e-15);
    }

    #[test]
    fn wrap_pi_range() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_pi(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
