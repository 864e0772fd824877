//! Physical parameters (Table 1 and docs/model.md), risk thresholds and
//! integration tolerances, each with the paper's value as its default.
//!
//! Every field name carries its unit, since these cross the scenario file.
//! [`Params::validate`] rejects non-physical values by field name; the
//! derived quantities (k = EA/l̃, F_break = A·σu, node position) are computed
//! once in [`Derived`].

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{InputError, Num};

/// Physical parameters. Defaults are Table 1 of the paper as fixed by
/// docs/model.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// GEO radius a0 (Table 1 prints "m": a typo, it is 42 164 km).
    pub a0_m: f64,
    /// Graveyard perigee raise ΔH.
    pub graveyard_raise_m: f64,
    /// Earth's gravitational parameter μ (the paper's value).
    pub mu_m3_s2: f64,
    /// J2 coefficient; 0 switches the J2 perturbation off.
    pub j2: f64,
    /// Earth's equatorial radius for J2.
    pub earth_radius_m: f64,
    /// Standard gravity for the mass flow, eq. (13).
    pub g_e_m_s2: f64,
    /// Specific impulse of the tug's thruster.
    pub isp_s: f64,
    /// Initial tug mass m10.
    pub tug_mass_kg: f64,
    /// The tug's mass without propellant: the run ends (`end_reason`
    /// `propellant_exhausted`) where m1 reaches it. Not in the paper;
    /// `null` (the default) means half of `tug_mass_kg` (500 kg for Table
    /// 1's tug, whose longest reorbit in the paper burns 90 kg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tug_dry_mass_kg: Option<f64>,
    /// Target mass m2.
    pub target_mass_kg: f64,
    /// Principal inertia of the tug (constant as fuel burns).
    pub tug_inertia_kg_m2: [f64; 3],
    /// Principal inertia of the target.
    pub target_inertia_kg_m2: [f64; 3],
    /// ρ1: from the tug centroid to the tether attachment P1, in B1.
    pub p1_offset_m: [f64; 3],
    /// Tether natural length l̃.
    pub tether_length_m: f64,
    /// Tether diameter (for A = πD²/4).
    pub tether_diameter_m: f64,
    /// Young's modulus E of the tether.
    pub tether_youngs_modulus_pa: f64,
    /// Tether stiffness k; `null` (the default) means EA/l̃ = 589.05 N/m.
    pub tether_stiffness_n_m: Option<f64>,
    /// Tether damping c.
    pub tether_damping_n_s_m: f64,
    /// Tensile strength σu (rupture load A·σu = 2607.5 N).
    pub tether_tensile_strength_pa: f64,
    /// Bridle natural length l̃_j (all four).
    pub bridle_length_m: f64,
    /// Bridle stiffness k_j.
    pub bridle_stiffness_n_m: f64,
    /// Bridle damping c_j.
    pub bridle_damping_n_s_m: f64,
    /// Suspension points D_j of the bridles in B2.
    pub bridle_points_m: [[f64; 3]; 4],
    /// Mass of the tether–bridle node P2 (not given by the paper).
    pub node_mass_kg: f64,
    /// Gravity-gradient torque on both bodies on/off.
    pub gravity_gradient_torque: bool,
    /// Control moment M_c of the tug in B1 (zero in the paper).
    pub tug_control_moment_n_m: [f64; 3],
}

impl Default for Params {
    fn default() -> Self {
        Self {
            a0_m: 42_164.0e3,
            graveyard_raise_m: 300.0e3,
            mu_m3_s2: 3.986e14,
            j2: 1.08263e-3,
            earth_radius_m: 6_378_137.0,
            g_e_m_s2: 9.80665,
            isp_s: 296.0,
            tug_mass_kg: 1000.0,
            tug_dry_mass_kg: None,
            target_mass_kg: 2500.0,
            tug_inertia_kg_m2: [400.0, 420.0, 350.0],
            target_inertia_kg_m2: [2500.0, 3000.0, 2000.0],
            p1_offset_m: [0.0, -1.0, 0.0],
            tether_length_m: 100.0,
            tether_diameter_m: 1.0e-3,
            tether_youngs_modulus_pa: 75.0e9,
            tether_stiffness_n_m: None,
            tether_damping_n_s_m: 104.0,
            tether_tensile_strength_pa: 3.32e9,
            bridle_length_m: 14.0,
            bridle_stiffness_n_m: 589.05,
            bridle_damping_n_s_m: 104.0,
            bridle_points_m: [[2.0, 2.0, 10.0], [2.0, 2.0, -10.0], [-2.0, 2.0, -10.0], [-2.0, 2.0, 10.0]],
            node_mass_kg: 1.0,
            gravity_gradient_torque: true,
            tug_control_moment_n_m: [0.0, 0.0, 0.0],
        }
    }
}

