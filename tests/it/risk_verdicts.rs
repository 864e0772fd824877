//! Risk verdicts: no crossing inside a step is missed, margins decide the
//! verdicts in every run, mission-ending events end the run.
//!
//! Closed form of the start transient used below: from the reference state
//! (tether at exactly its natural length, every cable unloaded) the target
//! is given a small relative velocity v toward the tug along the tether.
//! While the tether is slack nothing pulls the target, and the tug
//! accelerates away at a = F/m1 (thrust through its centroid, along the
//! tether). The tether's length deficit is then δ(t) = v·t − a·t²/2, largest
//! at t = v/a: δ_max = v²/(2a). It goes slack (a deficit beyond
//! `slack_margin_m` = ε) iff v > v* = √(2aε). Along the track, Hill's
//! equations have no tidal term and the Coriolis term 2nv is 1e-8 of a, so
//! the closed form holds to far better than the 0.5% asserted.

use crate::common;

use crate::common::{repo, run, scenario};
use rayon::prelude::*;
use tcs_campaign::design::sampling::Sampler;
use tcs_campaign::run::record::performance_values;
use tcs_campaign::run::record::Margins;
use tcs_campaign::Campaign;
use tcs_core::{EndReason, Model, Risk, RiskSet, Scenario};

fn from_json(text: &str) -> Scenario {
    serde_json::from_str(text).unwrap()
}

fn rupture_load(s: &Scenario) -> f64 {
    Model::new(s).derived.rupture_load
}

/// Every risk is flagged exactly when its margin is past its threshold, in
/// the metrics and in the run record's margins.
fn assert_consistent(s: &Scenario, what: &str) {
    let m = run(s);
    let occurred = m.risks.occurred();
    let flags = Risk::ALL.map(|r| occurred.contains(r));
    let by_metrics = m.deciding().verdicts(&s.thresholds, rupture_load(s));
    assert_eq!(flags, by_metrics, "{what}: risks {:?} vs margins {:?}", m.risks, m.deciding());
    let by_record = Margins::from_metrics(&m).deciding().verdicts(&s.thresholds, rupture_load(s));
    assert_eq!(flags, by_record, "{what}: record margins");
    // The performance values (the rare-event limit state) have the
    // verdicts' signs, and "any" is ≥ 0 exactly when a counted risk occurred.
    let perf =
        performance_values(&Margins::from_metrics(&m), &s.thresholds, rupture_load(s), RiskSet::default_counted());
    for r in Risk::ALL {
        assert_eq!(perf.get(r) >= 0.0, flags[r.index()], "{what}: performance of {r} = {}", perf.get(r));
    }
    assert_eq!(perf.any >= 0.0, m.risks.any_in(RiskSet::default_counted()), "{what}: performance of any");
    // A mission-ending risk ends the run there.
    if let Some((r, t)) = m.risks.first_in(Risk::ALL.into_iter().filter(|r| r.ends_mission()).collect()) {
        assert_eq!(Some(m.end_reason), EndReason::of_risk(r), "{what}");
        assert!((m.final_state.t_s - t).abs() <= 1e-9 * t.max(1.0), "{what}: ends at {} not {t}", m.final_state.t_s);
    }
}

