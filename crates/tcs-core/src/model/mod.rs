//! The tethered combination system: state, right-hand side and observables.
//!
//! # State (33 components, SI, all in N components unless said)
//!
//! | slice | symbol | meaning |
//! | --- | --- | --- |
//! | 0..3 | r | centroid O of tug and target (node left out), eqs. (5), (8) |
//! | 3..6 | v | barycentric velocity η1·ṙ1 + η2·ṙ2 |
//! | 6..9 | d | r2 − r1, integrated as its own state (eq. (6)), never as a difference of two 4.2e7 m positions |
//! | 9..12 | ḋ | |
//! | 12..15 | p | node P2 relative to the target centroid, r_P2 − r2 |
//! | 15..18 | ṗ | |
//! | 18..22 | q1 | unit quaternion \[w,x,y,z\], C(N←B1) |
//! | 22..25 | ω1 | absolute angular velocity of the tug, in B1 |
//! | 25..29 | q2 | C(N←B2) |
//! | 29..32 | ω2 | absolute angular velocity of the target, in B2 |
//! | 32 | m1 | tug mass, eq. (13) |
//!
//! Relative motion (d and p) is integrated in N components, which is eq. (7)
//! without its frame terms: the same physics, with no ω̇ of the osculating
//! orbit to compute. The differential gravity g(r + δ) − g(r) is evaluated in
//! a cancellation-free form ([`point_mass_gravity_difference`]).
//!
//! # Centroid and the node's mass
//! The paper's eq. (5) leaves the tensions out of the centroid's motion,
//! which holds only for a massless node (then T + ΣT_j = 0 by eq. (14)).
//! With a node of mass m_P2 the tensions on tug and target no longer cancel,
//! so this model adds them: `m·r̈ = m1·g(r1) + m2·g(r2) + F + T + ΣT_j`.
//! Because m1 decreases, the centroid shifts relative to the bodies:
//! `ṙ = v − η̇1·d` and `v̇ = Σforces/m − η̇1·ḋ` with η̇1 = ṁ1·m2/m², exact
//! for the centroid of the two remaining masses.
//!
//! # Cables (eqs. (15)–(18))
//! Tether (cable 0) and bridles (cables 1–4) are spring-dampers that only
//! pull. Each cable has a switching function `h = min(k·Δl, k·Δl + c·l̇)`:
//! it is taut iff h > 0. The right-hand side takes the cable modes as an
//! argument and uses, for a taut cable, the spring-damper value extended
//! smoothly beyond h = 0, so that within one integration step the
//! right-hand side is smooth; the driver locates h = 0 on the dense output
//! and restarts there with the other mode (see `sim`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

pub mod attitude;
pub mod cables;
pub mod gravity;
pub mod thrust;

pub use attitude::{Attitude, AttitudeState};
pub use cables::{CableState, BAND_PER_TOL, TENSION_BAND_M};
pub use gravity::point_mass_gravity_difference;
pub use thrust::{Thrust, ThrustState};

use crate::frames::{
    angle_between, dcm_bh_from_euler312, dcm_from_quat, dcm_nh, euler312_from_dcm_bh, quat_from_dcm, quat_rate,
    rotation_of_quat_change, skew,
};
use crate::params::{Derived, Params};
use crate::scenario::Scenario;

/// Number of state components.
pub const N: usize = 33;
/// The state vector.
pub type State = SVector<f64, N>;

/// Offsets of the state's parts.
pub mod idx {
    pub const R: usize = 0;
    pub const V: usize = 3;
    pub const D: usize = 6;
    pub const DD: usize = 9;
    pub const P: usize = 12;
    pub const PD: usize = 15;
    pub const Q1: usize = 18;
    pub const W1: usize = 22;
    pub const Q2: usize = 25;
    pub const W2: usize = 29;
    pub const M1: usize = 32;
}

/// Number of cables: the tether (0) and the four bridles (1..=4).
pub const CABLES: usize = 5;

/// Number of switching functions: the five cables (taut iff h > 0), then
/// the attitude controller's upper and lower torque limit per tug axis, then
/// the thrust feedback's upper and lower bound.
pub const SWITCHES: usize = CABLES + 8;

/// Indices of the switching functions after the cables.
pub mod sw {
    use super::CABLES;
    /// Tug axis i held at +max torque: `TORQUE_HI + i`.
    pub const TORQUE_HI: usize = CABLES;
    /// Tug axis i held at −max torque: `TORQUE_LO + i`.
    pub const TORQUE_LO: usize = CABLES + 3;
    pub const THRUST_HI: usize = CABLES + 6;
    pub const THRUST_LO: usize = CABLES + 7;
}

/// The modes frozen for one step: each switching function on (its value
/// above 0: a cable taut, a limit holding) or off, and the thrust
/// profile's piece. Indexing gives switch k's mode (`modes[c]` for cable c).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Modes {
    pub on: [bool; SWITCHES],
    pub piece: usize,
}

impl Modes {
    /// Every cable taut, no limit holding, the first profile piece.
    pub fn all_taut() -> Self {
        Self::with_cables([true; CABLES])
    }

    /// The given cable modes, no limit holding, the first profile piece.
    pub fn with_cables(taut: [bool; CABLES]) -> Self {
        let mut m = Self::default();
        m.on[..CABLES].copy_from_slice(&taut);
        m
    }

    /// The cables' modes.
    pub fn cables(&self) -> &[bool] {
        &self.on[..CABLES]
    }

    fn limits(&self) -> ([bool; 3], [bool; 3]) {
        (std::array::from_fn(|i| self.on[sw::TORQUE_HI + i]), std::array::from_fn(|i| self.on[sw::TORQUE_LO + i]))
    }
}

impl std::ops::Index<usize> for Modes {
    type Output = bool;
    fn index(&self, k: usize) -> &bool {
        &self.on[k]
    }
}

impl std::ops::IndexMut<usize> for Modes {
    fn index_mut(&mut self, k: usize) -> &mut bool {
        &mut self.on[k]
    }
}

fn v3(y: &State, i: usize) -> Vector3<f64> {
    Vector3::new(y[i], y[i + 1], y[i + 2])
}

fn q4(y: &State, i: usize) -> [f64; 4] {
    [y[i], y[i + 1], y[i + 2], y[i + 3]]
}

fn put3(y: &mut State, i: usize, v: &Vector3<f64>) {
    y[i] = v.x;
    y[i + 1] = v.y;
    y[i + 2] = v.z;
}

/// Positions, rates and rotations derived from a state.
#[derive(Debug, Clone)]
pub struct Kinematics {
    pub m1: f64,
    pub eta1: f64,
    pub eta2: f64,
    /// dη1/dt from the mass flow.
    pub eta1_dot: f64,
    pub r: Vector3<f64>,
    /// True centroid velocity ṙ = v − η̇1·d.
    pub r_dot: Vector3<f64>,
    pub r1: Vector3<f64>,
    pub r2: Vector3<f64>,
    pub d: Vector3<f64>,
    pub p: Vector3<f64>,
    /// C(N←B1), C(N←B2).
    pub dcm_n_b1: Matrix3<f64>,
    pub dcm_n_b2: Matrix3<f64>,
    pub w1: Vector3<f64>,
    pub w2: Vector3<f64>,
    /// Tether vector l = r_P2 − r_P1 (N).
    pub l: Vector3<f64>,
    /// Bridle vectors r_P2 − r_Dj (N), and the suspension points D_j in N
    /// relative to the target centroid.
    pub bridle_vec: [Vector3<f64>; 4],
    pub d_n: [Vector3<f64>; 4],
    /// ρ1 in N.
    pub rho1_n: Vector3<f64>,
    pub cables: [CableState; CABLES],
    /// The thrust's magnitude (its direction: [`Model::thrust_direction`]).
    pub thrust: ThrustState,
}

/// The model: parameters, derived constants and the thrust level.
#[derive(Debug, Clone)]
pub struct Model {
    pub params: Params,
    pub derived: Derived,
    pub thrust: Thrust,
    pub attitude: Option<Attitude>,
    /// The switching functions in use: the cables, then the controller's
    /// limits and the feedback's bounds where they exist.
    pub active_switches: Vec<usize>,
    inertia1: Vector3<f64>,
    inertia2: Vector3<f64>,
    /// Reciprocals of the principal inertias (the right-hand side
    /// multiplies: a division costs several multiplications' latency).
    inv_inertia1: Vector3<f64>,
    inv_inertia2: Vector3<f64>,
    /// Stiffness and damping per cable.
    k: [f64; CABLES],
    c: [f64; CABLES],
    natural: [f64; CABLES],
    /// The cable switches' hysteresis as a length (see [`TENSION_BAND_M`]).
    band_m: f64,
    /// I1⁻¹[ρ1]× (body frame): the map from a body-frame force at the
    /// tether's attachment point to the tug's angular acceleration.
    moment_map1: Matrix3<f64>,
}

impl Model {
    pub fn new(scenario: &Scenario) -> Self {
        let p = scenario.params.clone();
        let derived = Derived::new(&p, &scenario.thresholds);
        let kb = p.bridle_stiffness_n_m;
        let cb = p.bridle_damping_n_s_m;
        let lb = p.bridle_length_m;
        let inv_inertia1 = Vector3::from(p.tug_inertia_kg_m2).map(|x| 1.0 / x);
        let inv_inertia2 = Vector3::from(p.target_inertia_kg_m2).map(|x| 1.0 / x);
        let ctl = &scenario.control;
        let thrust = Thrust::new(scenario.thrust_n, ctl, &p, derived.mass_flow_per_n);
        let attitude =
            ctl.attitude.as_ref().map(|a| Attitude::new(a, Vector3::from(p.tug_inertia_kg_m2), &derived.rho1_b1));
        let mut active_switches: Vec<usize> = (0..CABLES).collect();
        if attitude.is_some() {
            active_switches.extend((0..3).flat_map(|i| [sw::TORQUE_HI + i, sw::TORQUE_LO + i]));
        }
        if thrust.feedback.is_some() {
            active_switches.extend([sw::THRUST_HI, sw::THRUST_LO]);
        }
        Self {
            thrust,
            attitude,
            active_switches,
            moment_map1: Matrix3::from_diagonal(&inv_inertia1) * skew(&derived.rho1_b1),
            inertia1: Vector3::from(p.tug_inertia_kg_m2),
            inertia2: Vector3::from(p.target_inertia_kg_m2),
            inv_inertia1,
            inv_inertia2,
            k: [derived.tether_k, kb, kb, kb, kb],
            c: [p.tether_damping_n_s_m, cb, cb, cb, cb],
            natural: [p.tether_length_m, lb, lb, lb, lb],
            band_m: TENSION_BAND_M.max(BAND_PER_TOL * scenario.tolerance.atol.max(scenario.tolerance.rtol)),
            params: p,
            derived,
        }
    }

    /// Stiffness of cable `i`.
    pub fn stiffness(&self, i: usize) -> f64 {
        self.k[i]
    }

    /// |ṁ1| (kg/s) at thrust magnitude `thrust_n`, eq. (13).
    pub fn mass_flow(&self, thrust_n: f64) -> f64 {
        thrust_n.abs() * self.derived.mass_flow_per_n
    }

