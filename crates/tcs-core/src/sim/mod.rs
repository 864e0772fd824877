//! The simulation driver: steps the model, walks the event table after
//! every accepted step and keeps the running extremes.
//!
//! The stepper takes a step and says what happened ([`Step`]: rejected, or
//! accepted with its dense output). For an accepted step [t, t1] (the cable
//! modes frozen, so the right-hand side is smooth on it) the driver walks
//! the events in the order in which they can cut the step:
//!
//! 1. **Cable switches** (one per cable): the switching function
//!    `h = min(k·Δl, k·Δl + c·l̇)` (eqs. (15)–(16): length at natural, and
//!    spring + damper = 0) must keep the sign of the cable's mode over the
//!    step, inside it too: a change of sign at t1, or an interior excursion
//!    that the slopes at both ends reveal (see [`crate::events`]), is
//!    located on the dense output (Brent) and the step is cut there. The
//!    integration restarts with the new modes: no step straddles a switch.
//!    The sign is tested with a hysteresis of ε = k·max(1 nm,
//!    0.2·max(atol, rtol)), 2 nm at the default tolerance (h + ε while
//!    taut, min(k·Δl, k·Δl + c·l̇ − ε) while slack:
//!    [`crate::model::TENSION_BAND_M`]), so that a cable sitting at its
//!    switch is not stepped switch by switch.
//! 2. **End conditions**: the graveyard condition a(1 − e) ≥ a0 + ΔH, and
//!    the mission-ending risks (rupture, collision) whose first crossing
//!    ends the run: the model has no contact and no broken-tether dynamics,
//!    so nothing after them would mean anything.
//! 3. **Channels** ([`crate::events::CHANNELS`]): every tracked quantity's
//!    extremes on the (possibly cut) step, its risk threshold's first
//!    crossing and the slack episodes of each cable.
//! 4. **Steady means**: ∫T dt and ∫Δl dt over the last 10% of the run, by
//!    three-point Gauss–Legendre on each step's dense output.
//!
//! The node's states are weighted `tolerance.node_error_weight` in the
//! error norm while all five cables are taut, 1 otherwise (set at each mode
//! switch).
//!
//! Output goes through [`Observer`], with a no-op default, so that a Monte
//! Carlo run stores no trace.
//!
//! The parts: [`driver`] (the step loop and the event walk of each step),
//! `probe` (the frozen-mode right-hand side, the stepper with its
//! controller and the dense-output probe), `tracks` (the channels'
//! running extremes, risks and slack episodes) and `steady` (the steady
//! means).

mod driver;
mod probe;
mod steady;
mod tracks;

use crate::error::{InputError, NumericalFailure};
use crate::integrator::{Dopri5, RosW, RODAS5P, ROS34PW2};
use crate::metrics::{Metrics, RiskSet};
use crate::model::{Model, Observables, State};
use crate::params::Method;
use crate::scenario::Scenario;

/// Receives samples of a run. Every method has a no-op default.
pub trait Observer {
    /// A sample at a requested output time; `theta_rad` is unwrapped.
    fn sample(&mut self, _obs: &Observables) {}
    /// The raw state at the same sample times (for invariant checks).
    fn sample_state(&mut self, _t: f64, _y: &State) {}
}

/// An observer that keeps nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

/// An observer that keeps every sample.
#[derive(Default)]
pub struct Recorder {
    pub samples: Vec<Observables>,
}
impl Observer for Recorder {
    fn sample(&mut self, obs: &Observables) {
        self.samples.push(*obs);
    }
}

/// Options of one run that are not part of the physics.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Emit a sample every this many seconds (and at the start and end).
    pub sample_every_s: Option<f64>,
    /// Stop the run at the end of the step in which the first risk of this
    /// set occurs (campaigns that only classify: later risks stay
    /// unknown).
    pub stop_at_first_of: Option<RiskSet>,
    /// Perturb the initial state before integrating (the accuracy
    /// contract's conditioning ensembles; `None` for every real run).
    pub perturb_initial_state: Option<Perturbation>,
}

/// A relative perturbation of the initial state: component i is
/// multiplied by 1 + `rel`·ξᵢ, ξᵢ ∈ [−1, 1) a hash of (`seed`, i), and
/// both quaternions renormalised. Zero components stay zero, so a
/// symmetry of the initial state (an in-plane case) is kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    pub rel: f64,
    pub seed: u64,
}

impl Perturbation {
    /// ξ ∈ [−1, 1) for component `i` (SplitMix64 of seed and index).
    fn xi(&self, i: usize) -> f64 {
        let mut z = self.seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    pub fn apply(&self, y: &mut State) {
        for i in 0..y.len() {
            y[i] *= 1.0 + self.rel * self.xi(i);
        }
        for q in [crate::model::idx::Q1, crate::model::idx::Q2] {
            let n = (q..q + 4).map(|k| y[k] * y[k]).sum::<f64>().sqrt();
            (q..q + 4).for_each(|k| y[k] /= n);
        }
    }
}

/// Why a run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Numerical(#[from] NumericalFailure),
}