/// The issue's first example: at 10 N, 0.16 mm/s toward the tug leaves the
/// tether 1.28 µm short at t = v/a = 16 ms, all inside one step; the
/// deficit first exceeds 1 µm at t = (v − √(v² − 2aε))/a = 8.52 ms.
#[test]
fn brief_slack_inside_a_step_is_found() {
    let text = r#"{"thrust_n": 10.0, "duration_s": 300, "deviation": {"rel_velocity_m_s": [0.0, 0.00016, 0.0]}}"#;
    let s = from_json(text);
    let (v, a, eps) = (1.6e-4_f64, 10.0 / 1000.0, 1e-6);
    let t_closed = (v - (v * v - 2.0 * a * eps).sqrt()) / a;
    let m = run(&s);
    let sl = m.tether_slack;
    assert_eq!(sl.episodes, 1, "{sl:?}");
    let t = sl.first_episode_t_s.unwrap();
    assert!((t - t_closed).abs() < 1e-5, "episode at {t} s, closed form {t_closed} s");
    let depth = v * v / (2.0 * a);
    assert!((sl.depth_max_m - depth).abs() < 1e-3 * depth, "depth {} vs {depth}", sl.depth_max_m);
    // 1.3 µm for 15 ms is an operational episode, not the slack risk...
    assert!(m.risks.get(Risk::TetherSlack).is_none());
    // ... unless the thresholds make every episode one.
    let mut s0 = s.clone();
    s0.thresholds.slack_depth_m = 1e-6;
    s0.thresholds.slack_duration_s = 0.0;
    let t_risk = run(&s0).risks.get(Risk::TetherSlack).expect("tether slack flagged");
    assert!((t_risk - t_closed).abs() < 1e-5, "{t_risk} vs {t_closed}");
    assert_consistent(&s0, "example 1");
}

/// The issue's second example: a peak tension above the rupture load
/// inside one step, near 1.81 s, is a rupture, and the run ends there.
#[test]
fn rupture_peak_inside_a_step_is_found() {
    let s = from_json(
        r#"{"thrust_n": 2.0, "duration_s": 60, "deviation": {"rel_velocity_m_s": [0.0, -5.283632858855815, 0.0]}}"#,
    );
    let m = run(&s);
    let t = m.risks.get(Risk::Rupture).expect("rupture");
    assert!((t - 1.81).abs() < 0.01, "{t}");
    assert_eq!(m.end_reason, EndReason::Rupture);
    assert!(m.tether_tension_max_n >= rupture_load(&s));
    assert_consistent(&s, "example 2");
}

/// The start-transient slack threshold v* = √(2Fε/m1) at 0.5, 2 and 10 N:
/// a sweep of 0.25% steps switches from taut to slack once, within 0.5%.
#[test]
fn slack_threshold_matches_closed_form() {
    for f in [0.5, 2.0, 10.0] {
        let v_star = (2.0 * f / 1000.0 * 1e-6_f64).sqrt();
        let vs: Vec<f64> = (0..25).map(|i| v_star * (0.97 + 0.0025 * i as f64)).collect();
        let slack: Vec<bool> = vs
            .par_iter()
            .map(|v| {
                let s = from_json(&format!(
                    r#"{{"thrust_n": {f}, "duration_s": 1, "deviation": {{"rel_velocity_m_s": [0.0, {v}, 0.0]}}}}"#
                ));
                run(&s).tether_slack.episodes > 0
            })
            .collect();
        let switches: Vec<usize> = (1..vs.len()).filter(|&i| slack[i] != slack[i - 1]).collect();
        assert_eq!(switches.len(), 1, "F = {f} N: {slack:?}");
        let i = switches[0];
        assert!(!slack[i - 1] && slack[i], "F = {f} N: slack below the threshold");
        let (lo, hi) = (vs[i - 1] / v_star, vs[i] / v_star);
        println!("F = {f} N: v* = {v_star:.6e} m/s, switch in [{lo:.4}, {hi:.4}] v*");
        assert!(lo > 0.995 && hi < 1.005, "F = {f} N: switch in [{lo}, {hi}] v*");
    }
}

/// 200 velocities across the rupture threshold at 2 N (Case A's axis): the
/// verdict switches once, where the peak tension crosses the rupture load,
/// and the peak tension grows with the velocity below it.
#[test]
fn rupture_verdict_is_monotone_across_the_threshold() {
    let vs: Vec<f64> = (0..200).map(|i| 5.27 + 0.03 * i as f64 / 199.0).collect();
    let out: Vec<(bool, f64)> = vs
        .par_iter()
        .map(|v| {
            let s = from_json(&format!(
                r#"{{"thrust_n": 2.0, "duration_s": 4, "deviation": {{"rel_velocity_m_s": [0.0, -{v}, 0.0]}}}}"#
            ));
            let m = run(&s);
            (m.risks.get(Risk::Rupture).is_some(), m.tether_tension_max_n.max(m.bridle_tension_max_all_n()))
        })
        .collect();
    let load = rupture_load(&Scenario::default());
    let switches: Vec<usize> = (1..out.len()).filter(|&i| out[i].0 != out[i - 1].0).collect();
    assert_eq!(switches.len(), 1, "{:?}", out.iter().map(|o| o.0).collect::<Vec<_>>());
    let i = switches[0];
    assert!(!out[i - 1].0 && out[i].0);
    assert!(out[i - 1].1 < load && out[i].1 >= load, "{} / {} vs {load}", out[i - 1].1, out[i].1);
    for w in out[..i].windows(2) {
        assert!(w[1].1 > w[0].1, "peak tension not increasing below the threshold: {} then {}", w[0].1, w[1].1);
    }
    println!("rupture switch between {} and {} m/s", vs[i - 1], vs[i]);
}