/// Default depth of a slack episode that is a risk: 1 cm. A tether of
/// length L whose ends come δ closer than its natural length can sag by
/// about √(3Lδ/8) (a parabolic arc of length L on a chord L − δ): 0.6 m for
/// the 100 m tether at 1 cm, the size of the bodies it could foul, against
/// 2 cm at 1 µm.
pub const DEFAULT_SLACK_DEPTH_M: f64 = 0.01;
/// Default duration of a slack episode that is a risk: 1 s, an eighth of
/// the towed pair's longitudinal period (8.6 s): a shorter slack is the
/// bounce of that mode through zero tension, over before the tether can move
/// sideways by its sag.
pub const DEFAULT_SLACK_DURATION_S: f64 = 1.0;

/// Risk thresholds (see `docs/model.md`, "Risks").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    /// A slack episode starts when a cable is shorter than natural by more
    /// than this (keeps round-off at the exactly-natural start from
    /// counting).
    pub slack_margin_m: f64,
    /// Slack is a risk when one episode is at least this deep...
    pub slack_depth_m: f64,
    /// ... and lasts at least this long (see `docs/model.md`, "Slack").
    pub slack_duration_s: f64,
    /// Collision when |d| falls below D_safe.
    pub collision_distance_m: f64,
    /// Rupture at or above this tension; `null` means A·σu of the tether.
    pub rupture_load_n: Option<f64>,
    /// Intertwist when ψ1 exceeds this.
    pub intertwist_deg: f64,
    /// Attitude loss when any tug Euler angle exceeds ± this.
    pub attitude_loss_deg: f64,
    /// Spin when the unwrapped in-plane swing angle θ reaches ± this.
    pub spin_deg: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            slack_margin_m: 1.0e-6,
            slack_depth_m: DEFAULT_SLACK_DEPTH_M,
            slack_duration_s: DEFAULT_SLACK_DURATION_S,
            collision_distance_m: 20.0,
            rupture_load_n: None,
            intertwist_deg: 90.0,
            attitude_loss_deg: 20.0,
            spin_deg: 180.0,
        }
    }
}

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Rosenbrock RODAS5P (Steinebach 2023), order 5, L-stable, stiffly
    /// accurate, with the model's analytic Jacobian: steps set by the
    /// physics, not by the node's stiff mode.
    #[default]
    Rodas5p,
    /// Dormand–Prince 5(4), explicit: held by the node's stiff mode to
    /// steps of ~11 ms whatever the tolerance.
    Dopri5,
    /// Rosenbrock-W ROS34PW2, order 3, L-stable, with the same Jacobian.
    Ros34pw2,
}

/// The default rtol and atol: the loosest tolerance that keeps the accuracy
/// contract (`tcs_campaign::studies::accuracy`; the measurements in
/// `docs/performance.md`).
pub const DEFAULT_TOLERANCE: f64 = 2.0e-8;