impl crate::Classified for RunError {
    fn kind(&self) -> crate::ErrorKind {
        match self {
            RunError::Input(e) => e.kind(),
            RunError::Numerical(e) => e.kind(),
        }
    }
}

pub(crate) fn state_summary(y: &State) -> String {
    let s: Vec<String> = y.iter().map(|x| format!("{x:.6e}")).collect();
    format!(
        "r=[{}] v=[{}] d=[{}] d_dot=[{}] p=[{}] p_dot=[{}] q1=[{}] w1=[{}] q2=[{}] w2=[{}] m1={}",
        s[0..3].join(","),
        s[3..6].join(","),
        s[6..9].join(","),
        s[9..12].join(","),
        s[12..15].join(","),
        s[15..18].join(","),
        s[18..22].join(","),
        s[22..25].join(","),
        s[25..29].join(","),
        s[29..32].join(","),
        s[32]
    )
}

/// Runs a scenario. Validates it first (an input error names the field);
/// a numerical failure is returned with the time and the state.
pub fn simulate(scenario: &Scenario, opts: &RunOptions, observer: &mut impl Observer) -> Result<Metrics, RunError> {
    scenario.validate()?;
    let tol = &scenario.tolerance;
    const N: usize = crate::model::N;
    let model = Model::new(scenario);
    let run = match tol.method {
        Method::Dopri5 => {
            driver::Driver::new(&model, scenario, opts, Dopri5::<N>::new(tol.rtol, tol.atol), observer).run(observer)
        }
        Method::Ros34pw2 => {
            driver::Driver::new(&model, scenario, opts, RosW::<N>::new(ROS34PW2, tol.rtol, tol.atol), observer)
                .run(observer)
        }
        Method::Rodas5p => {
            driver::Driver::new(&model, scenario, opts, RosW::<N>::new(RODAS5P, tol.rtol, tol.atol), observer)
                .run(observer)
        }
    };
    Ok(run?)
}

/// An interior excursion of a cable's switching function counts as a switch
/// when it passes 0 by more than k times this length (1 nm: a thousandth of
/// the 1 µm slack margin).
const EXCURSION_M: f64 = 1e-9;

/// 10 000 cable switches within this span of simulated time are a stall.
const CHATTER_SPAN_S: f64 = 1e-4;
/// At most this many cable switches in one run (a reorbit's rebounds and
/// node bounces make hundreds to tens of thousands).
pub const MAX_MODE_SWITCHES: u64 = 1_000_000;

#[cfg(test)]
mod tests {
    use super::{simulate, NoObserver, RunError, RunOptions};
    use crate::Scenario;

    /// A tug whose propellant runs out ends the run there (#29 item 7):
    /// 5 kg with the default dry mass 2.5 kg at 10 N and Isp 296 s burns
    /// 10/(296·9.80665) = 3.4449e-3 kg/s, and is dry at 2.5/ṁ = 725.69 s
    /// (closed form; the crossing located to 1e-12 s, the mass flow
    /// constant). With a dry mass of 1 kg: 4/ṁ = 1161.1 s. Before, the run
    /// went on to m1 ≈ 0 and ended as a step-size underflow.
    #[test]
    fn a_tug_out_of_propellant_ends_the_run() {
        let mdot = 10.0 / (296.0 * 9.80665);
        for (dry, t_dry) in [(None, 2.5 / mdot), (Some(1.0), 4.0 / mdot)] {
            let mut s = Scenario { thrust_n: 10.0, duration_s: Some(2000.0), ..Default::default() };
            s.params.tug_mass_kg = 5.0;
            s.params.tug_dry_mass_kg = dry;
            let m = simulate(&s, &RunOptions::default(), &mut NoObserver).expect("a clean end");
            assert_eq!(m.end_reason, crate::EndReason::PropellantExhausted);
            assert!((m.final_state.t_s - t_dry).abs() < 1e-6, "{} vs {t_dry}", m.final_state.t_s);
            assert!((m.final_state.tug_mass_kg - s.params.dry_mass_kg()).abs() < 1e-9);
        }
        // A dry mass the tug does not exceed is refused, naming the field.
        let mut s = Scenario::default();
        s.params.tug_dry_mass_kg = Some(1000.0);
        let e = s.validate().unwrap_err();
        assert!(e.to_string().contains("params.tug_dry_mass_kg"), "{e}");
        match simulate(&s, &RunOptions::default(), &mut NoObserver) {
            Err(RunError::Input(_)) => {}
            other => panic!("expected an input error, got {other:?}"),
        }
    }
}
