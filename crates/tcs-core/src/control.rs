//! Mitigations: the thrust profile, thrust feedback on the tether's length
//! rate, the thrust direction and the tug's attitude controller (the
//! scenario's `control` section), with the closed forms they are designed
//! and tested by.
//!
//! Everything here is off by default: a scenario without `control` runs the
//! reference paper's uncontrolled tow with a constant thrust along ŷ of H,
//! bit for bit.
//!
//! # Thrust
//! The thrust magnitude is `F(t) = clamp(F0·s(t) − g·l̇, F_min, F_max)`:
//! `F0 = thrust_n`, `s(t)` the profile's factor, `g` the feedback's
//! `damping_n_s_m` and l̇ the tether's length rate (the clamp and the
//! feedback term only with `thrust_feedback`). On the linearised tow,
//! μ·ẍ + (c + g·η2)·ẋ + k·x = η2·F0·s(t) for the elongation x (μ = m1 m2/m,
//! η2 = m2/m): a positive gain adds g·η2 to the tether's damping. Profiles
//! are piecewise smooth in time; their breakpoints are steps of the driver
//! (no step straddles one), and within a piece s(t) is one smooth formula.
//!
//! - `constant`: s = 1.
//! - `ramp`: 0 → 1 over `ramp_s`, `linear` (s = t/T) or `cosine`
//!   (s = (1 − cos πt/T)/2).
//! - `table`: piecewise linear through `points` `{t_s, factor}`, held
//!   constant before the first and after the last point.
//! - `shaped`: a zero-vibration input shaper on the thrust onset (Singer &
//!   Seering, *Preshaping command inputs to reduce system vibration*, ASME
//!   J. Dyn. Sys. Meas. Control 112 (1990) 76–82): the step is split into
//!   impulses A_i at t_i. With K = exp(−ζπ/√(1 − ζ²)) and the damped half
//!   period T/2 = π/(ω√(1 − ζ²)): ZV A = (1, K)/(1 + K) at (0, T/2); ZVD
//!   A = (1, 2K, K²)/(1 + K)² at (0, T/2, T). The design frequency and
//!   damping are the tether's longitudinal mode, computed from the masses,
//!   k and c ([`longitudinal_mode`]) unless given. Jasper & Schaub (Acta
//!   Astronautica, 2014) shape a tethered tug's thrust this way to remove
//!   the slack-and-rebound after the burn starts.
//!
//! The residual vibration a sequence of impulses leaves on a damped
//! oscillator (ω, ζ), relative to a plain step, is
//! V = e^{−ζω t_N} |Σ A_i e^{(ζω + iω_d) t_i}| (ω_d = ω√(1 − ζ²));
//! a ramp over T is the continuous sequence of density 1/T, for which
//! V = e^{−ζωT} |e^{(ζω + iω_d)T} − 1| / (|ζω + iω_d| T) ([`residual_vibration`]).
//!
//! # Thrust direction
//! `orbital` (default, the paper's): along ŷ of H through the tug's
//! centroid. `tug_body`: along the tug's body +y axis (ŷ of H in the
//! reference attitude), so that an attitude error tilts the thrust.
//!
//! # Attitude control
//! Quaternion-feedback PD on each body axis with a torque limit:
//! `τ_i = clamp(I_i (−ωn² e_i − 2ζωn ω_e,i), ±τmax_i)`, so that a small
//! error about one axis obeys θ̈ + 2ζωn θ̇ + ωn² θ = 0 (Wie, *Space Vehicle
//! Dynamics and Control*, 2nd ed., §7.3). ω_e = ω1 − C1ᵀω_H is the tug's
//! rate relative to the orbital frame H.
//! - `hold_orbital`: e = 2·sgn(q_e,0)·q_e,vec with q_e = q_H* ⊗ q1, the tug's
//!   attitude relative to H (e ≈ the rotation vector for small errors; the
//!   sign picks the shorter way round).
//! - `point_tether`: e = b × a with a the tug's attachment axis (centroid to
//!   P1, `p1_offset_m` normalised, in B1) and b the tether's direction from P1 to the node in
//!   B1: turns the attachment axis onto the tether, which keeps the tether
//!   off the tug's body (intertwist, ψ1). Rotation about the tether is only
//!   damped.
//!
//! Each saturation limit, the choice of the shorter way round and each
//! bound of the thrust feedback is a switching function located by the
//! driver like a cable's (see `sim`): the right-hand side is smooth on
//! every step. Reaction wheels (a momentum capacity) are not modelled: the
//! torque comes from thrusters, whose propellant is not counted.

