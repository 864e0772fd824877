//! The event table: every quantity the driver tracks on the dense output,
//! declared as data, and the per-step analysis that finds their extremes,
//! threshold crossings and slack episodes inside a step.
//!
//! A *channel* is a scalar function of the observables, maximised over the
//! run (minima are channels of the negated quantity), in report units (N, m,
//! degrees). Each channel feeds one of:
//!
//! - [`Feeds::Extreme`]: a metric only (e.g. ψ2 max);
//! - [`Feeds::Risk`]: a metric and a risk threshold (e.g. tether tension
//!   against the rupture load);
//! - [`Feeds::Slack`]: a cable's shortfall below natural length, whose
//!   excursions past `slack_margin_m` are slack episodes with a depth and a
//!   duration.
//!
//! The cable switches and the end conditions are the other events of the
//! table; they live in the driver ([`crate::sim`]) because they cut a step.
//!
//! ## No crossing inside a step is missed
//!
//! On each step [a, b] every channel is known at both ends, with its slope
//! there (a one-sided difference on the dense output over 10⁻⁴ of the step:
//! the probe at b − δ serves every channel and every cable switch at once).
//! A slope that changes sign across the step means an interior extremum; it
//! is refined by Brent's maximiser on the dense output whenever it can
//! matter: when the bound max(v(a), v(b)) + max(|v'(a)|, |v'(b)|)·(b − a)
//! (exact for a parabola with a factor 2 to spare) exceeds the running
//! extreme or reaches a level the channel is watched for. The channel is
//! then monotone between its points (a, the extremum, b), and every level
//! crossing is located by Brent's method on the piece that brackets it.
//!
//! The running extreme (the margin in the run record) and the risk verdict
//! come from the same evaluated points, so a margin is past its threshold
//! exactly when the risk is flagged ([`crate::risk::DecidingMargins`]).
//! What is assumed: at most one extremum of a channel inside one accepted
//! step, which the error control's step sizes make true for this model's
//! smooth dynamics (a cable switch cuts the step, so no step sees a kink of
//! the tensions).

use crate::integrator::{brent_max, brent_root};
use crate::metrics::SlackSummary;
use crate::model::Observables;
use crate::risk::Risk;

/// What a channel feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feeds {
    Extreme,
    Risk(Risk),
    /// The shortfall of cable `c` (0 = tether, 1..=4 = bridles).
    Slack(usize),
}

/// One tracked quantity.
#[derive(Clone, Copy)]
pub struct ChannelDef {
    pub name: &'static str,
    pub value: fn(&Observables) -> f64,
    pub feeds: Feeds,
    /// An angle in (−180°, 180°] that wraps at ±180° (the first and third
    /// 3-1-2 Euler angles): where a step's ends lie more than 180° apart the
    /// body turned through 180° inside it, and the channel's supremum there
    /// is 180°, which no sampled point reaches (see [`piecewise`]).
    pub wraps: bool,
}

/// Channel indices (positions in [`CHANNELS`]), each found in the table by
/// its channel's name when the crate compiles (a name missing from the
/// table is a compile error), so the table is the one place that orders
/// the channels.
pub mod ch {
    use super::index_of;
    pub const TETHER_T: usize = index_of("tether_tension_n");
    pub const TETHER_T_NEG: usize = index_of("-tether_tension_n");
    /// The four bridles' tensions, in order.
    pub const BRIDLE_T: usize = index_of("bridle_tension_n[0]");
    pub const DIST_NEG: usize = index_of("-distance_m");
    pub const PSI1: usize = index_of("psi1_deg");
    pub const PSI2: usize = index_of("psi2_deg");
    /// α, −α, β, −β, γ, −γ of the tug.
    pub const TUG_EULER: usize = index_of("tug_alpha_deg");
    /// The same for the target.
    pub const TARGET_EULER: usize = index_of("target_alpha_deg");
    pub const THETA: usize = index_of("theta_deg");
    pub const THETA_NEG: usize = index_of("-theta_deg");
    pub const PHI: usize = index_of("phi_deg");
    pub const PHI_NEG: usize = index_of("-phi_deg");
    pub const TETHER_SHORT: usize = index_of("tether_shortfall_m");
    /// The four bridles' shortfalls, in order.
    pub const BRIDLE_SHORT: usize = index_of("bridle_shortfall_m[0]");
}