    /// Everything geometric the right-hand side and the observables need,
    /// at time t: with `modes` frozen for a step (the right-hand side), or
    /// None for the physical modes (thrust bounds and torque limits
    /// clamped, the profile piece of t).
    pub fn kinematics(&self, t: f64, y: &State, modes: Option<&Modes>) -> Kinematics {
        let m1 = y[idx::M1];
        let m2 = self.params.target_mass_kg;
        let m = m1 + m2;
        let inv_m = 1.0 / m;
        let eta1 = m1 * inv_m;
        let eta2 = m2 * inv_m;
        let r = v3(y, idx::R);
        let v = v3(y, idx::V);
        let d = v3(y, idx::D);
        let dd = v3(y, idx::DD);
        let p = v3(y, idx::P);
        let pd = v3(y, idx::PD);
        let dcm_n_b1 = dcm_from_quat(q4(y, idx::Q1));
        let dcm_n_b2 = dcm_from_quat(q4(y, idx::Q2));
        let w1 = v3(y, idx::W1);
        let w2 = v3(y, idx::W2);

        let rho1 = self.derived.rho1_b1;
        let rho1_n = dcm_n_b1 * rho1;
        let rho1_dot_n = dcm_n_b1 * w1.cross(&rho1);
        // l = r_P2 − r_P1 = (r2 + p) − (r1 + ρ1) = d + p − ρ1.
        let l = d + p - rho1_n;
        let l_dot = dd + pd - rho1_dot_n;

        let mut cables = [CableState::default(); CABLES];
        cables[0] = self.cable(0, &l, &l_dot);
        let mut bridle_vec = [Vector3::zeros(); 4];
        let mut d_n = [Vector3::zeros(); 4];
        for j in 0..4 {
            let dj = &self.derived.bridle_points_b2[j];
            d_n[j] = dcm_n_b2 * dj;
            let dj_dot = dcm_n_b2 * w2.cross(dj);
            bridle_vec[j] = p - d_n[j];
            cables[j + 1] = self.cable(j + 1, &bridle_vec[j], &(pd - dj_dot));
        }
        let piece = modes.map_or_else(|| self.thrust.piece_at(t), |m| m.piece);
        let bounds = modes.map(|m| (m.on[sw::THRUST_HI], m.on[sw::THRUST_LO]));
        let thrust = self.thrust.state(t, piece, cables[0].rate, bounds);
        let eta1_dot = -self.mass_flow(thrust.magnitude) * m2 * inv_m * inv_m;
        let r_dot = v - eta1_dot * d;
        Kinematics {
            thrust,
            m1,
            eta1,
            eta2,
            eta1_dot,
            r,
            r_dot,
            r1: r - eta2 * d,
            r2: r + eta1 * d,
            d,
            p,
            dcm_n_b1,
            dcm_n_b2,
            w1,
            w2,
            l,
            bridle_vec,
            d_n,
            rho1_n,
            cables,
        }
    }

    /// Modes consistent with a state: taut iff h > 0. At an exactly natural,
    /// exactly still cable (h = 0, the reference start) the cable starts
    /// slack; the driver's switch location makes it taut as soon as h > 0.
    ///
    /// `t` picks the thrust profile's piece; `kin` should be the physical
    /// kinematics (`modes` None) at t.
    pub fn consistent_modes(&self, t: f64, kin: &Kinematics) -> Modes {
        self.modes_of(t, &self.switch_values(kin))
    }

    /// The modes at t whose switching values are `v`: each on iff > 0.
    fn modes_of(&self, t: f64, v: &[f64; SWITCHES]) -> Modes {
        let mut m = Modes { piece: self.thrust.piece_at(t), ..Modes::default() };
        for &k in &self.active_switches {
            m.on[k] = v[k] > 0.0;
        }
        m
    }

    /// The switching functions at one instant: each mode is on iff its
    /// value is > 0. Cables: h = min(k·Δl, k·Δl + c·l̇) (eqs. (15)–(16));
    /// torque limits: u_i − τmax_i and −τmax_i − u_i for the controller's
    /// command u; thrust bounds: F_cmd − F_max and F_min − F_cmd. Those not
    /// in use are −1.
    pub fn switch_values(&self, kin: &Kinematics) -> [f64; SWITCHES] {
        let mut v = [-1.0; SWITCHES];
        for (i, c) in kin.cables.iter().enumerate() {
            v[i] = c.switch_value(self.k[i]);
        }
        if let (Some(a), Some(st)) = (&self.attitude, self.attitude_state(kin, None)) {
            for i in 0..3 {
                v[sw::TORQUE_HI + i] = st.command[i] - a.max_torque[i];
                v[sw::TORQUE_LO + i] = -a.max_torque[i] - st.command[i];
            }
        }
        if let Some(fb) = &self.thrust.feedback {
            v[sw::THRUST_HI] = kin.thrust.command - fb.max_n;
            v[sw::THRUST_LO] = fb.min_n - kin.thrust.command;
        }
        v
    }

    /// The switching functions as the driver tests them in the modes
    /// `modes`: [`Model::switch_values`] with each cable's hysteresis ε
    /// ([`TENSION_BAND_M`]): a taut cable goes slack where h + ε ≤ 0, a
    /// slack one taut where min(k·Δl, T − ε) > 0
    /// ([`CableState::banded_switch_value`]). The controller's and the
    /// thrust's limits are as they are. A mode is on iff its value is > 0.
    pub fn switch_values_in(&self, kin: &Kinematics, modes: &Modes) -> [f64; SWITCHES] {
        let mut v = self.switch_values(kin);
        for (i, c) in kin.cables.iter().enumerate() {
            v[i] = c.banded_switch_value(self.k[i], self.tension_band_n(i), modes[i]);
        }
        v
    }

    /// Switching function k alone in the modes `modes` (see
    /// [`Model::switch_values_in`]).
    pub fn switch_value_in(&self, k: usize, kin: &Kinematics, modes: &Modes) -> f64 {
        if k < CABLES {
            kin.cables[k].banded_switch_value(self.k[k], self.tension_band_n(k), modes[k])
        } else {
            self.switch_values(kin)[k]
        }
    }

    /// Cable i's hysteresis ε (N): its stiffness times
    /// max([`TENSION_BAND_M`], [`BAND_PER_TOL`]·max(atol, rtol)).
    pub fn tension_band_n(&self, i: usize) -> f64 {
        self.k[i] * self.band_m
    }

    /// The modes after a located switch at t: every mode whose switching
    /// function in the old modes (see [`Model::switch_values_in`]) has
    /// left its sign flips, the others hold; `t` picks the thrust
    /// profile's piece. `kin` should be the physical kinematics at t.
    pub fn modes_after(&self, t: f64, kin: &Kinematics, old: &Modes) -> Modes {
        self.modes_of(t, &self.switch_values_in(kin, old))
    }

    /// The size of an excursion of switching function k past 0 that is
    /// taken for noise, not a switch (see `sim`): a nanometre of spring
    /// force for a cable, 1e-9 of the limit for the controller and the
    /// thrust bounds.
    pub fn switch_excursion(&self, k: usize, excursion_m: f64) -> f64 {
        if k < CABLES {
            return self.k[k] * excursion_m;
        }
        if k < sw::THRUST_HI {
            let a = self.attitude.as_ref().map_or(1.0, |a| a.max_torque[(k - sw::TORQUE_HI) % 3]);
            return 1e-9 * a;
        }
        1e-9 * self.thrust.feedback.as_ref().map_or(1.0, |f| f.max_n)
    }

    /// The Jacobian ∂f/∂y of [`Model::rhs`] with the cable modes frozen,
    /// analytic, for the linearly implicit methods (see [`FullJacobian`]).
    ///
    /// Every cable term comes from one 3×26 block per taut cable,
    /// D_i = ∂(T_i n_i)/∂x = G ∂u/∂x + H ∂u̇/∂x with, for a cable vector u
    /// (attachment to node), n = u/L, T = kΔl + c l̇ (eqs. (15)–(18)):
    /// G = ∂(Tn)/∂u = n (k nᵀ + c (u̇ − n l̇)ᵀ/L) + T (I − n nᵀ)/L and
    /// H = ∂(Tn)/∂u̇ = c n nᵀ. The tether has l = d + p − C1ρ1,
    /// l̇ = ḋ + ṗ − C1(ω1×ρ1); bridle j has u = p − C2D_j,
    /// u̇ = ṗ − C2(ω2×D_j). The rows then follow eqs. (5)–(7), (11)–(12)
    /// and (14): d̈ = ΣF_j/m2 − F_0/m1, p̈ = −F_0/m_P2 − ΣF_j (1/m_P2 + 1/m2),
    /// ω̇ = I⁻¹(Σ ρ × Cᵀ F − ω × Iω), q̇ = ½Ω(ω)q, v̇ ∋ ΣF/m; every q
    /// column as a 3×3 block times Ξ(q), from ∂(C v)/∂q = −C\[v\]×Ξ and
    /// ∂(Cᵀv)/∂q = \[Cᵀv\]×Ξ ([`crate::frames::rotation_of_quat_change`]).
    /// The bridles' moments are summed in N, τ = C2ᵀ Σ D_j × F_j, so that
    /// one C2ᵀ and one Ξ2 product serve the four bridles. Left out, being
    /// below 1e-7 1/s²: gravity and J2
    /// gradients (μ/r³ ≈ 5e-9), the gravity-gradient torque's gradient, the
    /// thrust direction's dependence on r and ṙ, the tug-mass column. The
    /// r and v columns' product with the orbit's own motion is not small;
    /// it goes into the stages through ∂f/∂t ([`Model::add_orbit_drift`]).
    ///
    /// The mitigations add: the thrust feedback's −g ê ⊗ ∂l̇/∂x (while no
    /// bound holds), a body-fixed thrust's turning with q1, the attitude
    /// controller's rows (see [`Attitude::jacobian_blocks`]), and the
    /// feedback's effect on the mass flow (∂ṁ1/∂x = g/(Isp g_e)·∂l̇/∂x,
    /// the mass row, solved after the core: without it a run with strong
    /// feedback used 2.1e-5 kg more or less fuel than a tight run, 2.2
    /// times the contract's tolerance). Left out, to keep the solve's
    /// structure (the centroid's position rows on v and d only): the
    /// feedback's effect on the centroid's shift η̇1 (∂ṙ/∂l̇ ≈ 7e-8·g·|d|
    /// ≈ 8e-6·g), far below what moves the dynamics within a step.
    pub fn jacobian(&self, t: f64, y: &State, modes: &Modes) -> FullJacobian {
        let mut jac = FullJacobian::default();
        self.jacobian_into(t, y, modes, &mut jac);
        jac
    }

    /// [`Model::jacobian`] written into `jac` (no 5 KB copy per step).
    pub fn jacobian_into(&self, t: f64, y: &State, modes: &Modes, jac: &mut FullJacobian) {
        self.jacobian_with(y, modes, &self.kinematics(t, y, Some(modes)), jac);
    }