use nalgebra::{Complex, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{InputError, Num};
use crate::params::Params;

/// The scenario's `control` section. Every part is off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    pub thrust_profile: ThrustProfile,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thrust_feedback: Option<ThrustFeedback>,
    pub thrust_direction: ThrustDirection,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attitude: Option<AttitudeControl>,
}

/// `control` only as an object: serde would also read a struct from an
/// array of its fields in order, and an empty one (`"control": []`) as
/// everything off, which a file's author cannot have meant; the strict
/// reader's positional check cannot see it, since an all-off section is
/// not written back.
pub(crate) fn object_only<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Control, D::Error> {
    struct Object;
    impl<'de> serde::de::Visitor<'de> for Object {
        type Value = Control;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("an object {...} (the control section)")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Control, A::Error> {
            Control::deserialize(serde::de::value::MapAccessDeserializer::new(map))
        }
    }
    d.deserialize_map(Object)
}

impl Control {
    /// Nothing on: the paper's uncontrolled tow.
    pub fn is_off(&self) -> bool {
        *self == Control::default()
    }
}

/// The factor s(t) that multiplies `thrust_n`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ThrustProfile {
    /// s = 1.
    #[default]
    Constant,
    /// 0 → 1 over `ramp_s`.
    Ramp {
        ramp_s: f64,
        #[serde(default)]
        shape: RampShape,
    },
    /// Piecewise linear through the points, constant outside them.
    Table { points: Vec<TablePoint> },
    /// An input shaper on the thrust onset.
    Shaped {
        shaper: Shaper,
        /// Design frequency; default: the longitudinal mode's.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        frequency_hz: Option<f64>,
        /// Design damping ratio; default: the longitudinal mode's.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        damping_ratio: Option<f64>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RampShape {
    #[default]
    Linear,
    Cosine,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TablePoint {
    pub t_s: f64,
    pub factor: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shaper {
    Zv,
    Zvd,
}

/// Thrust feedback on the tether's length rate: F = clamp(F0·s(t) − g·l̇).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustFeedback {
    /// g (N per m/s): adds g·η2 to the tether's damping.
    pub damping_n_s_m: f64,
    /// Bounds of the thrust magnitude (the thruster cannot pull).
    #[serde(default)]
    pub min_n: f64,
    pub max_n: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ThrustDirection {
    /// Along ŷ of H through the tug's centroid (the paper's).
    #[default]
    Orbital,
    /// Along the tug's body +y axis.
    TugBody,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeMode {
    HoldOrbital,
    PointTether,
}

/// The tug's PD attitude controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeControl {
    pub mode: AttitudeMode,
    /// ωn of each axis's closed loop.
    pub natural_frequency_rad_s: f64,
    pub damping_ratio: f64,
    /// Torque limit per body axis.
    pub max_torque_n_m: [f64; 3],
}

fn bad(field: &str, msg: impl Into<String>) -> InputError {
    InputError::field(field, msg)
}

fn positive(field: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("must be a positive finite number, got {}", Num(x))))
    }
}

/// The largest factor of a thrust table (a multiple of `thrust_n`): with
/// it, a slope between two points overflows only over a subnormal span.
pub const MAX_TABLE_FACTOR: f64 = 1e6;

/// At most this many points in a thrust table.
pub const MAX_TABLE_POINTS: usize = 10_000;