/// Integration tolerances: the local error of component i must stay below
/// `atol + rtol·|y_i|` (SI units of that component).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerance {
    pub method: Method,
    pub rtol: f64,
    pub atol: f64,
    /// First trial step.
    pub initial_step_s: f64,
    /// Largest step the integrator may take.
    pub max_step_s: f64,
    /// Give up (a numerical failure) after this many steps.
    pub max_steps: u64,
    /// Weight of the node's six states (p, ṗ) in the local error norm of
    /// the Rosenbrock methods while all five cables are taut (DOPRI5
    /// always uses 1; with any cable slack the node is in free flight on
    /// that side and its states weigh 1). Held on both sides, the node is
    /// an algebraic variable in the stiff limit: a local error in it
    /// relaxes at −c/m_P2 ≈ −300 1/s instead of propagating (an L-stable,
    /// stiffly accurate step damps it at once), the reason DAE codes leave
    /// such variables out of the error test (IDA's `suppressalg`). What it
    /// still moves is the cable tensions, through the damping c·l̇: 0.01
    /// lets ṗ carry 2e-6 m/s of local error at atol 2e-8, i.e. 2e-4 N
    /// through c = 104 N s/m, 4e-4 of the smallest steady tension of the
    /// standard cases (0.5 N at 0.5 N thrust); relaxing at −300 1/s it
    /// does not accumulate, and the contract's tensions (1e-4 N floor) hold
    /// at 0.26 of their tolerance or better. Applied in every phase (the weight not
    /// lifted while a cable is slack), 0 put Case 1's tether- and
    /// bridle-slack times 9 and 17 ms off the 1000× tighter run.
    pub node_error_weight: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            method: Method::default(),
            rtol: DEFAULT_TOLERANCE,
            atol: DEFAULT_TOLERANCE,
            initial_step_s: 1.0e-3,
            max_step_s: 10.0,
            max_steps: 200_000_000,
            node_error_weight: 0.01,
        }
    }
}

fn positive(field: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(InputError::field(field, format!("must be a positive finite number, got {}", Num(x))))
    }
}

fn non_negative(field: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(InputError::field(field, format!("must be a finite number ≥ 0, got {}", Num(x))))
    }
}

fn finite(field: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(InputError::field(field, format!("must be finite, got {x}")))
    }
}

impl Params {
    /// The tug's dry mass: `tug_dry_mass_kg`, or half of `tug_mass_kg`.
    pub fn dry_mass_kg(&self) -> f64 {
        self.tug_dry_mass_kg.unwrap_or(0.5 * self.tug_mass_kg)
    }

    /// Rejects non-physical values, naming the field (`params.<name>`).
    pub fn validate(&self) -> Result<(), InputError> {
        let p = |n: &str| format!("params.{n}");
        positive(&p("a0_m"), self.a0_m)?;
        at_most(&p("a0_m"), self.a0_m, MAX_ORBIT_RADIUS_M, "beyond any orbit about a planet")?;
        non_negative(&p("graveyard_raise_m"), self.graveyard_raise_m)?;
        at_most(
            &p("graveyard_raise_m"),
            self.graveyard_raise_m,
            MAX_ORBIT_RADIUS_M,
            "beyond any orbit about a planet",
        )?;
        non_negative(&p("mu_m3_s2"), self.mu_m3_s2)?;
        at_most(&p("mu_m3_s2"), self.mu_m3_s2, MAX_MU_M3_S2, "more than the Sun's 1.327e20")?;
        finite(&p("j2"), self.j2)?;
        positive(&p("earth_radius_m"), self.earth_radius_m)?;
        if self.a0_m <= self.earth_radius_m {
            return Err(InputError::field(
                &p("a0_m"),
                format!(
                    "the orbit radius {} m must exceed earth_radius_m = {} m (an orbit inside the Earth)",
                    Num(self.a0_m),
                    Num(self.earth_radius_m)
                ),
            ));
        }
        positive(&p("g_e_m_s2"), self.g_e_m_s2)?;
        positive(&p("isp_s"), self.isp_s)?;
        positive(&p("tug_mass_kg"), self.tug_mass_kg)?;
        if let Some(dry) = self.tug_dry_mass_kg {
            positive(&p("tug_dry_mass_kg"), dry)?;
            // (A dry mass within 1e-6 of nothing would let the mass flow's
            // 1/m1 grow without bound before the end is reached.)
            if !(dry < self.tug_mass_kg && dry >= 1e-3 * self.tug_mass_kg) {
                return Err(InputError::field(
                    &p("tug_dry_mass_kg"),
                    format!(
                        "the dry mass {} kg must be below tug_mass_kg = {} kg and at least 1e-3 of it",
                        Num(dry),
                        Num(self.tug_mass_kg)
                    ),
                ));
            }
        }
        positive(&p("target_mass_kg"), self.target_mass_kg)?;
        for (i, x) in self.tug_inertia_kg_m2.iter().enumerate() {
            positive(&format!("params.tug_inertia_kg_m2[{i}]"), *x)?;
        }
        for (i, x) in self.target_inertia_kg_m2.iter().enumerate() {
            positive(&format!("params.target_inertia_kg_m2[{i}]"), *x)?;
        }
        for (i, x) in self.p1_offset_m.iter().enumerate() {
            finite(&format!("params.p1_offset_m[{i}]"), *x)?;
        }
        positive(&p("tether_length_m"), self.tether_length_m)?;
        positive(&p("tether_diameter_m"), self.tether_diameter_m)?;
        positive(&p("tether_youngs_modulus_pa"), self.tether_youngs_modulus_pa)?;
        if let Some(k) = self.tether_stiffness_n_m {
            positive(&p("tether_stiffness_n_m"), k)?;
        }
        non_negative(&p("tether_damping_n_s_m"), self.tether_damping_n_s_m)?;
        positive(&p("tether_tensile_strength_pa"), self.tether_tensile_strength_pa)?;
        positive(&p("bridle_length_m"), self.bridle_length_m)?;
        positive(&p("bridle_stiffness_n_m"), self.bridle_stiffness_n_m)?;
        non_negative(&p("bridle_damping_n_s_m"), self.bridle_damping_n_s_m)?;
        for (j, d) in self.bridle_points_m.iter().enumerate() {
            for (i, x) in d.iter().enumerate() {
                finite(&format!("params.bridle_points_m[{j}][{i}]"), *x)?;
            }
            let lateral2 = d[0] * d[0] + d[2] * d[2];
            if lateral2 >= self.bridle_length_m * self.bridle_length_m {
                return Err(InputError::field(
                    &format!("params.bridle_points_m[{j}]"),
                    format!(
                        "lies {:.3} m off the target's y axis, beyond the bridle length {} m: \
                         the node cannot sit on the y axis with this bridle at natural length",
                        Num(lateral2.sqrt()),
                        Num(self.bridle_length_m)
                    ),
                ));
            }
        }
        positive(&p("node_mass_kg"), self.node_mass_kg)?;
        for (i, x) in self.tug_control_moment_n_m.iter().enumerate() {
            finite(&format!("params.tug_control_moment_n_m[{i}]"), *x)?;
        }
        Ok(())
    }