    /// [`Model::jacobian_into`] from the kinematics at (t, y) in `modes`,
    /// already computed (the time enters through them only).
    #[expect(
        clippy::too_many_lines,
        reason = "the analytic Jacobian of eqs. 3-18 block by block, each block beside the term it derives"
    )]
    pub fn jacobian_with(&self, y: &State, modes: &Modes, kin: &Kinematics, jac: &mut FullJacobian) {
        let mp = self.params.node_mass_kg;
        let m1 = kin.m1;
        let m2 = self.params.target_mass_kg;
        let m = m1 + m2;
        let inv_m = 1.0 / m;
        let c0 = |i: usize| i - CORE0;
        let (q1, q2) = (q4(y, idx::Q1), q4(y, idx::Q2));
        let (xi1, xi2) = (rotation_of_quat_change(q1), rotation_of_quat_change(q2));
        let (w1, w2) = (kin.w1, kin.w2);
        let rho1 = self.derived.rho1_b1;
        let (inv_i1, inv_i2) = (Matrix3::from_diagonal(&self.inv_inertia1), Matrix3::from_diagonal(&self.inv_inertia2));

        jac.eta1_dot = kin.eta1_dot;
        jac.invalidate();
        jac.mass_row = kin.thrust.feedback_free;
        let (j, jv, jm) = (&mut jac.jcc, &mut jac.jvc, &mut jac.jm);
        // Slices, not `fill`: nalgebra's element iterator took half of this
        // function's time zeroing 700 entries.
        j.as_mut_slice().fill(0.0);
        jv.as_mut_slice().fill(0.0);
        jm.fill(0.0);
        // Adds a block of Σ D_i at core column `col` to the rows it feeds:
        // d̈ (α), p̈ (β) and v̇ (1/m).
        macro_rules! feed {
            ($blk:expr, $k:literal, $col:expr, $alpha:expr, $beta:expr) => {{
                let blk = $blk;
                let mut v = j.fixed_view_mut::<3, $k>(c0(idx::DD), $col);
                v += blk * $alpha;
                let mut v = j.fixed_view_mut::<3, $k>(c0(idx::PD), $col);
                v += blk * $beta;
                let mut v = jv.fixed_view_mut::<3, $k>(0, $col);
                v += blk * inv_m;
            }};
        }
        let cable_blocks = |i: usize| {
            let cs = &kin.cables[i];
            let n = cs.n;
            let nnt = n * n.transpose();
            let inv_l = 1.0 / cs.length;
            let g = n * (self.k[i] * n + (self.c[i] * inv_l) * (cs.vel - n * cs.rate)).transpose()
                + (Matrix3::identity() - nnt) * (cs.spring_damper * inv_l);
            (g, nnt * self.c[i], cs.spring_damper * n)
        };
        // hm = c·n nᵀ is of rank one: products with it are taken as
        // (c n)(nᵀ X).
        if modes[0] {
            let (g, hm, force) = cable_blocks(0);
            let n = kin.cables[0].n;
            let cn = self.c[0] * n;
            let (alpha, beta) = (-1.0 / m1, -1.0 / mp);
            let c1t = kin.dcm_n_b1.transpose();
            let t = self.moment_map1 * c1t;
            let c1n = c1t * n;
            // ∂F/∂q1 = −(g ∂(C1ρ1)/∂q1 + hm ∂(C1(ω1×ρ1))/∂q1) = X Ξ1, with
            // ∂(C1 v)/∂q1 = −C1[v]×Ξ1, C1[ρ1]× = [ρ1_N]× C1 and
            // nᵀC1[v]× = ((C1ᵀn) × v)ᵀ.
            let x_t = g * (skew(&kin.rho1_n) * kin.dcm_n_b1) + cn * c1n.cross(&w1.cross(&rho1)).transpose();
            let bq = x_t * xi1;
            // hm·C1·[ρ1]× = c n ((C1ᵀn) × ρ1)ᵀ.
            let arm = c1n.cross(&rho1);
            let bw = cn * arm.transpose();
            for (col, blk) in [(c0(idx::D), &g), (c0(idx::P), &g), (c0(idx::DD), &hm), (c0(idx::PD), &hm)] {
                feed!(blk, 3, col, alpha, beta);
            }
            feed!(bq, 4, c0(idx::Q1), alpha, beta);
            feed!(bw, 3, c0(idx::W1), alpha, beta);
            let tcn = t * cn;
            let (tg, th) = (t * g, tcn * n.transpose());
            let wr = c0(idx::W1);
            for (col, blk) in [(c0(idx::D), &tg), (c0(idx::P), &tg), (c0(idx::DD), &th), (c0(idx::PD), &th)] {
                j.fixed_view_mut::<3, 3>(wr, col).copy_from(blk);
            }
            // The moment arm turns with the tug: ∂(C1ᵀF)/∂q1.
            let tq = (t * x_t + self.moment_map1 * skew(&(c1t * force))) * xi1;
            j.fixed_view_mut::<3, 4>(wr, c0(idx::Q1)).copy_from(&tq);
            j.fixed_view_mut::<3, 3>(wr, c0(idx::W1)).copy_from(&(tcn * arm.transpose()));
        }
        if modes.cables()[1..].iter().any(|x| *x) {
            let (alpha, beta) = (1.0 / m2, -(1.0 / mp + 1.0 / m2));
            let c2 = &kin.dcm_n_b2;
            let c2t = c2.transpose();
            let (mut sg, mut sh, mut sw, mut sx) =
                (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
            // The bridles' moment about the target centroid, taken in N:
            // τ_B2 = C2ᵀ Σ_j D_j × F_j with D_j = C2 d_j, so its gradient is
            // C2ᵀ Σ_j ([D_j]× ∂F_j − [F_j]× ∂D_j) + ∂(C2ᵀ τ_N)/∂q2; every
            // q2 column is a 3×3 block times Ξ2 (∂D_j/∂q2 = −[D_j]× C2 Ξ2).
            let (mut pg, mut ph, mut pw, mut px) =
                (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
            let mut tau_n = Vector3::zeros();
            for jb in 0..4 {
                if !modes[jb + 1] {
                    continue;
                }
                let (g, hm, force) = cable_blocks(jb + 1);
                let n = kin.cables[jb + 1].n;
                let cn = self.c[jb + 1] * n;
                let dj = &self.derived.bridle_points_b2[jb];
                let big_d = kin.d_n[jb];
                let sd = skew(&big_d);
                let dc = sd * c2;
                let c2n = c2t * n;
                // ∂F_j/∂q2 = X_j Ξ2.
                let x_j = g * dc + cn * c2n.cross(&w2.cross(dj)).transpose();
                let arm = c2n.cross(dj);
                let bw = cn * arm.transpose();
                sg += g;
                sh += hm;
                sx += x_j;
                sw += bw;
                let dxn = big_d.cross(&cn);
                pg += sd * g;
                ph += dxn * n.transpose();
                px += sd * x_j + skew(&force) * dc;
                pw += dxn * arm.transpose();
                tau_n += big_d.cross(&force);
            }
            feed!(sg, 3, c0(idx::P), alpha, beta);
            feed!(sh, 3, c0(idx::PD), alpha, beta);
            feed!(sx * xi2, 4, c0(idx::Q2), alpha, beta);
            feed!(sw, 3, c0(idx::W2), alpha, beta);
            let wr = c0(idx::W2);
            let to_body = inv_i2 * c2t;
            j.fixed_view_mut::<3, 3>(wr, c0(idx::P)).copy_from(&(to_body * pg));
            j.fixed_view_mut::<3, 3>(wr, c0(idx::PD)).copy_from(&(to_body * ph));
            let tq = inv_i2 * (c2t * px + skew(&(c2t * tau_n))) * xi2;
            j.fixed_view_mut::<3, 4>(wr, c0(idx::Q2)).copy_from(&tq);
            j.fixed_view_mut::<3, 3>(wr, c0(idx::W2)).copy_from(&(to_body * pw));
        }
        // The mitigations' terms.
        if kin.thrust.feedback_free {
            let g = self.thrust.feedback.as_ref().map_or(0.0, |f| f.damping_n_s_m);
            let cs = &kin.cables[0];
            let n = cs.n;
            let c1t = kin.dcm_n_b1.transpose();
            let c1n = c1t * n;
            // ∂l̇/∂u = (u̇ − n l̇)ᵀ/L, ∂l̇/∂u̇ = nᵀ; u = d + p − C1ρ1,
            // u̇ = ḋ + ṗ − C1(ω1×ρ1) (as in the tether's block).
            let r_u = ((cs.vel - n * cs.rate) / cs.length).transpose();
            let r_q = (r_u * (skew(&kin.rho1_n) * kin.dcm_n_b1) + c1n.cross(&w1.cross(&rho1)).transpose()) * xi1;
            let r_w = c1n.cross(&rho1).transpose();
            let e = self.thrust_direction(kin) * -g;
            let alpha = -1.0 / m1;
            for col in [c0(idx::D), c0(idx::P)] {
                feed!(e * r_u, 3, col, alpha, 0.0);
            }
            for col in [c0(idx::DD), c0(idx::PD)] {
                feed!(e * n.transpose(), 3, col, alpha, 0.0);
            }
            feed!(e * r_q, 4, c0(idx::Q1), alpha, 0.0);
            feed!(e * r_w, 3, c0(idx::W1), alpha, 0.0);
            // The mass flow: ṁ1 = −|F|/(Isp g_e) with |F| = F0 − g·l̇, so
            // ∂ṁ1/∂x = g/(Isp g_e)·∂l̇/∂x.
            let gm = g * self.derived.mass_flow_per_n;
            for k in 0..3 {
                jm[c0(idx::D) + k] = gm * r_u[k];
                jm[c0(idx::P) + k] = gm * r_u[k];
                jm[c0(idx::DD) + k] = gm * n[k];
                jm[c0(idx::PD) + k] = gm * n[k];
                jm[c0(idx::W1) + k] = gm * r_w[k];
            }
            for k in 0..4 {
                jm[c0(idx::Q1) + k] = gm * r_q[k];
            }
        }
        if let Some(bq) = self.thrust.attitude_block(kin.thrust.magnitude, &kin.dcm_n_b1) {
            feed!(bq * xi1, 4, c0(idx::Q1), -1.0 / m1, 0.0);
        }
        if let (Some(a), Some(st)) = (&self.attitude, self.attitude_state(kin, Some(modes))) {
            let cs = &kin.cables[0];
            let (q, w, dp) = a.jacobian_blocks(&st, &kin.dcm_n_b1, &kin.rho1_n, &cs.n, cs.length);
            let wr = c0(idx::W1);
            let mut v = j.fixed_view_mut::<3, 4>(wr, c0(idx::Q1));
            v += q * xi1;
            let mut v = j.fixed_view_mut::<3, 3>(wr, c0(idx::W1));
            v += w;
            if let Some(dp) = dp {
                for col in [c0(idx::D), c0(idx::P)] {
                    let mut v = j.fixed_view_mut::<3, 3>(wr, col);
                    v += dp;
                }
            }
        }
        let eye = Matrix3::identity();
        j.fixed_view_mut::<3, 3>(c0(idx::D), c0(idx::DD)).copy_from(&eye);
        j.fixed_view_mut::<3, 3>(c0(idx::P), c0(idx::PD)).copy_from(&eye);
        // Attitudes: q̇ = ½Ω(ω)q, ω̇ ∋ −I⁻¹ ω × Iω.
        let quat_blocks = |q: [f64; 4], w: &Vector3<f64>| {
            let (a, b, c, d) = (q[0], q[1], q[2], q[3]);
            let dqq = nalgebra::Matrix4::new(
                0.0, -w.x, -w.y, -w.z, //
                w.x, 0.0, w.z, -w.y, //
                w.y, -w.z, 0.0, w.x, //
                w.z, w.y, -w.x, 0.0,
            ) * 0.5;
            let dqw = nalgebra::Matrix4x3::new(-b, -c, -d, a, -d, c, d, a, -b, -c, b, a) * 0.5;
            (dqq, dqw)
        };
        let gyro = |w: &Vector3<f64>, i: &Vector3<f64>| skew(w) * Matrix3::from_diagonal(i) - skew(&i.component_mul(w));
        for (qi, wi, q, w, inv, inertia) in
            [(idx::Q1, idx::W1, q1, &w1, &inv_i1, &self.inertia1), (idx::Q2, idx::W2, q2, &w2, &inv_i2, &self.inertia2)]
        {
            let (dqq, dqw) = quat_blocks(q, w);
            j.fixed_view_mut::<4, 4>(c0(qi), c0(qi)).copy_from(&dqq);
            j.fixed_view_mut::<4, 3>(c0(qi), c0(wi)).copy_from(&dqw);
            let mut v = j.fixed_view_mut::<3, 3>(c0(wi), c0(wi));
            v -= inv * gyro(w, inertia);
        }
        // Terms that cancel by symmetry (the four bridles' moments on an
        // in-plane motion) cancel in the right-hand side exactly but leave
        // ~1e-16 relative here, summed in another order; in the linear solve
        // they would seed the target's unstable out-of-plane mode (growth
        // ≈ 0.01 1/s) that the right-hand side itself never excites. Only
        // the rows that sum over cables hold such residues (< 1e-13 SI: the
        // largest entries, k/m_P2, are ~2e3); their smallest physical
        // entries are far above 1e-12 (SI), so those below it are zeroed.
        let flush = |x: &mut f64| {
            if x.abs() < 1e-12 {
                *x = 0.0
            }
        };
        for col in j.as_mut_slice().chunks_exact_mut(NC) {
            for r in [c0(idx::DD), c0(idx::PD), c0(idx::W1), c0(idx::W2)] {
                col[r..r + 3].iter_mut().for_each(flush);
            }
        }
        jv.as_mut_slice().iter_mut().for_each(flush);
    }

    /// Thrust vector F·ê (N): the paper's F·ŷ_H, ŷ_H from the centroid's r
    /// and ṙ, unless the scenario's `control` shapes or turns it.
    pub fn thrust_vector(&self, kin: &Kinematics) -> Vector3<f64> {
        if kin.thrust.magnitude == 0.0 {
            return Vector3::zeros();
        }
        kin.thrust.magnitude * self.thrust_direction(kin)
    }

    /// The thrust's unit direction (N): ŷ of H from the centroid's r and ṙ,
    /// or the tug's body +y axis. (Not part of [`Kinematics`]: the events
    /// evaluate kinematics far more often than the force.)
    pub fn thrust_direction(&self, kin: &Kinematics) -> Vector3<f64> {
        self.thrust.direction(&kin.r, &kin.r_dot, &kin.dcm_n_b1)
    }

    /// The attitude controller's state (None without one), with the
    /// torque limits frozen in `modes` or, with None, clamped. (Not part of
    /// [`Kinematics`], which stays small: it is built and copied far more
    /// often than the controller is asked.)
    pub fn attitude_state(&self, kin: &Kinematics, modes: Option<&Modes>) -> Option<AttitudeState> {
        self.attitude.as_ref().map(|a| {
            let w_h = kin.r.cross(&kin.r_dot) / kin.r.norm_squared();
            let dcm_n_h = dcm_nh(&kin.r, &kin.r_dot);
            a.state(&kin.dcm_n_b1, &kin.w1, &dcm_n_h, &w_h, &kin.cables[0].n, modes.map(|m| m.limits()))
        })
    }

    /// The right-hand side ẏ = f(t, y) with the modes frozen.
    /// Eqs. (5)–(7) (translation), (11)–(12) (attitude), (13) (mass),
    /// (14)–(18) (node and cables).
    pub fn rhs(&self, t: f64, y: &State, modes: &Modes, dy: &mut State) {
        self.rhs_with(y, modes, &self.kinematics(t, y, Some(modes)), dy);
    }

    /// [`Model::rhs`] from the kinematics at (t, y) in `modes`, already
    /// computed (the time enters through them only).
    pub fn rhs_with(&self, y: &State, modes: &Modes, kin: &Kinematics, dy: &mut State) {
        let m1 = kin.m1;
        let m2 = self.params.target_mass_kg;
        let m = m1 + m2;
        let mp = self.params.node_mass_kg;

        // Tension forces: on the tug at P1 (+T n_l), on the target at D_j (+T_j n_j);
        // the node feels the opposite of each (eq. (14)).
        let tension = |i: usize| {
            if modes[i] {
                kin.cables[i].spring_damper
            } else {
                0.0
            }
        };
        let f_tether = tension(0) * kin.cables[0].n;
        let mut f_bridle = [Vector3::zeros(); 4];
        let mut f_bridles = Vector3::zeros();
        for j in 0..4 {
            f_bridle[j] = tension(j + 1) * kin.cables[j + 1].n;
            f_bridles += f_bridle[j];
        }
        let f_thrust = self.thrust_vector(kin);

        let g1 = self.gravity(&kin.r1);
        let g21 = self.gravity_difference(&kin.r1, &kin.d);
        let g2 = g1 + g21;
        let gp2 = self.gravity_difference(&kin.r2, &kin.p);

        let dd = v3(y, idx::DD);
        let pd = v3(y, idx::PD);
        let (inv_m, inv_m1, inv_m2, inv_mp) = (1.0 / m, 1.0 / m1, 1.0 / m2, 1.0 / mp);
        let r_ddot_sum = (m1 * g1 + m2 * g2 + f_thrust + f_tether + f_bridles) * inv_m;
        put3(dy, idx::R, &kin.r_dot);
        put3(dy, idx::V, &(r_ddot_sum - kin.eta1_dot * dd));
        put3(dy, idx::D, &dd);
        put3(dy, idx::DD, &(g21 + f_bridles * inv_m2 - (f_thrust + f_tether) * inv_m1));
        put3(dy, idx::P, &pd);
        put3(dy, idx::PD, &(gp2 - (f_tether + f_bridles) * inv_mp - f_bridles * inv_m2));

        // Eq. (11)–(12): Euler's equations with tension moments.
        let f_tether_b1 = kin.dcm_n_b1.transpose() * f_tether;
        let mut m_t1 = self.derived.rho1_b1.cross(&f_tether_b1) + Vector3::from(self.params.tug_control_moment_n_m);
        if let Some(a) = self.attitude_state(kin, Some(modes)) {
            m_t1 += a.torque;
        }
        m_t1 += self.gravity_gradient_torque(&kin.dcm_n_b1, &kin.r1, &self.inertia1);
        let mut m_t2 = Vector3::zeros();
        for (dj, fj) in self.derived.bridle_points_b2.iter().zip(f_bridle.iter()) {
            m_t2 += dj.cross(&(kin.dcm_n_b2.transpose() * fj));
        }
        m_t2 += self.gravity_gradient_torque(&kin.dcm_n_b2, &kin.r2, &self.inertia2);
        let w1 = kin.w1;
        let w2 = kin.w2;
        let w1_dot = (m_t1 - w1.cross(&self.inertia1.component_mul(&w1))).component_mul(&self.inv_inertia1);
        let w2_dot = (m_t2 - w2.cross(&self.inertia2.component_mul(&w2))).component_mul(&self.inv_inertia2);
        let q1d = quat_rate(q4(y, idx::Q1), &w1);
        let q2d = quat_rate(q4(y, idx::Q2), &w2);
        for i in 0..4 {
            dy[idx::Q1 + i] = q1d[i];
            dy[idx::Q2 + i] = q2d[i];
        }
        put3(dy, idx::W1, &w1_dot);
        put3(dy, idx::W2, &w2_dot);
        dy[idx::M1] = -self.mass_flow(kin.thrust.magnitude);
    }

    /// ∂f/∂t at fixed state with the modes frozen (the thrust profile's
    /// slope): F0·ds/dt times ∂f/∂F, where F enters through the thrust
    /// force (v̇ += ê/m, d̈ −= ê/m1), the mass flow (ṁ1 = −F/(Isp g_e)) and
    /// the centroid's shift η̇1 (ṙ and v̇). False, with `ft` untouched,
    /// where f does not depend on t.
    pub fn time_derivative(&self, t: f64, y: &State, modes: &Modes, ft: &mut State) -> bool {
        if !self.thrust.time_dependent() {
            return false;
        }
        let kin = self.kinematics(t, y, Some(modes));
        let df = kin.thrust.magnitude_dt;
        ft.fill(0.0);
        if df == 0.0 {
            return true;
        }
        let m2 = self.params.target_mass_kg;
        let m = kin.m1 + m2;
        let e = self.thrust_direction(&kin);
        // η̇1 = −F·mpn·m2/m²: ∂η̇1/∂F.
        let deta = -self.derived.mass_flow_per_n * m2 / (m * m);
        put3(ft, idx::R, &(-deta * df * kin.d));
        put3(ft, idx::V, &(df * (e / m - deta * v3(y, idx::DD))));
        put3(ft, idx::DD, &(-df / kin.m1 * e));
        ft[idx::M1] = -df * self.derived.mass_flow_per_n;
        true
    }

    /// Adds to `ft` the drift of f along the centroid's orbit at a fixed
    /// core state: J_rv·f_rv = ∂f/∂r·ṙ + ∂f/∂v·v̇ (`f0` = f(t, y)), in every
    /// row but ṙ's. The linearly implicit methods' Jacobian leaves these
    /// columns out (see [`Model::jacobian`]: the gravity gradient, the
    /// orbital thrust direction ŷ_H, the gravity difference, the attitude
    /// hold's frame H, each entry ≤ 1e-7 1/s² or 1/(m s), kept out so that
    /// the solve stays structured); ∂ṙ/∂v = I is in the solve already,
    /// hence ṙ's rows stay zero. Small entries, large products: times
    /// ṙ ≈ 3 km/s and v̇ ≈ 0.22 m/s² the drift is not small. Frame H turns
    /// at n ≈ 7.3e-5 rad/s, so the hold law's error e drifts at ω_H and
    /// ω̇1 at ωn²·n (7.3e-7 rad/s² at ωn = 0.1 rad/s); ŷ_H's turning moves
    /// d̈ by F·n/m1; left out of the stages, they alone set the step
    /// (Table 3's reorbit with the hold: 103 839 steps of 0.8 s on ω1).
    ///
    /// (r, v) move at the orbital rate, slowly on the scale of any step, so
    /// on a step the coupling acts as an explicit time dependence:
    /// J_rv·k_rv ≈ h·J_rv·f_rv in each stage, and adding J_rv·f_rv to ∂f/∂t
    /// (Hairer & Wanner, *Solving Ordinary Differential Equations II*,
    /// IV.7, eq. (7.25)) puts back the stages' γ_i·h²·J·f terms; what
    /// remains is O(h³) in products of J_rv with the orbit's own
    /// derivatives (J_rv·∂f_rv/∂y·f), ≤ 1e-10 per s³ here.
    ///
    /// A forward difference over [`ORBIT_DRIFT_STEP_S`] of the frozen-mode
    /// right-hand side (one evaluation): exact for every source of r and v
    /// dependence the model has or gains, its truncation ε·n/2 ≈ 4e-5 of
    /// the drift (the second derivative along the orbit is n times the
    /// first), its rounding 1e-16·|f|/ε.
    pub fn add_orbit_drift(&self, t: f64, y: &State, modes: &Modes, f0: &State, ft: &mut State) {
        self.add_orbit_drift_over(ORBIT_DRIFT_STEP_S, t, y, modes, f0, ft);
    }

    /// [`Model::add_orbit_drift`] over a difference step of `eps` seconds.
    fn add_orbit_drift_over(&self, eps: f64, t: f64, y: &State, modes: &Modes, f0: &State, ft: &mut State) {
        let mut ys = *y;
        for k in 0..6 {
            ys[idx::R + k] += eps * f0[idx::R + k];
        }
        let mut fs = State::zeros();
        self.rhs(t, &ys, modes, &mut fs);
        for i in idx::V..N {
            ft[i] += (fs[i] - f0[i]) / eps;
        }
    }

    /// The initial state of a scenario (docs/model.md, "Reference state" and
    /// "How deviations build the initial state").
    pub fn initial_state(&self, scenario: &Scenario) -> State {
        let p = &self.params;
        let dv = &scenario.deviation;
        let rad = std::f64::consts::PI / 180.0;
        let r = Vector3::new(p.a0_m, 0.0, 0.0);
        let v = Vector3::new(0.0, (p.mu_m3_s2 / p.a0_m).sqrt(), 0.0);
        let dcm_n_h = dcm_nh(&r, &v);
        // Angular velocity of H (N): the orbit rate about ẑ.
        let w_h = r.cross(&v) / r.norm_squared();

        let c1_bh = dcm_bh_from_euler312(dv.tug_euler_deg.map(|x| x * rad));
        let c2_bh = dcm_bh_from_euler312(dv.target_euler_deg.map(|x| x * rad));
        let dcm_n_b1 = dcm_n_h * c1_bh.transpose();
        let dcm_n_b2 = dcm_n_h * c2_bh.transpose();

        let [th, ph] = dv.swing_deg.map(|x| x * rad);
        let len = p.tether_length_m + dv.tether_elongation_m;
        // Eq. (1).
        let l_h = len * Vector3::new(th.sin() * ph.cos(), -th.cos() * ph.cos(), -ph.sin());
        let l_n = dcm_n_h * l_h;
        let rho1_n = dcm_n_b1 * self.derived.rho1_b1;
        let p_n = dcm_n_b2 * self.derived.node_offset_b2;
        let d = rho1_n + l_n - p_n;

        // Rates relative to H in the body frame, plus H's own rotation.
        let w1 = Vector3::from(dv.tug_rate_deg_s.map(|x| x * rad)) + dcm_n_b1.transpose() * w_h;
        let w2 = Vector3::from(dv.target_rate_deg_s.map(|x| x * rad)) + dcm_n_b2.transpose() * w_h;
        // ḋ0 is given in H; in N the frame rotation is added.
        let dd = dcm_n_h * Vector3::from(dv.rel_velocity_m_s) + w_h.cross(&d);
        // The node starts moving rigidly with the target.
        let pd = dcm_n_b2 * w2.cross(&self.derived.node_offset_b2);

        // The state holds the barycentric velocity; the centroid's own
        // velocity ṙ = v − η̇1·d is the circular one of Table 2.
        let m = p.tug_mass_kg + p.target_mass_kg;
        let mut y = State::zeros();
        put3(&mut y, idx::R, &r);
        put3(&mut y, idx::V, &v);
        put3(&mut y, idx::D, &d);
        put3(&mut y, idx::DD, &dd);
        put3(&mut y, idx::P, &p_n);
        put3(&mut y, idx::PD, &pd);
        let q1 = quat_from_dcm(&dcm_n_b1);
        let q2 = quat_from_dcm(&dcm_n_b2);
        for i in 0..4 {
            y[idx::Q1 + i] = q1[i];
            y[idx::Q2 + i] = q2[i];
        }
        put3(&mut y, idx::W1, &w1);
        put3(&mut y, idx::W2, &w2);
        y[idx::M1] = p.tug_mass_kg;
        // The thrust at t = 0 (its profile's first value, the feedback on
        // the initial length rate, which does not depend on v) sets η̇1.
        let f0 = self.kinematics(0.0, &y, None).thrust.magnitude;
        let eta1_dot = -self.mass_flow(f0) * p.target_mass_kg / (m * m);
        put3(&mut y, idx::V, &(v + eta1_dot * d));
        y
    }

    /// The tether's physical tension (N) and elongation (m) alone, as
    /// [`Model::observe`] gives them, at a fraction of its cost.
    pub fn tether_tension_elongation(&self, y: &State) -> (f64, f64) {
        // (Independent of time and thrust: geometry only.)
        let dcm_n_b1 = dcm_from_quat(q4(y, idx::Q1));
        let rho1 = self.derived.rho1_b1;
        let w1 = v3(y, idx::W1);
        let l = v3(y, idx::D) + v3(y, idx::P) - dcm_n_b1 * rho1;
        let l_dot = v3(y, idx::DD) + v3(y, idx::PD) - dcm_n_b1 * w1.cross(&rho1);
        let c = self.cable(0, &l, &l_dot);
        (c.tension(self.k[0]), c.elongation)
    }

    /// Everything a user looks at, at one instant.
    pub fn observe(&self, t: f64, y: &State) -> Observables {
        self.observe_with(t, &self.kinematics(t, y, None))
    }

    /// [`Model::observe`] from kinematics already computed.
    pub fn observe_with(&self, t: f64, kin: &Kinematics) -> Observables {
        let dcm_n_h = dcm_nh(&kin.r, &kin.r_dot);
        let dcm_h_n = dcm_n_h.transpose();
        let l_h = dcm_h_n * kin.l;
        let l_len = kin.cables[0].length;
        let theta = l_h.x.atan2(-l_h.y);
        let phi = (-l_h.z / l_len).clamp(-1.0, 1.0).asin();
        let euler1 = euler312_from_dcm_bh(&(kin.dcm_n_b1.transpose() * dcm_n_h));
        let euler2 = euler312_from_dcm_bh(&(kin.dcm_n_b2.transpose() * dcm_n_h));
        let rho2_n = kin.dcm_n_b2 * Vector3::y();
        let psi1 = angle_between(&kin.l, &kin.rho1_n);
        let psi2 = angle_between(&(-kin.l), &rho2_n);
        let (a, e) = osculating_a_e(self.params.mu_m3_s2, &kin.r, &kin.r_dot);
        let mut bridle_tension = [0.0; 4];
        let mut bridle_elongation = [0.0; 4];
        for j in 0..4 {
            bridle_tension[j] = kin.cables[j + 1].tension(self.k[j + 1]);
            bridle_elongation[j] = kin.cables[j + 1].elongation;
        }
        Observables {
            t_s: t,
            tether_tension_n: kin.cables[0].tension(self.k[0]),
            bridle_tension_n: bridle_tension,
            tether_length_m: l_len,
            tether_elongation_m: kin.cables[0].elongation,
            bridle_elongation_m: bridle_elongation,
            theta_rad: theta,
            phi_rad: phi,
            tug_euler_rad: euler1,
            target_euler_rad: euler2,
            psi1_rad: psi1,
            psi2_rad: psi2,
            distance_m: kin.d.norm(),
            tug_mass_kg: kin.m1,
            a_m: a,
            e,
            perigee_radius_m: a * (1.0 - e),
            thrust_n: kin.thrust.magnitude,
            tug_control_torque_n_m: {
                let mut m = Vector3::from(self.params.tug_control_moment_n_m);
                if let Some(a) = self.attitude_state(kin, None) {
                    m += a.torque;
                }
                m.into()
            },
        }
    }

    /// Mechanical energy (J) of tug, target and node: translational and
    /// rotational kinetic energy, point-mass gravitational potential and the
    /// cables' spring energy (½kΔl² for Δl > 0). Conserved when thrust,
    /// damping, J2 and the gravity-gradient torque are off.
    pub fn energy(&self, y: &State) -> f64 {
        let kin = self.kinematics(0.0, y, None);
        let mu = self.params.mu_m3_s2;
        let m2 = self.params.target_mass_kg;
        let mp = self.params.node_mass_kg;
        let v = v3(y, idx::V);
        let dd = v3(y, idx::DD);
        let pd = v3(y, idx::PD);
        let v1 = v - kin.eta2 * dd;
        let v2 = v + kin.eta1 * dd;
        let vp = v2 + pd;
        let rp = kin.r2 + kin.p;
        let mut e = 0.5 * (kin.m1 * v1.norm_squared() + m2 * v2.norm_squared() + mp * vp.norm_squared());
        e -= mu * (kin.m1 / kin.r1.norm() + m2 / kin.r2.norm() + mp / rp.norm());
        e += 0.5 * kin.w1.dot(&self.inertia1.component_mul(&kin.w1));
        e += 0.5 * kin.w2.dot(&self.inertia2.component_mul(&kin.w2));
        for (i, c) in kin.cables.iter().enumerate() {
            if c.elongation > 0.0 {
                e += 0.5 * self.k[i] * c.elongation * c.elongation;
            }
        }
        e
    }

    /// Total angular momentum about the Earth's centre (N), kg m²/s.
    pub fn angular_momentum(&self, y: &State) -> Vector3<f64> {
        let kin = self.kinematics(0.0, y, None);
        let m2 = self.params.target_mass_kg;
        let mp = self.params.node_mass_kg;
        let v = v3(y, idx::V);
        let dd = v3(y, idx::DD);
        let pd = v3(y, idx::PD);
        let v1 = v - kin.eta2 * dd;
        let v2 = v + kin.eta1 * dd;
        let rp = kin.r2 + kin.p;
        let mut h = kin.m1 * kin.r1.cross(&v1) + m2 * kin.r2.cross(&v2) + mp * rp.cross(&(v2 + pd));
        h += kin.dcm_n_b1 * self.inertia1.component_mul(&kin.w1);
        h += kin.dcm_n_b2 * self.inertia2.component_mul(&kin.w2);
        h
    }
}

/// The time step ε of [`Model::add_orbit_drift`]'s difference: the
/// centroid moved by ε·(ṙ, v̇), 3 km along an orbit of 42 164 km.
pub const ORBIT_DRIFT_STEP_S: f64 = 1.0;

/// First state of the "core" block (d, ḋ, p, ṗ, q1, ω1, q2, ω2) and its size.
pub const CORE0: usize = idx::D;
pub const NC: usize = idx::M1 - CORE0;
type CoreRows3 = SMatrix<f64, 3, NC>;

/// The Jacobian of [`Model::jacobian`] and the solve of (s·I − J) z = x a
/// linearly implicit stage needs.
///
/// Structure used by the solve: the tug mass row is zero; the centroid's
/// velocity rows depend on the core (cable forces) only and its position
/// rows on v and d; in the core, the position rows are ḋ = ḋ, ṗ = ṗ and
/// q̇ = ½Ω(ω)q (q and ω of the same body). So the positions are
/// eliminated: z_d = (x_d + z_ḋ)/s, z_p = (x_p + z_ṗ)/s,
/// z_q = M⁻¹(x_q + J_qω z_ω) with M = sI − J_qq (4×4), leaving one 12×12
/// system in the velocities (ḋ, ṗ, ω1, ω2), factorised once per shift s:
/// S = sI − J_vv − (J_vd E_ḋ + J_vp E_ṗ)/s − Σ J_vq M⁻¹ J_qω E_ω.
#[derive(Debug, Clone)]
pub struct FullJacobian {
    pub jcc: SMatrix<f64, NC, NC>,
    pub jvc: CoreRows3,
    /// ∂ṁ1/∂(core states): the thrust feedback's effect on the mass flow
    /// (zero without it). The mass row is solved after the core, which
    /// does not depend on m1 in the solve.
    pub jm: [f64; NC],
    /// Whether `jm` holds anything (the feedback acting at J's point).
    mass_row: bool,
    pub eta1_dot: f64,
    shift: f64,
    /// Valid while `shift` is not NaN.
    factors: Factors,
}

/// Local core indices of the velocity states (ḋ, ṗ, ω1, ω2).
/// (Every local index below is derived from [`idx`]: the solve follows the
/// state layout, it does not repeat it.)
const VEL: [usize; 12] = {
    let mut v = [0; 12];
    let mut k = 0;
    while k < 3 {
        v[k] = LDD + k;
        v[3 + k] = LPD + k;
        v[6 + k] = LW1 + k;
        v[9 + k] = LW2 + k;
        k += 1;
    }
    v
};
const LD: usize = idx::D - CORE0;
const LDD: usize = idx::DD - CORE0;
const LP: usize = idx::P - CORE0;
const LPD: usize = idx::PD - CORE0;
const LQ1: usize = idx::Q1 - CORE0;
const LW1: usize = idx::W1 - CORE0;
const LQ2: usize = idx::Q2 - CORE0;
const LW2: usize = idx::W2 - CORE0;

#[derive(Debug, Clone, Default)]
struct Factors {
    lu: Lu12,
    m1_inv: nalgebra::Matrix4<f64>,
    m2_inv: nalgebra::Matrix4<f64>,
    /// The positions' right-hand sides into the velocity system:
    /// [J_vd/s, J_vp/s, J_vq1 M1⁻¹, J_vq2 M2⁻¹] (12×14).
    kpos: [[f64; 12]; 14],
    /// M⁻¹ J_qω for each body (4×3).
    mw1: nalgebra::Matrix4x3<f64>,
    mw2: nalgebra::Matrix4x3<f64>,
}

/// LU factorisation with partial pivoting of a 12×12 matrix on plain
/// arrays (nalgebra's generic LU spent twice as long on this size).
/// Stored by columns (`col[j][i]` = entry (i, j) of L\U), so that both
/// substitutions run column-oriented: each step updates the remaining
/// entries independently (vectorised, pipelined) instead of summing a
/// dependent chain of products per row, which was latency-bound.
#[derive(Debug, Clone, Default)]
struct Lu12 {
    col: [[f64; 12]; 12],
    piv: [usize; 12],
    /// 1/U_jj (1 where U_jj = 0): the back substitution multiplies, its
    /// chain of dependent divisions having been the solve's main cost.
    inv_diag: [f64; 12],
}

impl Lu12 {
    /// Factorises m into self.
    fn factor(&mut self, mut a: [[f64; 12]; 12]) {
        let mut piv = [0; 12];
        for k in 0..12 {
            let mut p = k;
            for i in k + 1..12 {
                if a[i][k].abs() > a[p][k].abs() {
                    p = i;
                }
            }
            piv[k] = p;
            a.swap(k, p);
            let d = a[k][k];
            if d == 0.0 {
                continue;
            }
            let inv_d = 1.0 / d;
            let (top, rest) = a.split_at_mut(k + 1);
            let rk = &top[k];
            for ri in rest.iter_mut() {
                let l = ri[k] * inv_d;
                ri[k] = l;
                if l != 0.0 {
                    for j in k + 1..12 {
                        ri[j] -= l * rk[j];
                    }
                }
            }
        }
        for (i, row) in a.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                self.col[j][i] = *x;
            }
        }
        self.piv = piv;
        for (j, d) in self.inv_diag.iter_mut().enumerate() {
            let u = self.col[j][j];
            *d = if u != 0.0 { 1.0 / u } else { 1.0 };
        }
    }

    fn solve(&self, mut x: [f64; 12]) -> [f64; 12] {
        for k in 0..12 {
            x.swap(k, self.piv[k]);
        }
        // L (unit diagonal), column by column.
        for j in 0..11 {
            let xj = x[j];
            let c = &self.col[j];
            for i in j + 1..12 {
                x[i] -= c[i] * xj;
            }
        }
        // U, column by column from the last.
        for j in (0..12).rev() {
            let c = &self.col[j];
            let xj = x[j] * self.inv_diag[j];
            x[j] = xj;
            for i in 0..j {
                x[i] -= c[i] * xj;
            }
        }
        x
    }
}