impl Control {
    /// Rejects values that cannot be run, naming the field (`control.…`).
    pub fn validate(&self) -> Result<(), InputError> {
        match &self.thrust_profile {
            ThrustProfile::Constant => {}
            ThrustProfile::Ramp { ramp_s, .. } => positive("control.thrust_profile.ramp_s", *ramp_s)?,
            ThrustProfile::Table { points } => {
                let f = "control.thrust_profile.points";
                if points.is_empty() || points.len() > MAX_TABLE_POINTS {
                    return Err(bad(f, format!("needs 1 to {MAX_TABLE_POINTS} points, got {}", points.len())));
                }
                for (i, p) in points.iter().enumerate() {
                    if !(p.t_s.is_finite() && p.t_s >= 0.0) {
                        return Err(bad(
                            &format!("{f}[{i}].t_s"),
                            format!("must be finite and ≥ 0, got {}", Num(p.t_s)),
                        ));
                    }
                    if !(p.factor.is_finite() && (0.0..=MAX_TABLE_FACTOR).contains(&p.factor)) {
                        return Err(bad(
                            &format!("{f}[{i}].factor"),
                            format!("must be in [0, {MAX_TABLE_FACTOR:e}], got {}", Num(p.factor)),
                        ));
                    }
                    if i > 0 && p.t_s <= points[i - 1].t_s {
                        return Err(bad(
                            &format!("{f}[{i}].t_s"),
                            format!("times must increase, got {} after {}", Num(p.t_s), Num(points[i - 1].t_s)),
                        ));
                    }
                }
            }
            ThrustProfile::Shaped { frequency_hz, damping_ratio, .. } => {
                if let Some(f) = frequency_hz {
                    positive("control.thrust_profile.frequency_hz", *f)?;
                }
                if let Some(z) = damping_ratio {
                    if !(z.is_finite() && (0.0..1.0).contains(z)) {
                        return Err(bad(
                            "control.thrust_profile.damping_ratio",
                            format!("must be in [0, 1), got {}", Num(*z)),
                        ));
                    }
                }
            }
        }
        if let Some(fb) = &self.thrust_feedback {
            let g = fb.damping_n_s_m;
            if !g.is_finite() {
                return Err(bad("control.thrust_feedback.damping_n_s_m", format!("must be finite, got {}", Num(g))));
            }
            if !(fb.min_n.is_finite() && fb.min_n >= 0.0) {
                return Err(bad(
                    "control.thrust_feedback.min_n",
                    format!("must be finite and ≥ 0, got {}", Num(fb.min_n)),
                ));
            }
            if !(fb.max_n.is_finite() && fb.max_n > fb.min_n) {
                return Err(bad(
                    "control.thrust_feedback.max_n",
                    format!("must be finite and above min_n = {}, got {}", Num(fb.min_n), Num(fb.max_n)),
                ));
            }
        }
        if let Some(a) = &self.attitude {
            positive("control.attitude.natural_frequency_rad_s", a.natural_frequency_rad_s)?;
            let z = a.damping_ratio;
            if !(z.is_finite() && z >= 0.0) {
                return Err(bad("control.attitude.damping_ratio", format!("must be finite and ≥ 0, got {}", Num(z))));
            }
            for (i, t) in a.max_torque_n_m.iter().enumerate() {
                positive(&format!("control.attitude.max_torque_n_m[{i}]"), *t)?;
            }
        }
        Ok(())
    }
}

/// The linear longitudinal mode of the tow: frequency ωn (rad/s) and
/// damping ratio ζ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    pub omega_rad_s: f64,
    pub zeta: f64,
}

impl Mode {
    pub fn damped_rad_s(&self) -> f64 {
        self.omega_rad_s * (1.0 - self.zeta * self.zeta).sqrt()
    }
}

