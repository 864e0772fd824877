//! The seven risks of a reorbit, in one place: their names, classes and
//! which margin decides each of them.
//!
//! Classes (see `docs/model.md`, "Risks"):
//!
//! | class | risks | meaning |
//! | --- | --- | --- |
//! | mission-ending | rupture, collision | the tow is over; a run ends there |
//! | hazardous | intertwist, spin, attitude loss | the tow may be lost |
//! | operational | tether slack, bridle slack | the tow goes on; slack counts as a risk only when deep and long |
//!
//! "Any risk" in a campaign or an envelope counts a [`RiskSet`], by default
//! the mission-ending and hazardous risks ([`RiskSet::default_counted`]).

use serde::{Deserialize, Serialize};

use crate::params::Thresholds;

/// One risk. The order is the order of every report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Risk {
    TetherSlack,
    BridleSlack,
    Collision,
    Rupture,
    Intertwist,
    AttitudeLoss,
    Spin,
}

/// How bad a risk is for the mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskClass {
    /// The tow is over: the run ends at the first one.
    MissionEnding,
    /// The tow may be lost.
    Hazardous,
    /// The tow goes on.
    Operational,
}

impl RiskClass {
    pub fn name(self) -> &'static str {
        match self {
            Self::MissionEnding => "mission_ending",
            Self::Hazardous => "hazardous",
            Self::Operational => "operational",
        }
    }
}

impl Risk {
    pub const COUNT: usize = 7;
    pub const ALL: [Risk; Risk::COUNT] = [
        Risk::TetherSlack,
        Risk::BridleSlack,
        Risk::Collision,
        Risk::Rupture,
        Risk::Intertwist,
        Risk::AttitudeLoss,
        Risk::Spin,
    ];

    /// Position in [`Risk::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The key used in every file (`tether_slack`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::TetherSlack => "tether_slack",
            Self::BridleSlack => "bridle_slack",
            Self::Collision => "collision",
            Self::Rupture => "rupture",
            Self::Intertwist => "intertwist",
            Self::AttitudeLoss => "attitude_loss",
            Self::Spin => "spin",
        }
    }

    pub fn from_name(name: &str) -> Option<Risk> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    pub fn class(self) -> RiskClass {
        match self {
            Self::Rupture | Self::Collision => RiskClass::MissionEnding,
            Self::Intertwist | Self::Spin | Self::AttitudeLoss => RiskClass::Hazardous,
            Self::TetherSlack | Self::BridleSlack => RiskClass::Operational,
        }
    }

    /// A run ends at the first mission-ending risk.
    pub fn ends_mission(self) -> bool {
        self.class() == RiskClass::MissionEnding
    }

    /// The rule, in words, with the margin that decides it (the margin past
    /// its threshold ⇔ the risk; see [`DecidingMargins::verdicts`]).
    pub fn rule(self) -> &'static str {
        match self {
            Self::TetherSlack => "tether_slack.severity ≥ 1: a slack episode at least slack_depth_m deep and slack_duration_s long",
            Self::BridleSlack => "bridle_slack.severity ≥ 1: a bridle slack episode at least slack_depth_m deep and slack_duration_s long",
            Self::Collision => "distance_min_m < collision_distance_m",
            Self::Rupture => "max(tether_tension_max_n, bridle_tension_max_n) ≥ rupture load",
            Self::Intertwist => "psi1_max_deg > intertwist_deg",
            Self::AttitudeLoss => "tug_euler_max_abs_deg > attitude_loss_deg",
            Self::Spin => "theta_max_abs_deg ≥ spin_deg (θ unwrapped)",
        }
    }
}

impl std::fmt::Display for Risk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The margins that decide the risks, each compared with its threshold by
/// [`Risk::rule`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecidingMargins {
    pub tether_slack_severity: f64,
    pub bridle_slack_severity: f64,
    pub distance_min_m: f64,
    /// Max over the tether and the four bridles.
    pub tension_max_n: f64,
    pub psi1_max_deg: f64,
    /// Max over the tug's three Euler angles.
    pub tug_euler_max_abs_deg: f64,
    pub theta_max_abs_deg: f64,
}