impl Default for FullJacobian {
    fn default() -> Self {
        Self {
            jcc: SMatrix::zeros(),
            jvc: CoreRows3::zeros(),
            jm: [0.0; NC],
            mass_row: false,
            eta1_dot: 0.0,
            shift: f64::NAN,
            factors: Factors::default(),
        }
    }
}

impl FullJacobian {
    /// Forgets the factorisation (the matrix is about to change).
    fn invalidate(&mut self) {
        self.shift = f64::NAN;
    }

    /// The dense 33×33 matrix (tests and diagnostics).
    pub fn dense(&self) -> SMatrix<f64, N, N> {
        let mut j = SMatrix::<f64, N, N>::zeros();
        j.fixed_view_mut::<NC, NC>(CORE0, CORE0).copy_from(&self.jcc);
        j.fixed_view_mut::<3, NC>(idx::V, CORE0).copy_from(&self.jvc);
        j.fixed_view_mut::<3, 3>(idx::R, idx::V).copy_from(&Matrix3::identity());
        j.fixed_view_mut::<3, 3>(idx::R, idx::D).copy_from(&(Matrix3::identity() * -self.eta1_dot));
        for (k, a) in self.jm.iter().enumerate() {
            j[(idx::M1, CORE0 + k)] = *a;
        }
        j
    }