/// The tow's longitudinal mode: the chain tug (m1) – tether (k, c) – node
/// (m_P2) – bridles – target (m2) along the tether, linearised about the
/// reference geometry, the four bridles acting in parallel with axial
/// stiffness Σ k_b cos²α_j and damping Σ c_b cos²α_j (α_j the angle
/// between bridle j and the tether at the reference state). Of the
/// chain's two oscillatory modes the slower is the tow's (the node's own
/// is ~100× faster).
pub fn longitudinal_mode(p: &Params) -> Mode {
    let bridle_points = p.bridle_points_m.map(Vector3::from);
    let node_y = bridle_points
        .iter()
        .map(|d| d.y + (p.bridle_length_m.powi(2) - d.x * d.x - d.z * d.z).sqrt())
        .fold(f64::NEG_INFINITY, f64::max);
    let node = Vector3::new(0.0, node_y, 0.0);
    let (mut kb, mut cb) = (0.0, 0.0);
    for d in &bridle_points {
        let u = (node - d).normalize();
        kb += p.bridle_stiffness_n_m * u.y * u.y;
        cb += p.bridle_damping_n_s_m * u.y * u.y;
    }
    let (kt, ct) = (p.tether_stiffness(), p.tether_damping_n_s_m);
    let (m1, mp, m2) = (p.tug_mass_kg, p.node_mass_kg, p.target_mass_kg);
    // Relative coordinates (no rigid-body mode): y1 = x_node − x_tug (the
    // tether's elongation), y2 = x_target − x_node (the bridles', along the
    // tether, negative when stretched towards the tug). Forces f1 = k y1 +
    // c ẏ1 (tether), f2 = kb y2 + cb ẏ2: ÿ1 = −(1/mP + 1/m1) f1 + f2/mP,
    // ÿ2 = f1/mP − (1/mP + 1/m2) f2.
    let rows = [[-(1.0 / mp + 1.0 / m1), 1.0 / mp], [1.0 / mp, -(1.0 / mp + 1.0 / m2)]];
    let (k, c) = ([kt, kb], [ct, cb]);
    let mut s = SMatrix::<f64, 4, 4>::zeros();
    for i in 0..2 {
        s[(i, 2 + i)] = 1.0;
        for j in 0..2 {
            s[(2 + i, j)] = rows[i][j] * k[j];
            s[(2 + i, 2 + j)] = rows[i][j] * c[j];
        }
    }
    let slowest = s
        .complex_eigenvalues()
        .iter()
        .filter(|l: &&Complex<f64>| l.im > 0.0)
        .min_by(|a, b| a.norm().total_cmp(&b.norm()))
        .copied();
    match slowest {
        Some(l) => Mode { omega_rad_s: l.norm(), zeta: -l.re / l.norm() },
        // Overdamped chain: no oscillation to shape; fall back to the
        // undamped two-body estimate.
        None => {
            let mu = m1 * m2 / (m1 + m2);
            Mode { omega_rad_s: (kt * kb / (kt + kb) / mu).sqrt(), zeta: 0.0 }
        }
    }
}

/// The impulses (A_i, t_i) of a shaper designed for `mode`.
pub fn shaper_impulses(shaper: Shaper, mode: Mode) -> Vec<(f64, f64)> {
    let z = mode.zeta;
    let k = (-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp();
    let half = std::f64::consts::PI / mode.damped_rad_s();
    match shaper {
        Shaper::Zv => vec![(1.0 / (1.0 + k), 0.0), (k / (1.0 + k), half)],
        Shaper::Zvd => {
            let s = (1.0 + k) * (1.0 + k);
            vec![(1.0 / s, 0.0), (2.0 * k / s, half), (k * k / s, 2.0 * half)]
        }
    }
}

/// Residual vibration of impulses (A_i, t_i) on the oscillator `mode`,
/// relative to a unit step (Singer & Seering 1990, eq. (2)).
pub fn residual_vibration(impulses: &[(f64, f64)], mode: Mode) -> f64 {
    let (zw, wd) = (mode.zeta * mode.omega_rad_s, mode.damped_rad_s());
    let t_n = impulses.iter().map(|x| x.1).fold(0.0, f64::max);
    let (mut c, mut s) = (0.0, 0.0);
    for &(a, t) in impulses {
        let e = (zw * t).exp();
        c += a * e * (wd * t).cos();
        s += a * e * (wd * t).sin();
    }
    (-zw * t_n).exp() * (c * c + s * s).sqrt()
}

/// Residual vibration of a linear ramp over `ramp_s` on `mode`, relative to
/// a unit step: the ramp is a uniform density of impulses over [0, T].
pub fn ramp_residual_vibration(ramp_s: f64, mode: Mode) -> f64 {
    let lam = Complex::new(mode.zeta * mode.omega_rad_s, mode.damped_rad_s());
    let num = (lam * ramp_s).exp() - Complex::new(1.0, 0.0);
    (-mode.zeta * mode.omega_rad_s * ramp_s).exp() * num.norm() / (lam.norm() * ramp_s)
}

/// One smooth piece of a thrust profile: s(t) = a + b·t (linear),
/// or a cosine ramp's (1 − cos πt/T)/2.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    Linear { a: f64, b: f64 },
    Cosine { ramp_s: f64 },
}

/// A profile resolved into pieces between breakpoints: piece k holds on
/// `[breaks[k − 1], breaks[k])` (`breaks[−1]` = −∞, `breaks[n]` = +∞).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pieces: Vec<Piece>,
    breaks: Vec<f64>,
}