impl DecidingMargins {
    /// The margin that decides risk `r`.
    pub fn of(&self, r: Risk) -> f64 {
        match r {
            Risk::TetherSlack => self.tether_slack_severity,
            Risk::BridleSlack => self.bridle_slack_severity,
            Risk::Collision => self.distance_min_m,
            Risk::Rupture => self.tension_max_n,
            Risk::Intertwist => self.psi1_max_deg,
            Risk::AttitudeLoss => self.tug_euler_max_abs_deg,
            Risk::Spin => self.theta_max_abs_deg,
        }
    }

    /// Each risk's verdict as its margin decides it, with the rupture load
    /// resolved from the parameters. The engine flags a risk exactly when
    /// this holds: margins and verdicts come from the same evaluations.
    pub fn verdicts(&self, th: &Thresholds, rupture_load_n: f64) -> [bool; Risk::COUNT] {
        Risk::ALL.map(|r| match r {
            Risk::TetherSlack => self.tether_slack_severity >= 1.0,
            Risk::BridleSlack => self.bridle_slack_severity >= 1.0,
            Risk::Collision => self.distance_min_m < th.collision_distance_m,
            Risk::Rupture => self.tension_max_n >= rupture_load_n,
            Risk::Intertwist => self.psi1_max_deg > th.intertwist_deg,
            Risk::AttitudeLoss => self.tug_euler_max_abs_deg > th.attitude_loss_deg,
            Risk::Spin => self.theta_max_abs_deg >= th.spin_deg,
        })
    }
}

impl DecidingMargins {
    /// Each risk's performance value: a continuous, dimensionless distance
    /// of its deciding margin past its threshold, ≥ 0 exactly when the risk
    /// occurred (the sign is [`DecidingMargins::verdicts`]; at a margin equal
    /// to the threshold of a strict rule the value is −[`f64::MIN_POSITIVE`]).
    /// In threshold units:
    ///
    /// | risk | performance |
    /// | --- | --- |
    /// | tether, bridle slack | severity − 1 |
    /// | collision | (collision_distance_m − distance_min_m) / collision_distance_m (1 m when that is 0) |
    /// | rupture | tension_max_n / rupture load − 1 |
    /// | intertwist | psi1_max_deg / intertwist_deg − 1 |
    /// | attitude loss | tug_euler_max_abs_deg / attitude_loss_deg − 1 |
    /// | spin | theta_max_abs_deg / spin_deg − 1 |
    ///
    /// This is the limit-state function of the rare-event estimates; "any
    /// risk" of a set is the largest value over the set
    /// ([`DecidingMargins::performance_of`]).
    pub fn performance(&self, th: &Thresholds, rupture_load_n: f64) -> [f64; Risk::COUNT] {
        let verdicts = self.verdicts(th, rupture_load_n);
        let collision_scale = if th.collision_distance_m > 0.0 { th.collision_distance_m } else { 1.0 };
        Risk::ALL.map(|r| {
            let raw = match r {
                Risk::TetherSlack => self.tether_slack_severity - 1.0,
                Risk::BridleSlack => self.bridle_slack_severity - 1.0,
                Risk::Collision => (th.collision_distance_m - self.distance_min_m) / collision_scale,
                Risk::Rupture => self.tension_max_n / rupture_load_n - 1.0,
                Risk::Intertwist => self.psi1_max_deg / th.intertwist_deg - 1.0,
                Risk::AttitudeLoss => self.tug_euler_max_abs_deg / th.attitude_loss_deg - 1.0,
                Risk::Spin => self.theta_max_abs_deg / th.spin_deg - 1.0,
            };
            // Rounding (or a margin exactly at a strict threshold) must not
            // contradict the verdict.
            if verdicts[r.index()] {
                raw.max(0.0)
            } else {
                raw.min(-f64::MIN_POSITIVE)
            }
        })
    }

    /// The performance of "any risk of `set`": the largest over the set
    /// (≥ 0 ⇔ some risk of the set occurred); −∞ for an empty set.
    pub fn performance_of(&self, set: RiskSet, th: &Thresholds, rupture_load_n: f64) -> f64 {
        let p = self.performance(th, rupture_load_n);
        set.iter().map(|r| p[r.index()]).fold(f64::NEG_INFINITY, f64::max)
    }
}