/// The position of the channel named `name` in [`CHANNELS`] (at compile
/// time; a missing name stops the build).
const fn index_of(name: &str) -> usize {
    let mut k = 0;
    while k < NCH {
        if str_eq(CHANNELS[k].name, name) {
            return k;
        }
        k += 1;
    }
    panic!("no channel of that name")
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Channels in the table.
pub const NCH: usize = TABLE.len();

const fn c(name: &'static str, value: fn(&Observables) -> f64, feeds: Feeds) -> ChannelDef {
    ChannelDef { name, value, feeds, wraps: false }
}

/// [`c`] for an angle that wraps at ±180°.
const fn wrapping(name: &'static str, value: fn(&Observables) -> f64, feeds: Feeds) -> ChannelDef {
    ChannelDef { name, value, feeds, wraps: true }
}

/// [`TABLE`] as an array (what the per-step arrays of values are sized by).
pub const CHANNELS: [ChannelDef; NCH] = {
    let mut a = [TABLE[0]; NCH];
    let mut k = 0;
    while k < NCH {
        a[k] = TABLE[k];
        k += 1;
    }
    a
};

/// The channel table. Angles in degrees, θ unwrapped.
const TABLE: &[ChannelDef] = &[
    c("tether_tension_n", |o| o.tether_tension_n, Feeds::Risk(Risk::Rupture)),
    c("-tether_tension_n", |o| -o.tether_tension_n, Feeds::Extreme),
    c("bridle_tension_n[0]", |o| o.bridle_tension_n[0], Feeds::Risk(Risk::Rupture)),
    c("bridle_tension_n[1]", |o| o.bridle_tension_n[1], Feeds::Risk(Risk::Rupture)),
    c("bridle_tension_n[2]", |o| o.bridle_tension_n[2], Feeds::Risk(Risk::Rupture)),
    c("bridle_tension_n[3]", |o| o.bridle_tension_n[3], Feeds::Risk(Risk::Rupture)),
    c("-distance_m", |o| -o.distance_m, Feeds::Risk(Risk::Collision)),
    c("psi1_deg", |o| o.psi1_rad.to_degrees(), Feeds::Risk(Risk::Intertwist)),
    c("psi2_deg", |o| o.psi2_rad.to_degrees(), Feeds::Extreme),
    // Euler angles as signed pairs, as θ and φ: |α| would add a kink where
    // α crosses 0, a second extremum in a step that the slopes cannot see.
    wrapping("tug_alpha_deg", |o| o.tug_euler_rad[0].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    wrapping("-tug_alpha_deg", |o| -o.tug_euler_rad[0].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    c("tug_beta_deg", |o| o.tug_euler_rad[1].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    c("-tug_beta_deg", |o| -o.tug_euler_rad[1].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    wrapping("tug_gamma_deg", |o| o.tug_euler_rad[2].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    wrapping("-tug_gamma_deg", |o| -o.tug_euler_rad[2].to_degrees(), Feeds::Risk(Risk::AttitudeLoss)),
    wrapping("target_alpha_deg", |o| o.target_euler_rad[0].to_degrees(), Feeds::Extreme),
    wrapping("-target_alpha_deg", |o| -o.target_euler_rad[0].to_degrees(), Feeds::Extreme),
    c("target_beta_deg", |o| o.target_euler_rad[1].to_degrees(), Feeds::Extreme),
    c("-target_beta_deg", |o| -o.target_euler_rad[1].to_degrees(), Feeds::Extreme),
    wrapping("target_gamma_deg", |o| o.target_euler_rad[2].to_degrees(), Feeds::Extreme),
    wrapping("-target_gamma_deg", |o| -o.target_euler_rad[2].to_degrees(), Feeds::Extreme),
    c("theta_deg", |o| o.theta_rad.to_degrees(), Feeds::Risk(Risk::Spin)),
    c("-theta_deg", |o| -o.theta_rad.to_degrees(), Feeds::Risk(Risk::Spin)),
    c("phi_deg", |o| o.phi_rad.to_degrees(), Feeds::Extreme),
    c("-phi_deg", |o| -o.phi_rad.to_degrees(), Feeds::Extreme),
    c("tether_shortfall_m", |o| -o.tether_elongation_m, Feeds::Slack(0)),
    c("bridle_shortfall_m[0]", |o| -o.bridle_elongation_m[0], Feeds::Slack(1)),
    c("bridle_shortfall_m[1]", |o| -o.bridle_elongation_m[1], Feeds::Slack(2)),
    c("bridle_shortfall_m[2]", |o| -o.bridle_elongation_m[2], Feeds::Slack(3)),
    c("bridle_shortfall_m[3]", |o| -o.bridle_elongation_m[3], Feeds::Slack(4)),
];

/// All channel values at one instant.
pub fn values(o: &Observables) -> [f64; NCH] {
    CHANNELS.map(|c| (c.value)(o))
}

/// A level a channel is watched for: passed when v > value (or ≥ when
/// `inclusive`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    pub value: f64,
    pub inclusive: bool,
}

impl Level {
    pub fn passes(&self, v: f64) -> bool {
        if self.inclusive {
            v >= self.value
        } else {
            v > self.value
        }
    }
}

/// The levels of one run, resolved from its thresholds.
#[derive(Debug, Clone)]
pub struct Levels {
    /// Risk threshold of each channel that feeds a risk.
    pub risk: [Option<Level>; NCH],
    /// A slack episode: shortfall > slack_margin_m.
    pub episode: Level,
    /// An episode's depth counts once the shortfall reaches slack_depth_m.
    pub depth: Level,
    pub depth_m: f64,
    pub duration_s: f64,
}

impl Levels {
    /// `risk_level(r)` gives the level of risk r in channel units.
    pub fn new(
        risk_level: impl Fn(Risk) -> Level,
        slack_margin_m: f64,
        slack_depth_m: f64,
        slack_duration_s: f64,
    ) -> Self {
        let risk = CHANNELS.map(|c| match c.feeds {
            Feeds::Risk(r) => Some(risk_level(r)),
            _ => None,
        });
        Self {
            risk,
            episode: Level { value: slack_margin_m, inclusive: false },
            depth: Level { value: slack_depth_m, inclusive: true },
            depth_m: slack_depth_m,
            duration_s: slack_duration_s,
        }
    }

    /// Severity of an episode: min(depth / slack_depth_m, duration /
    /// slack_duration_s), the duration term infinite for a zero duration
    /// threshold. ≥ 1 ⇔ depth ≥ slack_depth_m and duration ≥ slack_duration_s.
    pub fn severity(&self, depth_m: f64, duration_s: f64) -> f64 {
        let d = if self.duration_s > 0.0 { duration_s / self.duration_s } else { f64::INFINITY };
        (depth_m / self.depth_m).min(d).max(0.0)
    }
}

/// A channel on one segment as up to three points, monotone between them.
#[derive(Debug, Clone, Copy)]
pub struct Piecewise {
    pub t: [f64; 3],
    pub v: [f64; 3],
    pub n: usize,
}

impl Piecewise {
    pub fn max(&self) -> f64 {
        self.v[..self.n].iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Evaluates the observables on the current step's dense output.
pub trait Probe {
    fn observe(&mut self, t: f64) -> Observables;
}

/// One segment [a, b] of the dense output with the channel values and
/// slopes at both ends.
pub struct Segment {
    pub a: f64,
    pub b: f64,
    pub va: [f64; NCH],
    pub da: [f64; NCH],
    pub vb: [f64; NCH],
    pub db: [f64; NCH],
}

/// Can a function known at the ends of a step of length `h`, with values
/// `va`, `vb` and slopes `da`, `db` there, have an interior maximum
/// (`sign` = 1) or minimum (`sign` = −1) beyond `trigger`? The slopes must
/// change sign across the step, and the bound max(va, vb) + max(|da|, |db|)·h
/// (twice what a parabola reaches) must pass the trigger.
pub fn interior_extremum(va: f64, vb: f64, da: f64, db: f64, h: f64, sign: f64, trigger: f64) -> bool {
    let (da, db) = (sign * da, sign * db);
    if !(da > 0.0 && db < 0.0) {
        return false;
    }
    let bound = (sign * va).max(sign * vb) + da.abs().max(db.abs()) * h;
    bound > sign * trigger
}

fn interior(seg: &Segment, k: usize, sign: f64, trigger: f64) -> bool {
    interior_extremum(seg.va[k], seg.vb[k], seg.da[k], seg.db[k], seg.b - seg.a, sign, trigger)
}

/// The interior extremum of channel k (`sign` 1: max, −1: min) by Brent's
/// maximiser on the dense output, as a point strictly inside, if it beats
/// both ends.
fn refine(seg: &Segment, k: usize, sign: f64, probe: &mut impl Probe) -> Option<(f64, f64)> {
    let f = CHANNELS[k].value;
    let tol = 1e-9 * (seg.b - seg.a);
    let (t, v) = brent_max(|s| sign * f(&probe.observe(s)), seg.a, seg.b, tol);
    let edge = (sign * seg.va[k]).max(sign * seg.vb[k]);
    (t > seg.a && t < seg.b && v > edge).then_some((t, sign * v))
}

/// The points of channel k on the segment: the ends, and the interior
/// extremum where the slopes show one that can matter. `max_trigger` is the
/// value an interior maximum must be able to exceed to be refined (the
/// running extreme, or a level below it); `min_trigger` likewise for an
/// interior minimum (`None`: minima are not tracked).
pub fn piecewise(
    seg: &Segment,
    k: usize,
    max_trigger: f64,
    min_trigger: Option<f64>,
    probe: &mut impl Probe,
) -> Piecewise {
    if CHANNELS[k].wraps && (seg.vb[k] - seg.va[k]).abs() > WRAP_DEG {
        // The angle passed ±180° inside the step: it rises to its supremum
        // 180° at the wrap (and comes back from it after), so the pieces
        // are a → wrap (monotone up to 180°) and wrap → b.
        let tw = wrap_time(seg, k, probe);
        return Piecewise { t: [seg.a, tw, seg.b], v: [seg.va[k], WRAP_DEG, seg.vb[k]], n: 3 };
    }
    let mut p = Piecewise { t: [seg.a, seg.b, 0.0], v: [seg.va[k], seg.vb[k], 0.0], n: 2 };
    let ext = if interior(seg, k, 1.0, max_trigger) {
        refine(seg, k, 1.0, probe)
    } else if min_trigger.is_some_and(|m| interior(seg, k, -1.0, m)) {
        refine(seg, k, -1.0, probe)
    } else {
        None
    };
    if let Some((t, v)) = ext {
        p = Piecewise { t: [seg.a, t, seg.b], v: [seg.va[k], v, seg.vb[k]], n: 3 };
    }
    p
}

/// Where a wrapping angle reaches ±180°.
const WRAP_DEG: f64 = 180.0;

/// The time in (a, b) where wrapping channel k jumps by ±360°: the last
/// point still within 180° of its value at a, by bisection on the dense
/// output to 1e-9 of the step.
fn wrap_time(seg: &Segment, k: usize, probe: &mut impl Probe) -> f64 {
    let f = CHANNELS[k].value;
    let (mut lo, mut hi) = (seg.a, seg.b);
    let tol = 1e-9 * (seg.b - seg.a);
    while hi - lo > tol {
        let m = 0.5 * (lo + hi);
        if m <= lo || m >= hi {
            break;
        }
        if (f(&probe.observe(m)) - seg.va[k]).abs() <= WRAP_DEG {
            lo = m;
        } else {
            hi = m;
        }
    }
    lo
}

/// The time in (p, q] where channel k changes from not passing `level` at
/// p to passing it at q (or, with `to_passing` false, from passing to not),
/// located by Brent's method and checked: the point returned has q's state.
pub fn locate(
    k: usize,
    level: Level,
    (p, vp): (f64, f64),
    (q, vq): (f64, f64),
    to_passing: bool,
    probe: &mut impl Probe,
) -> f64 {
    let f = CHANNELS[k].value;
    let tol = 1e-12_f64.max(8.0 * f64::EPSILON * q.abs());
    let mut g = |s: f64| f(&probe.observe(s));
    let t = brent_root(|s| g(s) - level.value, p, q, vp - level.value, vq - level.value, tol);
    // Brent ends on q's side of the sign of v − level; at equality the
    // strict/inclusive rule decides, so make sure q's state holds there.
    if level.passes(g(t)) == to_passing {
        return t;
    }
    let (mut lo, mut hi) = (t, q);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if m <= lo || m >= hi {
            break;
        }
        if level.passes(g(m)) == to_passing {
            hi = m;
        } else {
            lo = m;
        }
    }
    hi
}

/// The slack episodes of one cable.
#[derive(Debug, Clone, Default)]
pub struct SlackTracker {
    /// Start, depth so far, first time the depth level was reached.
    open: Option<(f64, f64, Option<f64>)>,
    pub summary: SlackSummary,
    /// The first time an episode became a risk (severity ≥ 1).
    pub risk_t: Option<f64>,
    /// An episode since the cable was last taut: its next slack→taut
    /// switch is a re-tautening.
    slack_since_taut: bool,
}

impl SlackTracker {
    /// An episode open at t = 0 (a start already slack).
    pub fn start_at(&mut self, t: f64, v: f64, lv: &Levels) {
        self.summary.first_episode_t_s = Some(t);
        self.slack_since_taut = true;
        self.open = Some((t, v, lv.depth.passes(v).then_some(t)));
    }

    /// Walks the pieces of channel k on the segment.
    pub fn advance(&mut self, k: usize, pw: &Piecewise, lv: &Levels, probe: &mut impl Probe) {
        for i in 0..pw.n - 1 {
            let (p, q) = ((pw.t[i], pw.v[i]), (pw.t[i + 1], pw.v[i + 1]));
            let (p_in, q_in) = (lv.episode.passes(p.1), lv.episode.passes(q.1));
            match (self.open.is_some(), q_in) {
                (false, true) => {
                    let ts = if p_in { p.0 } else { locate(k, lv.episode, p, q, true, probe) };
                    self.open = Some((ts, lv.episode.value, None));
                    self.slack_since_taut = true;
                    self.summary.first_episode_t_s.get_or_insert(ts);
                    self.deepen(k, p, q, lv, probe);
                }
                (true, true) => self.deepen(k, p, q, lv, probe),
                (true, false) => {
                    let te = locate(k, lv.episode, p, q, false, probe);
                    self.close(te, lv);
                }
                (false, false) => {}
            }
        }
        // An open episode that is already severe is a risk now.
        if let Some((ts, depth, Some(td))) = self.open {
            if self.risk_t.is_none() && lv.severity(depth, pw.t[pw.n - 1] - ts) >= 1.0 {
                self.risk_t = Some(td.max(ts + lv.duration_s));
            }
        }
    }

    /// The open episode reaches q along the piece p → q.
    fn deepen(&mut self, k: usize, p: (f64, f64), q: (f64, f64), lv: &Levels, probe: &mut impl Probe) {
        let Some((ts, depth, td)) = self.open.as_mut() else { return };
        *depth = depth.max(q.1);
        if td.is_none() && lv.depth.passes(q.1) {
            let t = if lv.depth.passes(p.1) { p.0 } else { locate(k, lv.depth, p, q, true, probe) };
            *td = Some(t.max(*ts));
        }
    }

    /// Closes the open episode at `te` (a crossing back, or the run's end).
    pub fn close(&mut self, te: f64, lv: &Levels) {
        let Some((ts, depth, td)) = self.open.take() else { return };
        let dur = (te - ts).max(0.0);
        let sev = lv.severity(depth, dur);
        let s = &mut self.summary;
        s.episodes += 1;
        s.time_total_s += dur;
        s.duration_max_s = s.duration_max_s.max(dur);
        s.severity = s.severity.max(sev);
        if sev >= 1.0 && self.risk_t.is_none() {
            // depth ≥ slack_depth_m, so the depth level was reached.
            let td = td.unwrap_or(ts);
            self.risk_t = Some(td.max(ts + lv.duration_s).min(te));
        }
    }

    /// The cable switched to taut with this tension. A switch that ends no
    /// slack episode (a cable flickering about its natural length) is not a
    /// re-tautening.
    pub fn retaut(&mut self, jump_n: f64) {
        if std::mem::take(&mut self.slack_since_taut) {
            self.summary.retaut_jump_max_n = self.summary.retaut_jump_max_n.max(jump_n);
        }
    }
}

/// The bridles' summary: the worst bridle in each field, episodes summed.
pub fn worst_of(bridles: &[SlackTracker]) -> SlackSummary {
    let mut w = SlackSummary { depth_max_m: f64::NEG_INFINITY, ..Default::default() };
    for b in bridles {
        let s = &b.summary;
        w.depth_max_m = w.depth_max_m.max(s.depth_max_m);
        w.first_episode_t_s = match (w.first_episode_t_s, s.first_episode_t_s) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        w.time_total_s = w.time_total_s.max(s.time_total_s);
        w.duration_max_s = w.duration_max_s.max(s.duration_max_s);
        w.episodes += s.episodes;
        w.retaut_jump_max_n = w.retaut_jump_max_n.max(s.retaut_jump_max_n);
        w.severity = w.severity.max(s.severity);
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_indices_match_names() {
        assert_eq!(CHANNELS[ch::TETHER_T].name, "tether_tension_n");
        assert_eq!(CHANNELS[ch::DIST_NEG].name, "-distance_m");
        assert_eq!(CHANNELS[ch::PSI1].name, "psi1_deg");
        assert_eq!(CHANNELS[ch::TUG_EULER].name, "tug_alpha_deg");
        assert_eq!(CHANNELS[ch::TUG_EULER + 5].name, "-tug_gamma_deg");
        assert_eq!(CHANNELS[ch::TARGET_EULER].name, "target_alpha_deg");
        assert_eq!(CHANNELS[ch::TARGET_EULER + 5].name, "-target_gamma_deg");
        assert_eq!(CHANNELS[ch::THETA].name, "theta_deg");
        assert_eq!(CHANNELS[ch::PHI_NEG].name, "-phi_deg");
        assert_eq!(CHANNELS[ch::TETHER_SHORT].name, "tether_shortfall_m");
        assert_eq!(CHANNELS[ch::BRIDLE_SHORT + 3].name, "bridle_shortfall_m[3]");
        assert_eq!(CHANNELS[ch::BRIDLE_T + 3].name, "bridle_tension_n[3]");
    }

    /// A probe whose target yaw α(t) turns at `rate_deg` per unit time from
    /// `start_deg`, kept in (−180°, 180°] as the model reports it.
    struct Tumbling {
        start_deg: f64,
        rate_deg: f64,
    }

    impl Probe for Tumbling {
        fn observe(&mut self, t: f64) -> Observables {
            let a = (self.start_deg + self.rate_deg * t + 180.0).rem_euclid(360.0) - 180.0;
            Observables {
                t_s: t,
                tether_tension_n: 0.0,
                bridle_tension_n: [0.0; 4],
                tether_length_m: 100.0,
                tether_elongation_m: 0.0,
                bridle_elongation_m: [0.0; 4],
                theta_rad: 0.0,
                phi_rad: 0.0,
                tug_euler_rad: [0.0; 3],
                target_euler_rad: [a.to_radians(), 0.0, 0.0],
                psi1_rad: 0.0,
                psi2_rad: 0.0,
                distance_m: 100.0,
                tug_mass_kg: 1.0,
                a_m: 4.2e7,
                e: 0.0,
                perigee_radius_m: 4.2e7,
                thrust_n: 0.0,
                tug_control_torque_n_m: [0.0; 3],
            }
        }
    }

    fn segment(probe: &mut Tumbling) -> Segment {
        let (oa, ob) = (probe.observe(0.0), probe.observe(1.0));
        let va = std::array::from_fn(|k| (CHANNELS[k].value)(&oa));
        let vb = std::array::from_fn(|k| (CHANNELS[k].value)(&ob));
        let d =
            std::array::from_fn(|k| if CHANNELS[k].name.starts_with('-') { -probe.rate_deg } else { probe.rate_deg });
        Segment { a: 0.0, b: 1.0, va, da: d, vb, db: d }
    }

    /// An angle that passes ±180° inside a step reached 180°: both the
    /// channel and its negation get a point (t, 180°) at the wrap (closed
    /// form: 170° + 20°·t wraps at t = 0.5), so |α|'s maximum is the 180°
    /// the tumbling body reached, not the 170° of the wrapped ends. A step
    /// that does not wrap keeps its two ends.
    #[test]
    fn a_wrapping_angle_reaches_180_inside_the_step() {
        let mut p = Tumbling { start_deg: 170.0, rate_deg: 20.0 };
        let seg = segment(&mut p);
        for k in [ch::TARGET_EULER, ch::TARGET_EULER + 1] {
            let pw = piecewise(&seg, k, f64::NEG_INFINITY, None, &mut p);
            assert_eq!(pw.n, 3, "{}", CHANNELS[k].name);
            assert_eq!(pw.v[1], 180.0);
            assert!((pw.t[1] - 0.5).abs() < 1e-8, "{} wraps at {}", CHANNELS[k].name, pw.t[1]);
        }
        let mut p = Tumbling { start_deg: 10.0, rate_deg: 20.0 };
        let seg = segment(&mut p);
        let pw = piecewise(&seg, ch::TARGET_EULER, f64::NEG_INFINITY, None, &mut p);
        assert_eq!(pw.n, 2);
        // 30° through radians and back: within rounding.
        assert!((pw.v[0] - 10.0).abs() < 1e-12 && (pw.v[1] - 30.0).abs() < 1e-12, "{:?}", pw.v);
    }

    #[test]
    fn severity_is_one_exactly_at_both_thresholds() {
        let lv = Levels::new(|_| Level { value: 0.0, inclusive: false }, 1e-6, 0.01, 1.0);
        assert_eq!(lv.severity(0.01, 1.0), 1.0);
        assert!(lv.severity(0.01, 0.999) < 1.0);
        assert!(lv.severity(0.0099, 5.0) < 1.0);
        let zero_t = Levels::new(|_| Level { value: 0.0, inclusive: false }, 1e-6, 0.01, 0.0);
        assert_eq!(zero_t.severity(0.02, 0.0), 2.0);
    }
}