    fn factor(jcc: &SMatrix<f64, NC, NC>, s: f64, out: &mut Factors) {
        let j = jcc;
        let inv_s = 1.0 / s;
        let minv = |q0: usize| {
            let m = nalgebra::Matrix4::identity() * s - j.fixed_view::<4, 4>(q0, q0);
            m.try_inverse().unwrap_or_else(|| nalgebra::Matrix4::identity() / s)
        };
        let (m1_inv, m2_inv) = (minv(LQ1), minv(LQ2));
        // Eliminated positions: ḋ columns 0..3, ṗ 3..6, ω1 6..9, ω2 9..12.
        let mw1 = m1_inv * j.fixed_view::<4, 3>(LQ1, LW1);
        let mw2 = m2_inv * j.fixed_view::<4, 3>(LQ2, LW2);
        // Plain loops on the column-major storage (nalgebra's small
        // temporaries cost more than the arithmetic here).
        let js = j.as_slice();
        let at = |r: usize, c: usize| js[c * NC + r];
        let mut sm = [[0.0; 12]; 12];
        for (a, &ra) in VEL.iter().enumerate() {
            let row = &mut sm[a];
            for (x, &cb) in row.iter_mut().zip(VEL.iter()) {
                *x = -at(ra, cb);
            }
            row[a] += s;
            for k in 0..3 {
                let (jd, jp) = (at(ra, LD + k) * inv_s, at(ra, LP + k) * inv_s);
                row[k] -= jd;
                row[3 + k] -= jp;
                out.kpos[k][a] = jd;
                out.kpos[3 + k][a] = jp;
            }
            let q1r: [f64; 4] = std::array::from_fn(|l| at(ra, LQ1 + l));
            let q2r: [f64; 4] = std::array::from_fn(|l| at(ra, LQ2 + l));
            for k in 0..3 {
                let (mut c1, mut c2) = (0.0, 0.0);
                for l in 0..4 {
                    c1 += q1r[l] * mw1[(l, k)];
                    c2 += q2r[l] * mw2[(l, k)];
                }
                row[6 + k] -= c1;
                row[9 + k] -= c2;
            }
            for k in 0..4 {
                let (mut k1, mut k2) = (0.0, 0.0);
                for l in 0..4 {
                    k1 += q1r[l] * m1_inv[(l, k)];
                    k2 += q2r[l] * m2_inv[(l, k)];
                }
                out.kpos[6 + k][a] = k1;
                out.kpos[10 + k][a] = k2;
            }
        }
        out.lu.factor(sm);
        out.m1_inv = m1_inv;
        out.m2_inv = m2_inv;
        out.mw1 = mw1;
        out.mw2 = mw2;
    }