/// A set of risks, e.g. the ones counted for "any risk".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RiskSet(u8);

impl RiskSet {
    pub const EMPTY: RiskSet = RiskSet(0);
    pub const ALL: RiskSet = RiskSet((1 << Risk::COUNT) - 1);

    /// Mission-ending and hazardous risks: what "any risk" counts unless a
    /// file says otherwise.
    pub fn default_counted() -> Self {
        Risk::ALL.into_iter().filter(|r| r.class() != RiskClass::Operational).collect()
    }

    pub fn contains(self, r: Risk) -> bool {
        self.0 & (1 << r.index()) != 0
    }

    pub fn insert(&mut self, r: Risk) {
        self.0 |= 1 << r.index();
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// The members in report order.
    pub fn iter(self) -> impl Iterator<Item = Risk> {
        Risk::ALL.into_iter().filter(move |r| self.contains(*r))
    }

    pub fn names(self) -> Vec<String> {
        self.iter().map(|r| r.name().to_string()).collect()
    }

    /// Parses a list of names; the error names the unknown one.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, RiskNameError> {
        let mut s = Self::EMPTY;
        for n in names {
            let n = n.as_ref();
            match Risk::from_name(n) {
                Some(r) if s.contains(r) => return Err(RiskNameError::Twice(n.to_string())),
                Some(r) => s.insert(r),
                None => return Err(RiskNameError::Unknown(n.to_string())),
            }
        }
        if s.is_empty() {
            return Err(RiskNameError::Empty);
        }
        Ok(s)
    }
}

/// Why a list of risk names is not a [`RiskSet`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RiskNameError {
    #[error("risk `{0}` is listed twice")]
    Twice(String),
    #[error("unknown risk `{0}`; risks: {names}", names = Risk::ALL.map(Risk::name).join(", "))]
    Unknown(String),
    #[error("needs at least one risk")]
    Empty,
}

impl crate::Classified for RiskNameError {
    fn kind(&self) -> crate::ErrorKind {
        crate::ErrorKind::BadInput
    }
}

impl FromIterator<Risk> for RiskSet {
    fn from_iter<I: IntoIterator<Item = Risk>>(iter: I) -> Self {
        let mut s = Self::EMPTY;
        for r in iter {
            s.insert(r);
        }
        s
    }
}

/// One value per risk and one for "any" counted risk (probabilities, counts,
/// performance values). In files an object with one key per risk, in
/// [`Risk::ALL`] order, then `any`; an unknown or missing key is refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PerRiskJson<T>", into = "PerRiskJson<T>")]
#[serde(bound(serialize = "T: Serialize + Clone", deserialize = "T: Deserialize<'de>"))]
pub struct PerRisk<T> {
    /// Indexed by [`Risk::index`].
    pub risks: [T; Risk::COUNT],
    /// Over the counted risks.
    pub any: T,
}

impl<T> PerRisk<T> {
    /// Each risk's value from `f`, and `any`.
    pub fn from_fn(f: impl FnMut(Risk) -> T, any: T) -> Self {
        Self { risks: Risk::ALL.map(f), any }
    }
}

impl<T: Copy> PerRisk<T> {
    pub fn get(&self, r: Risk) -> T {
        self.risks[r.index()]
    }