/// `tests/it/campaign.rs`'s campaign: target spin and a truncated normal of
/// the longitudinal velocity at the three thrust levels, 300 s.
const SMALL_TEST_CAMPAIGN: &str = r#"{
  "name": "small", "seed": 7, "samples": 12, "thrust_n": [0.5, 2, 10], "sampler": "random",
  "base": { "duration_s": 300 },
  "dispersions": {
    "deviation.target_rate_deg_s.z": { "uniform": [0.0, 2.5] },
    "deviation.rel_velocity_m_s.y": { "normal": { "mean": -0.3, "std": 0.3, "truncate": [-1.0, 0.2] } }
  }
}"#;

fn campaign(path: &str) -> Campaign {
    let text = std::fs::read_to_string(repo().join(path)).unwrap();
    Campaign::new(serde_json::from_str(&text).unwrap()).unwrap()
}

/// Margins ⇔ verdicts in every run of the shipped `quick` campaign and in
/// a spread of runs of every other shipped campaign (their first and last
/// runs and evenly spaced ones between, at most 24 each), in every run of
/// the end-to-end tests' campaign, and in every shipped scenario. On `quick`, "any counted risk" (mission-ending and
/// hazardous) means something: it differs between the thrust levels and
/// stays below 100% at 10 N (README: 100%, 96%, 83% at 0.5, 2, 10 N).
#[test]
fn margins_decide_the_verdicts_in_shipped_campaigns() {
    let quick = campaign("campaigns/quick.json");
    let qs = Sampler::new(&quick);
    let any: Vec<(f64, bool)> = (0..quick.total_runs())
        .into_par_iter()
        .map(|i| {
            let s = qs.scenario(&qs.run(i)).unwrap();
            (s.thrust_n, run(&s).risks.any_in(quick.counted))
        })
        .collect();
    let p: Vec<f64> = quick
        .file
        .thrust_n
        .iter()
        .map(|f| {
            let v: Vec<bool> = any.iter().filter(|(t, _)| t == f).map(|x| x.1).collect();
            v.iter().filter(|x| **x).count() as f64 / v.len() as f64
        })
        .collect();
    println!("quick: P(any counted risk) = {p:?}");
    assert!(p[0] >= p[1] && p[1] >= p[2] && p[0] > p[2] && p[2] < 1.0, "{p:?}");
    let mut jobs: Vec<(String, Scenario)> = Vec::new();
    for (path, cap) in [
        ("campaigns/quick.json", u64::MAX),
        ("campaigns/nightly.json", 24),
        ("campaigns/dispersion.json", 24),
        ("campaigns/paper_longitudinal_sweep.json", 24),
        ("campaigns/paper_spin_sweep.json", 12),
        ("campaigns/paper_thrust_sweep.json", 12),
        ("campaigns/paper_transversal_sweep.json", 12),
    ] {
        let c = campaign(path);
        let sampler = Sampler::new(&c);
        let n = c.total_runs();
        let k = n.min(cap);
        for j in 0..k {
            let i = if k > 1 { j * (n - 1) / (k - 1) } else { 0 };
            if let Ok(s) = sampler.scenario(&sampler.run(i)) {
                jobs.push((format!("{path} run {i}"), s));
            }
        }
    }
    // The campaign of the end-to-end tests (`tests/it/campaign.rs`), every run.
    let small = Campaign::new(serde_json::from_str(SMALL_TEST_CAMPAIGN).unwrap()).unwrap();
    let ss = Sampler::new(&small);
    for i in 0..small.total_runs() {
        jobs.push((format!("test campaign run {i}"), ss.scenario(&ss.run(i)).unwrap()));
    }
    for e in std::fs::read_dir(repo().join("campaigns/scenarios")).unwrap() {
        let p = e.unwrap().path();
        let mut s: Scenario = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        // Whole reorbits are cut to their first 3000 s.
        s.duration_s = Some(s.t_end_s().min(3000.0));
        jobs.push((p.display().to_string(), s));
    }
    println!("{} runs", jobs.len());
    jobs.par_iter().for_each(|(what, s)| assert_consistent(s, what));
}