    /// Tether cross-section A = πD²/4.
    pub fn tether_area_m2(&self) -> f64 {
        std::f64::consts::PI * self.tether_diameter_m * self.tether_diameter_m / 4.0
    }

    /// Tether stiffness k: the override, or EA/l̃.
    pub fn tether_stiffness(&self) -> f64 {
        self.tether_stiffness_n_m
            .unwrap_or(self.tether_youngs_modulus_pa * self.tether_area_m2() / self.tether_length_m)
    }
}

impl Thresholds {
    pub fn validate(&self) -> Result<(), InputError> {
        positive("thresholds.slack_margin_m", self.slack_margin_m)?;
        positive("thresholds.slack_depth_m", self.slack_depth_m)?;
        non_negative("thresholds.slack_duration_s", self.slack_duration_s)?;
        if self.slack_depth_m < self.slack_margin_m {
            return Err(InputError::field(
                "thresholds.slack_depth_m",
                format!(
                    "must be ≥ slack_margin_m = {} m (an episode starts there), got {}",
                    Num(self.slack_margin_m),
                    Num(self.slack_depth_m)
                ),
            ));
        }
        non_negative("thresholds.collision_distance_m", self.collision_distance_m)?;
        if let Some(f) = self.rupture_load_n {
            positive("thresholds.rupture_load_n", f)?;
        }
        positive("thresholds.intertwist_deg", self.intertwist_deg)?;
        positive("thresholds.attitude_loss_deg", self.attitude_loss_deg)?;
        positive("thresholds.spin_deg", self.spin_deg)?;
        Ok(())
    }
}

/// The largest orbit radius `a0_m` (and graveyard raise): 1e12 m, ~7 AU,
/// far beyond the Earth's sphere of influence (~1e9 m). Radii near 1e100 m
/// overflowed the gravity terms (r³) into a numerical failure or NaN
/// steady values.
pub const MAX_ORBIT_RADIUS_M: f64 = 1e12;
/// The loosest `tolerance.rtol` and `atol`. (What a loose tolerance buys
/// is rough: the accuracy contract holds at the default 2e-8.)
pub const MAX_TOLERANCE: f64 = 0.1;