    /// (name, value) in report order, `any` last.
    pub fn entries(&self) -> [(&'static str, T); Risk::COUNT + 1] {
        let mut out = [("any", self.any); Risk::COUNT + 1];
        for r in Risk::ALL {
            out[r.index()] = (r.name(), self.get(r));
        }
        out
    }
}

impl PerRisk<f64> {
    /// The largest value over `set` (the performance of "any risk of the set").
    pub fn max_over(&self, set: RiskSet) -> f64 {
        set.iter().map(|r| self.get(r)).fold(f64::NEG_INFINITY, f64::max)
    }
}

impl<T> std::ops::Index<Risk> for PerRisk<T> {
    type Output = T;
    fn index(&self, r: Risk) -> &T {
        &self.risks[r.index()]
    }
}

impl<T> std::ops::IndexMut<Risk> for PerRisk<T> {
    fn index_mut(&mut self, r: Risk) -> &mut T {
        &mut self.risks[r.index()]
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PerRiskJson<T> {
    tether_slack: T,
    bridle_slack: T,
    collision: T,
    rupture: T,
    intertwist: T,
    attitude_loss: T,
    spin: T,
    any: T,
}

impl<T> From<PerRiskJson<T>> for PerRisk<T> {
    fn from(j: PerRiskJson<T>) -> Self {
        Self {
            risks: [j.tether_slack, j.bridle_slack, j.collision, j.rupture, j.intertwist, j.attitude_loss, j.spin],
            any: j.any,
        }
    }
}

impl<T> From<PerRisk<T>> for PerRiskJson<T> {
    fn from(p: PerRisk<T>) -> Self {
        let [tether_slack, bridle_slack, collision, rupture, intertwist, attitude_loss, spin] = p.risks;
        Self { tether_slack, bridle_slack, collision, rupture, intertwist, attitude_loss, spin, any: p.any }
    }
}

/// First time (s) of each risk in a run, `None` where it did not occur.
/// In files it is an object with one key per risk.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "RisksJson", into = "RisksJson")]
pub struct Risks([Option<f64>; Risk::COUNT]);

impl Risks {
    pub fn get(&self, r: Risk) -> Option<f64> {
        self.0[r.index()]
    }

    pub fn set(&mut self, r: Risk, t: Option<f64>) {
        self.0[r.index()] = t;
    }

    /// (risk, first time) in report order.
    pub fn iter(&self) -> impl Iterator<Item = (Risk, Option<f64>)> + '_ {
        Risk::ALL.into_iter().map(|r| (r, self.get(r)))
    }

    /// The earliest risk of `set`, if any: (risk, time).
    pub fn first_in(&self, set: RiskSet) -> Option<(Risk, f64)> {
        self.iter()
            .filter(|(r, _)| set.contains(*r))
            .filter_map(|(r, t)| t.map(|t| (r, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The earliest risk of any kind.
    pub fn first(&self) -> Option<(Risk, f64)> {
        self.first_in(RiskSet::ALL)
    }

    /// Did a risk of `set` occur?
    pub fn any_in(&self, set: RiskSet) -> bool {
        set.iter().any(|r| self.get(r).is_some())
    }

    /// The risks that occurred.
    pub fn occurred(&self) -> RiskSet {
        self.iter().filter(|(_, t)| t.is_some()).map(|(r, _)| r).collect()
    }
}

/// The file form of [`Risks`]: one key per risk, in report order.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RisksJson {
    tether_slack: Option<f64>,
    bridle_slack: Option<f64>,
    collision: Option<f64>,
    rupture: Option<f64>,
    intertwist: Option<f64>,
    attitude_loss: Option<f64>,
    spin: Option<f64>,
}

impl From<RisksJson> for Risks {
    fn from(j: RisksJson) -> Self {
        Risks([j.tether_slack, j.bridle_slack, j.collision, j.rupture, j.intertwist, j.attitude_loss, j.spin])
    }
}

impl From<Risks> for RisksJson {
    fn from(r: Risks) -> Self {
        let [tether_slack, bridle_slack, collision, rupture, intertwist, attitude_loss, spin] = r.0;
        RisksJson { tether_slack, bridle_slack, collision, rupture, intertwist, attitude_loss, spin }
    }
}

#[cfg(test)]
mod per_risk_tests {
    use super::*;

    /// The file form names each risk as [`Risk::name`] does, in
    /// [`Risk::ALL`] order, then `any`; and reads back the same values.
    #[test]
    fn per_risk_keys_are_the_risks_names_in_order() {
        let p = PerRisk::from_fn(|r| r.index() as u8, 7);
        let text = serde_json::to_string(&p).unwrap();
        let names: Vec<String> = Risk::ALL.iter().map(|r| r.name().to_string()).chain(["any".to_string()]).collect();
        let expected = names.iter().enumerate().map(|(i, n)| format!("\"{n}\":{i}")).collect::<Vec<_>>().join(",");
        assert_eq!(text, format!("{{{expected}}}"));
        assert_eq!(serde_json::from_str::<PerRisk<u8>>(&text).unwrap(), p);
        assert!(serde_json::from_str::<PerRisk<u8>>(&text.replace("\"spin\"", "\"spun\"")).is_err());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_classes() {
        for r in Risk::ALL {
            assert_eq!(Risk::from_name(r.name()), Some(r));
            assert_eq!(Risk::ALL[r.index()], r);
        }
        let d = RiskSet::default_counted();
        assert_eq!(d.names(), ["collision", "rupture", "intertwist", "attitude_loss", "spin"]);
        assert!(RiskSet::from_names(&["spin", "spin"]).is_err());
        assert!(RiskSet::from_names::<&str>(&[]).is_err());
        assert!(RiskSet::from_names(&["slack"]).unwrap_err().to_string().contains("unknown risk `slack`"));
    }

    /// The performance values' signs are the verdicts, also at a margin
    /// equal to its threshold (strict rules: collision, intertwist,
    /// attitude loss) and for values one ulp either side; the values are the
    /// normalised distances of the table in [`DecidingMargins::performance`].
    #[test]
    fn performance_sign_is_the_verdict() {
        let th = Thresholds::default();
        let load = 2607.5;
        let at = DecidingMargins {
            tether_slack_severity: 1.0,
            bridle_slack_severity: 0.5,
            distance_min_m: th.collision_distance_m,
            tension_max_n: load,
            psi1_max_deg: th.intertwist_deg,
            tug_euler_max_abs_deg: th.attitude_loss_deg,
            theta_max_abs_deg: th.spin_deg,
        };
        let p = at.performance(&th, load);
        assert_eq!(p[Risk::TetherSlack.index()], 0.0);
        assert_eq!(p[Risk::BridleSlack.index()], -0.5);
        assert_eq!(p[Risk::Rupture.index()], 0.0);
        assert_eq!(p[Risk::Spin.index()], 0.0);
        for r in [Risk::Collision, Risk::Intertwist, Risk::AttitudeLoss] {
            assert_eq!(p[r.index()], -f64::MIN_POSITIVE, "{r}");
        }
        let up = |x: f64| f64::from_bits(x.to_bits() + 1);
        let down = |x: f64| f64::from_bits(x.to_bits() - 1);
        for m in [
            at,
            DecidingMargins { tension_max_n: down(load), psi1_max_deg: up(th.intertwist_deg), ..at },
            DecidingMargins {
                distance_min_m: down(th.collision_distance_m),
                theta_max_abs_deg: down(th.spin_deg),
                ..at
            },
            DecidingMargins {
                tether_slack_severity: down(1.0),
                tug_euler_max_abs_deg: 2.0 * th.attitude_loss_deg,
                ..at
            },
        ] {
            let (p, v) = (m.performance(&th, load), m.verdicts(&th, load));
            for r in Risk::ALL {
                assert_eq!(p[r.index()] >= 0.0, v[r.index()], "{r}: {} vs {}", p[r.index()], v[r.index()]);
            }
        }
        let m = DecidingMargins { tug_euler_max_abs_deg: 2.0 * th.attitude_loss_deg, ..at };
        assert_eq!(m.performance(&th, load)[Risk::AttitudeLoss.index()], 1.0);
        let any = m.performance_of(RiskSet::default_counted(), &th, load);
        assert_eq!(any, 1.0);
        assert_eq!(at.performance_of(RiskSet::from_names(&["collision"]).unwrap(), &th, load), -f64::MIN_POSITIVE);
    }

    #[test]
    fn risks_serialise_as_named_keys() {
        let mut r = Risks::default();
        r.set(Risk::Spin, Some(2.5));
        let s = serde_json::to_string(&r).unwrap();
        assert_eq!(
            s,
            r#"{"tether_slack":null,"bridle_slack":null,"collision":null,"rupture":null,"intertwist":null,"attitude_loss":null,"spin":2.5}"#
        );
        assert_eq!(serde_json::from_str::<Risks>(&s).unwrap(), r);
        assert!(serde_json::from_str::<Risks>(r#"{"tether_slack":null,"extra":1}"#).is_err());
    }
}