/// Case B's collision ends the run at the crossing of D_safe: nothing after
/// the bodies meet is computed (the model has no contact).
#[test]
fn collision_ends_the_run() {
    let s = scenario("caseB_collision");
    let m = run(&s);
    let t = m.risks.get(Risk::Collision).expect("collision");
    assert_eq!(m.end_reason, EndReason::Collision);
    assert_eq!(m.final_state.t_s, t);
    assert!((m.distance_min_m - s.thresholds.collision_distance_m).abs() < 1e-6, "{}", m.distance_min_m);
    assert_consistent(&s, "case B");
}

/// `after_rupture: "cut"`: Case A's tether breaks at the same instant as
/// when the run ends there, carries nothing from then on, and the tug,
/// still thrusting, draws away from the free debris with the relative
/// acceleration F/m1: the distance's second difference over 50 s steps is
/// F/m1 · (50 s)² = 5 m, to 1% (the tug's mass falls by 0.1 kg in 200 s,
/// the gravity gradient over 2 km is 1e-5 of the thrust).
#[test]
fn rupture_with_cut_tether_goes_on() {
    let base = scenario("caseA_rupture");
    let ended = run(&base);
    let mut s = base.clone();
    s.after_rupture = tcs_core::AfterRupture::Cut;
    s.duration_s = Some(200.0);
    let (m, samples) = common::run_sampled(&s, 0.5);
    let t_r = m.risks.get(Risk::Rupture).expect("rupture");
    assert_eq!(Some(t_r), ended.risks.get(Risk::Rupture));
    assert_eq!(m.end_reason, EndReason::Duration);
    assert_eq!(m.final_state.t_s, 200.0);
    assert!(m.tether_tension_max_n >= rupture_load(&s));
    for o in samples.iter().filter(|o| o.t_s > t_r) {
        assert_eq!(o.tether_tension_n, 0.0, "t = {}", o.t_s);
    }
    let d = |t: f64| samples.iter().find(|o| o.t_s >= t).unwrap().distance_m;
    let second = d(200.0) - 2.0 * d(150.0) + d(100.0);
    let expected = 2.0 / 1000.0 * 50.0 * 50.0;
    println!("second difference {second} m, F/m1·Δt² = {expected} m");
    assert!((second - expected).abs() < 0.01 * expected, "{second} vs {expected}");
}

/// A classify-only run stops at its first *counted* risk: Case 3's early
/// slack (5.4 s, operational) does not stop it, its attitude loss (349 s,
/// hazardous) does, at the end of that step; stopping at any risk would
/// have hidden it.
#[test]
fn stop_at_first_counted_risk() {
    use tcs_core::sim::{simulate, RunOptions};
    use tcs_core::RiskSet;
    let s = scenario("case3_longitudinal");
    let full = run(&s);
    let stop = |set: RiskSet| {
        let o = RunOptions { stop_at_first_of: Some(set), ..Default::default() };
        simulate(&s, &o, &mut tcs_core::NoObserver).unwrap()
    };
    let counted = stop(RiskSet::default_counted());
    let t_att = full.risks.get(Risk::AttitudeLoss).unwrap();
    assert_eq!(counted.end_reason, EndReason::FirstRisk);
    assert_eq!(counted.risks.get(Risk::AttitudeLoss), Some(t_att));
    assert!(counted.final_state.t_s >= t_att && counted.final_state.t_s < t_att + 10.0, "{}", counted.final_state.t_s);
    let any = stop(RiskSet::ALL);
    let t_slack = full.risks.get(Risk::TetherSlack).unwrap();
    assert!(t_slack < t_att && any.final_state.t_s < t_slack + 10.0, "{}", any.final_state.t_s);
    assert!(any.risks.get(Risk::AttitudeLoss).is_none());
}

