//! The tug's attitude controller as a torque source: the PD law with its
//! torque limits (see [`crate::control`]), its right-hand-side torque and
//! its block of the Jacobian.

use nalgebra::{Matrix3, Vector3};

use crate::control::{AttitudeControl, AttitudeMode};
use crate::frames::{quat_from_dcm, skew};

/// The controller, with its gains resolved.
#[derive(Debug, Clone)]
pub struct Attitude {
    pub mode: AttitudeMode,
    /// ωn² and 2ζωn.
    kp: f64,
    kd: f64,
    pub max_torque: Vector3<f64>,
    inertia: Vector3<f64>,
    /// The attachment axis a = ρ1/|ρ1| (B1): centroid towards P1 (ρ1 is
    /// `params.p1_offset_m`, P1 relative to the tug's centroid).
    axis_b1: Vector3<f64>,
}

/// The controller at one instant (B1 components).
#[derive(Debug, Clone, Copy, Default)]
pub struct AttitudeState {
    /// The unlimited PD torque.
    pub command: Vector3<f64>,
    /// The torque applied.
    pub torque: Vector3<f64>,
    /// Per axis: the command is applied (not held at a limit).
    pub linear: [bool; 3],
    /// The error e and the rate error ω_e.
    pub error: Vector3<f64>,
    pub rate_error: Vector3<f64>,
    /// Hold: the error quaternion (w ≥ 0). Point: b, the tether direction in B1.
    q_e: [f64; 4],
    b: Vector3<f64>,
    /// C1ᵀ ω_H.
    w_h_b1: Vector3<f64>,
}

impl Attitude {
    pub fn new(c: &AttitudeControl, inertia: Vector3<f64>, rho1_b1: &Vector3<f64>) -> Self {
        let w = c.natural_frequency_rad_s;
        let n = rho1_b1.norm();
        Self {
            mode: c.mode,
            kp: w * w,
            kd: 2.0 * c.damping_ratio * w,
            max_torque: Vector3::from(c.max_torque_n_m),
            inertia,
            // With no attachment offset there is no axis to point: the
            // error is then zero in point mode.
            axis_b1: if n > 0.0 { rho1_b1 / n } else { Vector3::zeros() },
        }
    }

    /// The controller's state. `dcm_n_h` and `w_h` (N) are the orbital
    /// frame's attitude and rotation, `tether_n` the unit tether vector from
    /// P1 to the node (N); `limits` = per axis (held at +max, held at −max)
    /// as frozen for a step, or None for the physical clamp.
    #[inline(never)]
    pub fn state(
        &self,
        dcm_n_b1: &Matrix3<f64>,
        w1: &Vector3<f64>,
        dcm_n_h: &Matrix3<f64>,
        w_h: &Vector3<f64>,
        tether_n: &Vector3<f64>,
        limits: Option<([bool; 3], [bool; 3])>,
    ) -> AttitudeState {
        let w_h_b1 = dcm_n_b1.transpose() * w_h;
        let rate_error = w1 - w_h_b1;
        let mut st = AttitudeState { rate_error, w_h_b1, ..Default::default() };
        st.error = match self.mode {
            AttitudeMode::HoldOrbital => {
                // The attitude relative to H, the shorter way round (w ≥ 0).
                let q = quat_from_dcm(&(dcm_n_h.transpose() * dcm_n_b1));
                st.q_e = q;
                2.0 * Vector3::new(q[1], q[2], q[3])
            }
            AttitudeMode::PointTether => {
                st.b = dcm_n_b1.transpose() * tether_n;
                st.b.cross(&self.axis_b1)
            }
        };
        st.command = -(self.kp * st.error + self.kd * rate_error).component_mul(&self.inertia);
        for i in 0..3 {
            let (hi, lo) = match limits {
                Some((hi, lo)) => (hi[i], lo[i]),
                None => (st.command[i] > self.max_torque[i], st.command[i] < -self.max_torque[i]),
            };
            st.linear[i] = !(hi || lo);
            st.torque[i] = if hi {
                self.max_torque[i]
            } else if lo {
                -self.max_torque[i]
            } else {
                st.command[i]
            };
        }
        st
    }

    /// The controller's rows of the Jacobian of ω̇1 = I1⁻¹(τ + …), for the
    /// axes that apply their command: ∂ω̇1/∂q1 = Q Ξ1, ∂ω̇1/∂ω1 = W and, in
    /// point mode, ∂ω̇1/∂d = ∂ω̇1/∂p = D.
    ///
    /// ∂ω̇1_i = −ωn² ∂e_i − 2ζωn ∂ω_e,i, with ∂ω_e/∂ω1 = I,
    /// ∂ω_e/∂q1 = −[C1ᵀω_H]×Ξ1 (H's dependence on r and ṙ left out, below
    /// ωn²/|v| ≈ 1e-5 1/(m s); its drift along the orbit, ωn²·n, is in
    /// `Model::add_orbit_drift`). Hold: e = 2 q_e,vec, a small body rotation
    /// δθ changes it by (q_e,0 I + [q_e,vec]×) δθ. Point: e = b × a = −[a]× b
    /// with b = C1ᵀ n: ∂b/∂q1 = ([b]× + C1ᵀ P [ρ1_N]× C1) Ξ1 and
    /// ∂b/∂d = ∂b/∂p = C1ᵀ P, P = (I − n nᵀ)/L.
    #[inline(never)]
    pub fn jacobian_blocks(
        &self,
        st: &AttitudeState,
        dcm_n_b1: &Matrix3<f64>,
        rho1_n: &Vector3<f64>,
        tether_n: &Vector3<f64>,
        tether_len: f64,
    ) -> (Matrix3<f64>, Matrix3<f64>, Option<Matrix3<f64>>) {
        let (kp, kd) = (self.kp, self.kd);
        let rate_q = skew(&st.w_h_b1) * kd;
        let (mut q, mut d) = match self.mode {
            AttitudeMode::HoldOrbital => {
                let qv = Vector3::new(st.q_e[1], st.q_e[2], st.q_e[3]);
                ((Matrix3::identity() * st.q_e[0] + skew(&qv)) * -kp + rate_q, None)
            }
            AttitudeMode::PointTether => {
                let c1t = dcm_n_b1.transpose();
                let proj = (Matrix3::identity() - tether_n * tether_n.transpose()) / tether_len;
                let sa = skew(&self.axis_b1) * kp;
                let db_dq = skew(&st.b) + c1t * proj * skew(rho1_n) * dcm_n_b1;
                (sa * db_dq + rate_q, Some(sa * c1t * proj))
            }
        };
        let mut w = Matrix3::identity() * -kd;
        for i in 0..3 {
            if !st.linear[i] {
                q.row_mut(i).fill(0.0);
                w.row_mut(i).fill(0.0);
                if let Some(d) = d.as_mut() {
                    d.row_mut(i).fill(0.0);
                }
            }
        }
        (q, w, d)
    }
}