    /// Solves (s·I − J) z = x in place.
    pub fn solve_shifted(&mut self, s: f64, x: &mut State) {
        // `shift` is NaN until the first factorisation and after a new J.
        if self.shift != s {
            Self::factor(&self.jcc, s, &mut self.factors);
            self.shift = s;
        }
        let f = &self.factors;
        // Plain loops over columns (axpy form): they vectorise, where
        // nalgebra's generic small products did not.
        let mut xpos = [0.0; 14];
        xpos[0..3].copy_from_slice(&x.as_slice()[idx::D..idx::D + 3]);
        xpos[3..6].copy_from_slice(&x.as_slice()[idx::P..idx::P + 3]);
        xpos[6..10].copy_from_slice(&x.as_slice()[idx::Q1..idx::Q1 + 4]);
        xpos[10..14].copy_from_slice(&x.as_slice()[idx::Q2..idx::Q2 + 4]);
        let mut rhs = [0.0; 12];
        for (r, &k) in rhs.iter_mut().zip(VEL.iter()) {
            *r = x[CORE0 + k];
        }
        for (col, &xk) in f.kpos.iter().zip(xpos.iter()) {
            for (r, c) in rhs.iter_mut().zip(col.iter()) {
                *r += c * xk;
            }
        }
        let zv = f.lu.solve(rhs);
        let inv_s = 1.0 / s;
        let mut zc = [0.0; NC];
        for k in 0..3 {
            zc[LD + k] = (xpos[k] + zv[k]) * inv_s;
            zc[LDD + k] = zv[k];
            zc[LP + k] = (xpos[3 + k] + zv[3 + k]) * inv_s;
            zc[LPD + k] = zv[3 + k];
            zc[LW1 + k] = zv[6 + k];
            zc[LW2 + k] = zv[9 + k];
        }
        for r in 0..4 {
            let mut a = 0.0;
            let mut b = 0.0;
            for k in 0..4 {
                a += f.m1_inv[(r, k)] * xpos[6 + k];
                b += f.m2_inv[(r, k)] * xpos[10 + k];
            }
            for k in 0..3 {
                a += f.mw1[(r, k)] * zv[6 + k];
                b += f.mw2[(r, k)] * zv[9 + k];
            }
            zc[LQ1 + r] = a;
            zc[LQ2 + r] = b;
        }
        let mut jz = [0.0; 3];
        for (col, &z) in self.jvc.column_iter().zip(zc.iter()) {
            for (a, c) in jz.iter_mut().zip(col.iter()) {
                *a += c * z;
            }
        }
        for k in 0..3 {
            let zv_c = (x[idx::V + k] + jz[k]) * inv_s;
            x[idx::R + k] = (x[idx::R + k] + zv_c - zc[LD + k] * self.eta1_dot) * inv_s;
            x[idx::V + k] = zv_c;
        }
        x.as_mut_slice()[CORE0..CORE0 + NC].copy_from_slice(&zc);
        // (The mass row is zero without thrust feedback: no work then.)
        let dm: f64 = if self.mass_row { self.jm.iter().zip(zc.iter()).map(|(a, z)| a * z).sum() } else { 0.0 };
        x[idx::M1] = (x[idx::M1] + dm) * inv_s;
    }
}