/// A cable hovering at its switch with a loose tolerance (Case 1 at
/// rtol = atol = 1e-3) switched without end while the driver switched at
/// exactly h = 0: 10 000 switches in 7e-6 s of simulated time at
/// t = 20.1 s, a numerical failure (before that a hang: steps of 1e-9 s
/// reset the old per-switch progress guard). With the cables' hysteresis
/// (`tcs_core::model::TENSION_BAND_M`, grown with the tolerance) the run
/// completes: 9 switches measured, 500 allowed.
#[test]
fn a_loose_tolerance_no_longer_chatters() {
    use tcs_core::sim::{simulate, RunOptions};
    let s = from_json(
        r#"{"thrust_n": 0.5, "duration_s": 195, "deviation": {"target_rate_deg_s": [0, 0, 0.5]}, "tolerance": {"rtol": 1e-3, "atol": 1e-3}}"#,
    );
    let m = simulate(&s, &RunOptions::default(), &mut tcs_core::NoObserver).expect("completes");
    eprintln!("{} switches", m.solver.mode_switches);
    assert!(m.solver.mode_switches <= 500, "{} switches", m.solver.mode_switches);
}

/// Run 2 of `campaigns/dispersion.json` (its sampled deviations below):
/// bridle 4 held ~1.4 nm above its natural length,
/// relaxing at zero force (l̇ = −(k/c)·Δl) from t ≈ 950 s, a trajectory
/// tangent to the switching surface. Switched at exactly h = 0 it took
/// 189 282 switches and 218 006 steps at rtol 3e-9 and failed (more than
/// 10⁶ switches by ~1000 s) at 5e-9, then the default; with the
/// hysteresis 984 switches and 25 083 steps at 5e-9, and with the orbit
/// drift (`Model::add_orbit_drift`) 1 016 and 25 589 at 5e-9, 959 and
/// 21 251 at the default 1e-8 (measured): 5 000 switches allowed.
#[test]
fn a_bridle_relaxing_at_zero_force_is_not_stepped_switch_by_switch() {
    use tcs_core::sim::{simulate, RunOptions};
    let s = from_json(
        r#"{"thrust_n": 0.5, "duration_s": 3000, "deviation": {
            "target_rate_deg_s": [-0.3275112330996121, 0.03887911265114415, 0.251930543125759],
            "tug_rate_deg_s": [-0.0007996560468631347, 0.016369177616035235, -0.020713775712772046],
            "target_euler_deg": [0.23029656561944492, 3.2383377459387184, -1.210044370733109],
            "tug_euler_deg": [0.7511944558578768, 0.042244642130719275, 1.573628034512145],
            "rel_velocity_m_s": [0.049675692047708234, -0.10166159220823279, 0.09138215667498926],
            "tether_elongation_m": 0.002449773001237983,
            "swing_deg": [-1.8314589209403755, -4.586799959522829]}}"#,
    );
    // At 5e-9, where it failed, and at the default.
    for rtol in [5e-9, tcs_core::Tolerance::default().rtol] {
        let mut s = s.clone();
        s.tolerance.rtol = rtol;
        s.tolerance.atol = rtol;
        let m = simulate(&s, &RunOptions::default(), &mut tcs_core::NoObserver).expect("completes");
        eprintln!("rtol {rtol:e}: {} switches, {} steps", m.solver.mode_switches, m.solver.steps);
        assert!(m.solver.mode_switches <= 5_000, "{} switches", m.solver.mode_switches);
        assert!(m.solver.steps <= 60_000, "{} steps", m.solver.steps);
    }
}