/// The largest gravitational parameter `mu_m3_s2`: 1e21 m³/s², above the
/// Sun's (1.327e20).
pub const MAX_MU_M3_S2: f64 = 1e21;

fn at_most(name: &str, x: f64, max: f64, why: &str) -> Result<(), InputError> {
    if x <= max {
        Ok(())
    } else {
        Err(InputError::field(name, format!("must be at most {} ({why}), got {}", Num(max), Num(x))))
    }
}

/// The largest `tolerance.max_steps`: about 2.5 h of one run at 9 µs a
/// step (5× the default).
pub const MAX_STEPS: u64 = 1_000_000_000;

impl Tolerance {
    pub fn validate(&self) -> Result<(), InputError> {
        positive("tolerance.rtol", self.rtol)?;
        non_negative("tolerance.atol", self.atol)?;
        // Looser than 0.1 a step's error is of the size of the state: rtol =
        // atol = 1 gave a rupture at 34 s where the run has no risk.
        at_most("tolerance.rtol", self.rtol, MAX_TOLERANCE, "the error of a step would be of the state's own size")?;
        at_most("tolerance.atol", self.atol, MAX_TOLERANCE, "the error of a step would be of the state's own size")?;
        if self.rtol == 0.0 && self.atol == 0.0 {
            return Err(InputError::field("tolerance", "rtol and atol cannot both be zero"));
        }
        positive("tolerance.initial_step_s", self.initial_step_s)?;
        positive("tolerance.max_step_s", self.max_step_s)?;
        non_negative("tolerance.node_error_weight", self.node_error_weight)?;
        if !(1..=MAX_STEPS).contains(&self.max_steps) {
            return Err(InputError::field(
                "tolerance.max_steps",
                format!("must be 1 to {MAX_STEPS} (hours of one run), got {}", self.max_steps),
            ));
        }
        Ok(())
    }
}

/// Quantities derived once from [`Params`] and [`Thresholds`], in SI.
#[derive(Debug, Clone)]
pub struct Derived {
    pub tether_k: f64,
    pub rupture_load: f64,
    /// Node P2 in B2 where the bridles are at natural length in the
    /// reference state: `[0, D_y + √(l̃_j² − D_x² − D_z²), 0]` (the farthest
    /// over j), = `[0, 2 + √92, 0]` m for Table 1.
    pub node_offset_b2: Vector3<f64>,
    pub bridle_points_b2: [Vector3<f64>; 4],
    pub rho1_b1: Vector3<f64>,
    /// Mass flow |ṁ1| per newton of thrust, 1/(Isp·g_e) (eq. (13)).
    pub mass_flow_per_n: f64,
}

impl Derived {
    pub fn new(p: &Params, th: &Thresholds) -> Self {
        let bridle_points_b2 = p.bridle_points_m.map(Vector3::from);
        let y = bridle_points_b2
            .iter()
            .map(|d| d.y + (p.bridle_length_m.powi(2) - d.x * d.x - d.z * d.z).sqrt())
            .fold(f64::NEG_INFINITY, f64::max);
        Self {
            tether_k: p.tether_stiffness(),
            rupture_load: th.rupture_load_n.unwrap_or(p.tether_area_m2() * p.tether_tensile_strength_pa),
            node_offset_b2: Vector3::new(0.0, y, 0.0),
            bridle_points_b2,
            rho1_b1: Vector3::from(p.p1_offset_m),
            mass_flow_per_n: 1.0 / (p.isp_s * p.g_e_m_s2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Table 1 / docs/model.md: k = EA/l̃ = 589.05 N/m, F_break = A σu = 2607.5 N,
    /// node at [0, 2 + √92, 0] m.
    #[test]
    fn derived_defaults_match_conventions() {
        let d = Derived::new(&Params::default(), &Thresholds::default());
        assert!((d.tether_k - 589.05).abs() < 0.01, "{}", d.tether_k);
        assert!((d.rupture_load - 2607.5).abs() < 0.1, "{}", d.rupture_load);
        assert!((d.node_offset_b2.y - (2.0 + 92f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn negative_mass_is_named() {
        let p = Params { target_mass_kg: -1.0, ..Params::default() };
        let e = p.validate().unwrap_err();
        assert!(e.to_string().contains("params.target_mass_kg"), "{e}");
    }
}