/// Osculating semi-major axis and eccentricity of (r, v) about μ.
pub fn osculating_a_e(mu: f64, r: &Vector3<f64>, v: &Vector3<f64>) -> (f64, f64) {
    let rn = r.norm();
    let v2 = v.norm_squared();
    let a = 1.0 / (2.0 / rn - v2 / mu);
    let e_vec = ((v2 - mu / rn) * r - r.dot(v) * v) / mu;
    (a, e_vec.norm())
}

/// The observables of one instant, SI (angles in rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observables {
    pub t_s: f64,
    pub tether_tension_n: f64,
    pub bridle_tension_n: [f64; 4],
    pub tether_length_m: f64,
    /// Δl = l − l̃.
    pub tether_elongation_m: f64,
    pub bridle_elongation_m: [f64; 4],
    /// In-plane swing angle θ = atan2(l_x, −l_y) in H, wrapped to (−π, π].
    pub theta_rad: f64,
    /// Out-of-plane swing angle φ = asin(−l_z/l).
    pub phi_rad: f64,
    /// 3-1-2 Euler angles [α, β, γ] of the tug relative to H.
    pub tug_euler_rad: [f64; 3],
    pub target_euler_rad: [f64; 3],
    /// Eq. (2): tether to tug, tether to target.
    pub psi1_rad: f64,
    pub psi2_rad: f64,
    /// |d|, centroid distance.
    pub distance_m: f64,
    pub tug_mass_kg: f64,
    pub a_m: f64,
    pub e: f64,
    pub perigee_radius_m: f64,
    /// Thrust magnitude (N).
    pub thrust_n: f64,
    /// Control moment on the tug, B1 (N·m): `params.tug_control_moment_n_m`
    /// plus the attitude controller's torque.
    pub tug_control_torque_n_m: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cancellation-free difference agrees with a direct difference in
    /// 128-bit-like precision obtained by scaling (both evaluated near Earth
    /// where the direct form is still accurate to ~1e-10 relative).
    #[test]
    fn gravity_difference_matches_direct_form() {
        let mu: f64 = 3.986e14;
        let r = Vector3::new(7.0e6, 1.0e5, -2.0e5);
        let delta = Vector3::new(30.0, -100.0, 5.0);
        let direct = -mu * (r + delta) / (r + delta).norm().powi(3) + mu * r / r.norm().powi(3);
        let stable = point_mass_gravity_difference(mu, &r, &delta);
        assert!((direct - stable).norm() < 1e-9 * stable.norm(), "{direct} vs {stable}");
        // And its leading term is the tidal tensor μ/r³ (3 r̂ r̂ᵀ − 1) δ.
        let rh = r.normalize();
        let tidal = mu / r.norm().powi(3) * (3.0 * rh * rh.dot(&delta) - delta);
        assert!((tidal - stable).norm() < 1e-4 * stable.norm());
    }

    /// Every entry of the analytic Jacobian against central differences of
    /// the full right-hand side, all cables taut, every attitude and rate
    /// non-zero. Entries left out of J on purpose (gravity gradients, the
    /// gravity-gradient torque's gradient, the thrust direction) are below
    /// the 1e-5 absolute tolerance; so is the difference's own rounding
    /// (positions of ~100 m: 1.4e-14 m × k/m_P2 / h ≈ 1e-5).
    #[test]
    fn jacobian_matches_finite_difference() {
        let mut s = Scenario::default();
        s.deviation.rel_velocity_m_s = [0.02, -0.1, 0.01];
        s.deviation.tether_elongation_m = 0.01;
        s.deviation.target_rate_deg_s = [0.3, 0.2, 0.5];
        s.deviation.tug_rate_deg_s = [0.4, -0.3, 0.2];
        s.deviation.tug_euler_deg = [10.0, -5.0, 3.0];
        s.deviation.target_euler_deg = [-7.0, 4.0, 12.0];
        let m = Model::new(&s);
        let mut y = m.initial_state(&s);
        y[idx::P] += 0.003;
        y[idx::PD + 2] -= 0.01;
        // All taut, and the mixed modes that take the other branches: the
        // tether slack with the bridles taut, the tether taut with two
        // bridles slack, everything slack.
        let mut mixed = [true; CABLES];
        mixed[2] = false;
        mixed[4] = false;
        let cases = [[true; CABLES], [false, true, true, true, true], mixed, [false; CABLES]];
        for modes in cases.map(Modes::with_cables) {
            let jd = m.jacobian(0.0, &y, &modes).dense();
            let f = |y: &State| {
                let mut dy = State::zeros();
                m.rhs(0.0, y, &modes, &mut dy);
                dy
            };
            let mut worst = 0.0_f64;
            for k in 0..N {
                let h = 1e-6;
                let (mut yp, mut ym) = (y, y);
                yp[k] += h;
                ym[k] -= h;
                let fd = (f(&yp) - f(&ym)) / (2.0 * h);
                for i in 0..N {
                    // The tug-mass column (m1 enters through η and 1/m1:
                    // entries ≤ |g|/m ≈ 7e-5 1/(kg s²), while m1 changes by
                    // < 1e-5 kg a step) is left out of J too.
                    let tol = if k == idx::M1 { 1e-4 } else { 1e-5 + 1e-6 * jd[(i, k)].abs() };
                    let e = (fd[i] - jd[(i, k)]).abs();
                    worst = worst.max(e);
                    assert!(e < tol, "modes {modes:?} J[{i}][{k}]: difference {} vs analytic {}", fd[i], jd[(i, k)]);
                }
            }
            eprintln!("modes {modes:?}: worst |J − FD| = {worst:.2e}");
        }
    }

    /// The mitigations' Jacobian terms against central differences: thrust
    /// feedback acting (no bound held), thrust fixed in the tug's body, the
    /// attitude controller in both modes with one axis held at its limit,
    /// and ∂f/∂t on a ramp against a difference in t. Tolerance as above,
    /// except the rows the orbital frame's own dependence on r and ṙ
    /// feeds (left out of J): the controller's ω̇1 rows on the v columns
    /// (≤ ωn²/|v| ≈ 3e-6 at ωn = 0.1 rad/s).
    #[test]
    fn mitigation_jacobian_matches_finite_difference() {
        use crate::control::{
            AttitudeControl, AttitudeMode, RampShape, ThrustDirection, ThrustFeedback, ThrustProfile,
        };
        for (mode, dir) in [
            (AttitudeMode::HoldOrbital, ThrustDirection::TugBody),
            (AttitudeMode::PointTether, ThrustDirection::Orbital),
        ] {
            let mut s = Scenario { thrust_n: 2.0, ..Default::default() };
            s.deviation.rel_velocity_m_s = [0.02, -0.1, 0.01];
            s.deviation.tether_elongation_m = 0.01;
            s.deviation.target_rate_deg_s = [0.3, 0.2, 0.5];
            s.deviation.tug_rate_deg_s = [0.4, -0.3, 0.2];
            s.deviation.tug_euler_deg = [10.0, -5.0, 3.0];
            s.control.thrust_profile = ThrustProfile::Ramp { ramp_s: 50.0, shape: RampShape::Cosine };
            s.control.thrust_feedback = Some(ThrustFeedback { damping_n_s_m: 5.0, min_n: 0.0, max_n: 10.0 });
            s.control.thrust_direction = dir;
            s.control.attitude = Some(AttitudeControl {
                mode,
                natural_frequency_rad_s: 0.1,
                damping_ratio: 0.7,
                max_torque_n_m: [10.0, 10.0, 10.0],
            });
            let m = Model::new(&s);
            let y = m.initial_state(&s);
            let t = 40.0;
            let kin = m.kinematics(t, &y, None);
            let mut modes = m.consistent_modes(t, &kin);
            let st = m.attitude_state(&kin, None).unwrap();
            assert!(kin.thrust.feedback_free && st.linear.iter().all(|x| *x), "{:?} {st:?}", kin.thrust);
            assert!(kin.thrust.magnitude > 0.1 && st.command.norm() > 0.01);
            // And with axis 1 held at its limit (the frozen mode).
            let mut held = modes;
            held[sw::TORQUE_HI + 1] = true;
            for modes in [&mut modes, &mut held] {
                let jd = m.jacobian(t, &y, modes).dense();
                let f = |y: &State| {
                    let mut dy = State::zeros();
                    m.rhs(t, y, modes, &mut dy);
                    dy
                };
                let mut worst = 0.0_f64;
                for k in 0..N {
                    let h = 1e-6;
                    let (mut yp, mut ym) = (y, y);
                    yp[k] += h;
                    ym[k] -= h;
                    let fd = (f(&yp) - f(&ym)) / (2.0 * h);
                    for i in 0..N {
                        // Left out of J (see `jacobian`): the tug-mass
                        // column and the feedback's η̇1 terms (rows r:
                        // ≤ 4e-5 at g = 5 N s/m). The mass row is in.
                        let skip = k == idx::M1
                            || i < idx::V
                            || (idx::W1..idx::W1 + 3).contains(&i) && (idx::V..idx::V + 3).contains(&k);
                        // (ṁ1's: g/(Isp g_e)·|∂l̇/∂x| ≤ 1.7e-3 here.)
                        let tol = if skip { 2e-3 } else { 1e-5 + 1e-6 * jd[(i, k)].abs() };
                        let e = (fd[i] - jd[(i, k)]).abs();
                        if !skip {
                            worst = worst.max(e);
                        }
                        assert!(
                            e < tol,
                            "{mode:?} {dir:?} J[{i}][{k}]: difference {} vs analytic {}",
                            fd[i],
                            jd[(i, k)]
                        );
                    }
                }
                eprintln!("{mode:?} {dir:?}: worst |J − FD| = {worst:.2e}");
                let mut ft = State::zeros();
                assert!(m.time_derivative(t, &y, modes, &mut ft));
                let h = 1e-4;
                let (mut fp, mut fm) = (State::zeros(), State::zeros());
                m.rhs(t + h, &y, modes, &mut fp);
                m.rhs(t - h, &y, modes, &mut fm);
                let fdt = (fp - fm) / (2.0 * h);
                // (The difference of ṙ ≈ 3075 m/s over 2e-4 s carries
                // ~3e-9 of rounding.)
                assert!((fdt - ft).norm() < 1e-8 + 1e-6 * ft.norm(), "df/dt {ft} vs {fdt}");
                assert!(ft.norm() > 1e-6, "the ramp moves f: {ft}");
            }
        }
    }

    /// The orbit drift J_rv·f_rv against its closed forms at the reference
    /// state (the tug and H aligned, d = −|d| ŷ_H): with the hold law,
    /// ω̇1 drifts at ωn²·C1ᵀω_H (H turns under a fixed body: e_z = −n t),
    /// beside which the gravity-gradient torque's drift (3n³ΔI/I ≈ 1e-12)
    /// is 1e-6; d̈ at −(F/m1)·ω_H × ê (ŷ_H turning) plus the tidal drift
    /// 3n²[(ṙ̂·d) r̂ + (r̂·d) ṙ̂] of −(μ/r³)(d − 3(r̂·d)r̂), ṙ̂ = ω_H × r̂
    /// (9e-4 of the thrust's at 2 N, so it is tested too; J2 and the d/r
    /// terms move it by ~1e-4 and 3e-6 of itself). Tolerance 1e-4 of each
    /// drift: the difference's truncation is ε·n/2 ≈ 4e-5. ṙ's rows stay
    /// zero (∂ṙ/∂v = I is in the solve).
    #[test]
    fn orbit_drift_matches_closed_forms() {
        use crate::control::{AttitudeControl, AttitudeMode};
        let wn = 0.1;
        let mut s = Scenario { thrust_n: 2.0, ..Default::default() };
        s.control.attitude = Some(AttitudeControl {
            mode: AttitudeMode::HoldOrbital,
            natural_frequency_rad_s: wn,
            damping_ratio: 0.7,
            max_torque_n_m: [100.0; 3],
        });
        let m = Model::new(&s);
        let y = m.initial_state(&s);
        let kin = m.kinematics(0.0, &y, None);
        let modes = m.consistent_modes(0.0, &kin);
        let mut f0 = State::zeros();
        m.rhs(0.0, &y, &modes, &mut f0);
        let mut ft = State::zeros();
        m.add_orbit_drift(0.0, &y, &modes, &f0, &mut ft);

        let w_h = kin.r.cross(&kin.r_dot) / kin.r.norm_squared();
        let n = w_h.norm();
        assert!((n - 7.29e-5).abs() < 1e-7, "orbit rate {n}");
        let w1_drift = kin.dcm_n_b1.transpose() * w_h * (wn * wn);
        let got = v3(&ft, idx::W1);
        assert!((got - w1_drift).norm() < 1e-4 * w1_drift.norm(), "ω̇1 drift {got} vs {w1_drift}");

        let e = m.thrust_direction(&kin);
        let thrust = -s.thrust_n / kin.m1 * w_h.cross(&e);
        let rh = kin.r.normalize();
        let rh_dot = w_h.cross(&rh);
        let n2 = m.params.mu_m3_s2 / kin.r.norm().powi(3);
        let tidal = 3.0 * n2 * (rh_dot.dot(&kin.d) * rh + rh.dot(&kin.d) * rh_dot);
        let dd_drift = thrust + tidal;
        let got = v3(&ft, idx::DD);
        assert!(tidal.norm() > 5e-4 * thrust.norm(), "the tidal part is tested too: {tidal}");
        assert!((got - dd_drift).norm() < 1e-4 * dd_drift.norm(), "d̈ drift {got} vs {dd_drift}");
        assert_eq!(v3(&ft, idx::R), Vector3::zeros());

        // v̇'s drift: the point-mass gravity gradient along ṙ,
        // −(μ/r³)(ṙ − 3(r̂·ṙ)r̂), plus the orbital thrust turning,
        // (F/m)·ω_H × ê (4.5e-3 of it at 2 N); J2's share of the gradient
        // is ≈ 2e-4 (J2·(Re/r)²·7.5), hence 1e-3.
        let m_tot = kin.m1 + m.params.target_mass_kg;
        let grad = -n2 * (kin.r_dot - 3.0 * rh.dot(&kin.r_dot) * rh);
        let v_drift = grad + s.thrust_n / m_tot * w_h.cross(&e);
        let got = v3(&ft, idx::V);
        assert!((got - v_drift).norm() < 1e-3 * v_drift.norm(), "v̇ drift {got} vs {v_drift}");
        assert!((s.thrust_n / m_tot * n) > 2e-3 * v_drift.norm(), "the thrust's turning is tested too");
    }

    /// The orbit drift does not depend on its difference step (a slope,
    /// divided by ε): over 0.5 s and 2 s within 2e-4 of the 1 s one, row
    /// by row against the norm of its state vector (the truncation is
    /// ε·n/2 of that for terms turning at n, ε·n for the gravity-gradient
    /// torque's 2n: 1.5e-4 at 2 s; 1e-14 absolute for rounding). A missing
    /// or doubled division by ε would be a factor 2 off.
    #[test]
    fn orbit_drift_is_a_slope_whatever_its_step() {
        let mut s = Scenario { thrust_n: 2.0, ..Default::default() };
        s.deviation.rel_velocity_m_s = [0.02, -0.1, 0.01];
        s.deviation.tug_euler_deg = [10.0, -5.0, 3.0];
        let m = Model::new(&s);
        let y = m.initial_state(&s);
        let modes = m.consistent_modes(0.0, &m.kinematics(0.0, &y, None));
        let mut f0 = State::zeros();
        m.rhs(0.0, &y, &modes, &mut f0);
        let drift = |eps: f64| {
            let mut ft = State::zeros();
            m.add_orbit_drift_over(eps, 0.0, &y, &modes, &f0, &mut ft);
            ft
        };
        let one = drift(ORBIT_DRIFT_STEP_S);
        assert!(one.norm() > 1e-6, "a drift to compare: {one}");
        // Each state vector's rows against that vector's norm: a component
        // whose first derivative vanishes (v̇_x at the reference: the
        // gradient turns v̇ along ŷ) keeps the truncation of the others.
        let starts = [idx::R, idx::V, idx::D, idx::DD, idx::P, idx::PD, idx::Q1, idx::W1, idx::Q2, idx::W2, idx::M1, N];
        let scale = |i: usize| {
            let k = starts.iter().rposition(|&a| a <= i).unwrap();
            (starts[k]..starts[k + 1]).map(|j| one[j] * one[j]).sum::<f64>().sqrt()
        };
        for eps in [0.5, 2.0] {
            let other = drift(eps);
            for i in 0..N {
                let tol = 2e-4 * scale(i) + 1e-14;
                assert!((other[i] - one[i]).abs() <= tol, "row {i}: {} over {eps} s, {} over 1 s", other[i], one[i]);
            }
        }
    }

    /// The structured solve of (sI − J) z = x agrees with a dense LU.
    #[test]
    fn structured_solve_matches_dense() {
        let mut s = Scenario::default();
        s.deviation.target_rate_deg_s = [0.3, 0.2, 0.5];
        s.deviation.rel_velocity_m_s = [0.02, -0.1, 0.01];
        let m = Model::new(&s);
        let mut y = m.initial_state(&s);
        y[idx::P + 1] += 0.003;
        let mut j = m.jacobian(0.0, &y, &Modes::all_taut());
        // The structure the solve relies on: position rows of d and p are
        // identities on ḋ and ṗ; q rows only see q and ω of the same body.
        let only = |r: usize, cols: std::ops::Range<usize>| (0..NC).all(|k| cols.contains(&k) || j.jcc[(r, k)] == 0.0);
        for r in 0..3 {
            assert!(only(r, 3..6) && only(6 + r, 9..12));
        }
        for r in 0..4 {
            assert!(only(12 + r, 12..19) && only(19 + r, 19..26));
        }
        // Two shifts on one Jacobian (a retry after a rejected step
        // refactors the same J), and back.
        let x = State::from_fn(|i, _| (i as f64 * 0.37).sin());
        for sh in [37.0, 4.2, 37.0] {
            let a = SMatrix::<f64, N, N>::identity() * sh - j.dense();
            let mut z = x;
            j.solve_shifted(sh, &mut z);
            assert!((a * z - x).norm() < 1e-12 * x.norm(), "shift {sh}: {}", (a * z - x).norm());
        }
    }

    /// docs/model.md: reference state d = [0, −112.5917, 0] m in H, all cables
    /// at natural length.
    #[test]
    fn reference_state_geometry() {
        let s = Scenario::default();
        let m = Model::new(&s);
        let y = m.initial_state(&s);
        let kin = m.kinematics(0.0, &y, None);
        assert!((kin.d - Vector3::new(0.0, -(103.0 + 92f64.sqrt()), 0.0)).norm() < 1e-12);
        assert!((kin.d.y + 112.5917).abs() < 1e-4);
        for c in &kin.cables {
            assert!(c.elongation.abs() < 1e-12, "{c:?}");
            assert!(c.rate.abs() < 1e-12, "{c:?}");
        }
        let o = m.observe(0.0, &y);
        assert!(o.theta_rad.abs() < 1e-12 && o.phi_rad.abs() < 1e-12);
        assert!(o.psi1_rad.abs() < 1e-12 && o.psi2_rad.abs() < 1e-12);
        assert!(o.e < 1e-12);
    }

    /// Swing and elongation deviations land where eq. (1) puts them.
    #[test]
    fn deviated_initial_swing_is_observed() {
        let mut s = Scenario::default();
        s.deviation.swing_deg = [10.0, -5.0];
        s.deviation.tether_elongation_m = 0.01;
        s.deviation.tug_euler_deg = [3.0, 2.0, 1.0];
        let m = Model::new(&s);
        let o = m.observe(0.0, &m.initial_state(&s));
        assert!((o.theta_rad.to_degrees() - 10.0).abs() < 1e-9);
        assert!((o.phi_rad.to_degrees() + 5.0).abs() < 1e-9);
        assert!((o.tether_elongation_m - 0.01).abs() < 1e-12);
        let e = o.tug_euler_rad.map(f64::to_degrees);
        assert!((e[0] - 3.0).abs() < 1e-9 && (e[1] - 2.0).abs() < 1e-9 && (e[2] - 1.0).abs() < 1e-9);
        for b in o.bridle_elongation_m {
            assert!(b.abs() < 1e-12);
        }
    }
}