impl Schedule {
    /// The schedule of `profile` for the tow with parameters `p`.
    pub fn new(profile: &ThrustProfile, p: &Params) -> Self {
        // A slope over a subnormal span (a 5e-324 s ramp; with factors of at
        // most MAX_TABLE_FACTOR the only way to overflow) is ∞, and ∞·0 at
        // the piece's start is NaN: the slope is held finite (such a piece is
        // shorter than any step and passed over like a jump).
        let lin = |a, b: f64| Piece::Linear { a, b: b.clamp(-f64::MAX, f64::MAX) };
        match profile {
            ThrustProfile::Constant => Self { pieces: vec![lin(1.0, 0.0)], breaks: vec![] },
            ThrustProfile::Ramp { ramp_s, shape } => {
                let first = match shape {
                    RampShape::Linear => lin(0.0, 1.0 / ramp_s),
                    RampShape::Cosine => Piece::Cosine { ramp_s: *ramp_s },
                };
                Self { pieces: vec![first, lin(1.0, 0.0)], breaks: vec![*ramp_s] }
            }
            ThrustProfile::Table { points } => {
                let mut pieces = vec![lin(points[0].factor, 0.0)];
                let mut breaks = vec![points[0].t_s];
                for w in points.windows(2) {
                    let b = ((w[1].factor - w[0].factor) / (w[1].t_s - w[0].t_s)).clamp(-f64::MAX, f64::MAX);
                    pieces.push(lin(w[0].factor - b * w[0].t_s, b));
                    breaks.push(w[1].t_s);
                }
                pieces.push(lin(points[points.len() - 1].factor, 0.0));
                Self { pieces, breaks }
            }
            ThrustProfile::Shaped { shaper, frequency_hz, damping_ratio } => {
                let own = longitudinal_mode(p);
                let mode = Mode {
                    omega_rad_s: frequency_hz.map_or(own.omega_rad_s, |f| 2.0 * std::f64::consts::PI * f),
                    zeta: damping_ratio.unwrap_or(own.zeta),
                };
                let imp = shaper_impulses(*shaper, mode);
                let mut sum = 0.0;
                let mut pieces = Vec::new();
                let mut breaks = Vec::new();
                for (a, t) in imp {
                    if t > 0.0 {
                        pieces.push(lin(sum, 0.0));
                        breaks.push(t);
                    }
                    sum += a;
                }
                // Σ A_i = 1 up to rounding: the full thrust exactly.
                pieces.push(lin(1.0, 0.0));
                Self { pieces, breaks }
            }
        }
    }

    /// The piece that holds at t.
    pub fn piece_at(&self, t: f64) -> usize {
        self.breaks.partition_point(|b| *b <= t)
    }

    /// The first breakpoint after piece k (+∞ for the last).
    pub fn end_of(&self, k: usize) -> f64 {
        self.breaks.get(k).copied().unwrap_or(f64::INFINITY)
    }

    /// s(t) and ds/dt on piece k (its formula extended beyond its ends).
    pub fn eval(&self, k: usize, t: f64) -> (f64, f64) {
        match self.pieces[k.min(self.pieces.len() - 1)] {
            Piece::Linear { a, b } => (a + b * t, b),
            Piece::Cosine { ramp_s } => {
                let w = (std::f64::consts::PI / ramp_s).min(f64::MAX);
                (0.5 * (1.0 - (w * t).cos()), 0.5 * w * (w * t).sin())
            }
        }
    }

    /// True when s does not depend on t anywhere.
    pub fn is_constant(&self) -> bool {
        self.pieces.len() == 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ZV and ZVD cancel their design mode exactly (V = 0) and are
    /// insensitive to its error to first (ZV) or second (ZVD) order: the
    /// published curves (Singer & Seering 1990, Fig. 3) give V ≈ 0.31 for
    /// ZV and ≈ 0.05 for ZVD at ±20% frequency error, undamped.
    #[test]
    fn shaper_residual_vibration_curves() {
        let m = Mode { omega_rad_s: 0.73, zeta: 0.08 };
        for s in [Shaper::Zv, Shaper::Zvd] {
            let imp = shaper_impulses(s, m);
            assert!((imp.iter().map(|x| x.0).sum::<f64>() - 1.0).abs() < 1e-15);
            assert!(residual_vibration(&imp, m) < 1e-15, "{s:?}");
        }
        let und = Mode { omega_rad_s: 1.0, zeta: 0.0 };
        let at = |s, r: f64| residual_vibration(&shaper_impulses(s, und), Mode { omega_rad_s: r, zeta: 0.0 });
        // Undamped ZV: V = |cos(π r/2)|; ZVD: cos²(π r/2).
        for r in [0.8, 0.9, 1.1, 1.2] {
            let c = (std::f64::consts::FRAC_PI_2 * r).cos().abs();
            assert!((at(Shaper::Zv, r) - c).abs() < 1e-12);
            assert!((at(Shaper::Zvd, r) - c * c).abs() < 1e-12);
        }
        assert!((at(Shaper::Zv, 0.8) - 0.309).abs() < 1e-3);
        // A plain step leaves V = 1.
        assert!((residual_vibration(&[(1.0, 0.0)], m) - 1.0).abs() < 1e-15);
        // Undamped ramp: V = |sin(ωT/2)/(ωT/2)|: zero at T = one period.
        let t = 2.0 * std::f64::consts::PI;
        assert!(ramp_residual_vibration(t, und) < 1e-15);
        let x: f64 = 0.5 * 1.3;
        assert!((ramp_residual_vibration(1.3, und) - (x.sin() / x).abs()).abs() < 1e-12);
    }

    /// The tow's longitudinal mode: without the node's mass and with rigid
    /// bridles it is the two-body spring-mass one, ω = √(k/μ),
    /// ζ = c/(2√(kμ)); with the default bridles (four of 589 N/m in
    /// parallel, in series with the tether) it is slower.
    #[test]
    fn longitudinal_mode_closed_form() {
        let p =
            Params { node_mass_kg: 1e-3, bridle_stiffness_n_m: 1e7, bridle_damping_n_s_m: 0.0, ..Params::default() };
        let m = longitudinal_mode(&p);
        let mu = 1000.0 * 2500.0 / 3500.0;
        let k = p.tether_stiffness();
        // The node's mass and the bridles' compliance shift it by ~1e-5.
        assert!((m.omega_rad_s - (k / mu).sqrt()).abs() < 1e-4 * m.omega_rad_s, "{m:?}");
        let zeta = p.tether_damping_n_s_m / (2.0 * (k * mu).sqrt());
        assert!((m.zeta - zeta).abs() < 1e-4, "{m:?} vs ζ {zeta}");
        let d = longitudinal_mode(&Params::default());
        assert!(d.omega_rad_s < m.omega_rad_s && d.zeta > 0.0, "{d:?}");
    }

    #[test]
    fn schedules_evaluate_their_profiles() {
        let p = Params::default();
        let ramp = Schedule::new(&ThrustProfile::Ramp { ramp_s: 20.0, shape: RampShape::Linear }, &p);
        assert_eq!(ramp.piece_at(0.0), 0);
        assert_eq!(ramp.piece_at(20.0), 1);
        assert_eq!(ramp.eval(0, 5.0), (0.25, 0.05));
        assert_eq!(ramp.eval(1, 50.0), (1.0, 0.0));
        let cos = Schedule::new(&ThrustProfile::Ramp { ramp_s: 20.0, shape: RampShape::Cosine }, &p);
        assert!((cos.eval(0, 10.0).0 - 0.5).abs() < 1e-15 && (cos.eval(0, 20.0).0 - 1.0).abs() < 1e-15);
        let pts = vec![TablePoint { t_s: 10.0, factor: 0.2 }, TablePoint { t_s: 30.0, factor: 1.0 }];
        let tab = Schedule::new(&ThrustProfile::Table { points: pts }, &p);
        assert_eq!(tab.eval(tab.piece_at(0.0), 0.0).0, 0.2);
        assert!((tab.eval(tab.piece_at(20.0), 20.0).0 - 0.6).abs() < 1e-15);
        assert_eq!(tab.eval(tab.piece_at(99.0), 99.0).0, 1.0);
        let zv =
            Schedule::new(&ThrustProfile::Shaped { shaper: Shaper::Zv, frequency_hz: None, damping_ratio: None }, &p);
        assert_eq!(zv.breaks.len(), 1);
        let m = longitudinal_mode(&p);
        assert!((zv.end_of(0) - std::f64::consts::PI / m.damped_rad_s()).abs() < 1e-12);
        assert_eq!(zv.eval(1, 1e6).0, 1.0);
    }
}
