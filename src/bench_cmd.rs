//! `tcs bench`: the standard scenarios S1–S4, their cost (wall time and
//! machine-independent counts) and an accuracy check against a run at
//! 1000× tighter tolerance; plus the cost of one right-hand-side evaluation.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use tcs_core::model::{Model, Modes, State};
use tcs_core::params::Method;
use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{Metrics, NoObserver, Scenario};

use crate::exit;

/// Relative (or absolute, for values near zero) agreement required of every
/// metric, and of every risk first-time (s), against the tight run; a slack
/// severity (a ratio to its thresholds, decision scale 1) to
/// `METRIC_REL_TOL` absolute.
pub const METRIC_REL_TOL: f64 = 1e-4;
pub const METRIC_ABS_TOL: f64 = 1e-6;
pub const RISK_TIME_TOL_S: f64 = 1e-3;

#[derive(Debug, Serialize)]
pub struct BenchRow {
    pub scenario: String,
    pub method: String,
    pub rtol: f64,
    /// Median wall time of `timed_runs` identical runs (one core).
    pub wall_s_per_run: f64,
    pub runs_per_core_second: f64,
    pub timed_runs: usize,
    pub steps: u64,
    pub rejected: u64,
    pub rhs_evaluations: u64,
    pub jacobians: u64,
    pub mode_switches: u64,
    /// Worst relative difference of a metric against the 1000× tighter run.
    pub accuracy_worst_rel: Option<f64>,
    pub accuracy_worst_metric: Option<String>,
    pub accuracy_ok: Option<bool>,
}

#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub rhs_ns_per_evaluation: f64,
    pub rows: Vec<BenchRow>,
}

fn load(repo: &Path, name: &str) -> anyhow::Result<Scenario> {
    crate::input::read_json(&repo.join("campaigns/scenarios").join(format!("{name}.json")))
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, f64)>) {
    match v {
        serde_json::Value::Object(m) => m.iter().for_each(|(k, x)| flatten(&format!("{prefix}.{k}"), x, out)),
        serde_json::Value::Array(a) => {
            a.iter().enumerate().for_each(|(i, x)| flatten(&format!("{prefix}[{i}]"), x, out))
        }
        serde_json::Value::Number(n) => out.push((prefix.to_string(), n.as_f64().unwrap())),
        serde_json::Value::Null => out.push((prefix.to_string(), f64::NAN)),
        _ => {}
    }
}

/// Worst normalised difference (≤ 1 passes) and its metric name.
pub fn compare(a: &Metrics, b: &Metrics) -> (f64, String) {
    let (mut fa, mut fb) = (Vec::new(), Vec::new());
    flatten("", &serde_json::to_value(a).unwrap(), &mut fa);
    flatten("", &serde_json::to_value(b).unwrap(), &mut fb);
    let mut worst = (0.0_f64, String::new());
    for ((k, x), (_, y)) in fa.iter().zip(&fb) {
        if k.starts_with(".solver") {
            continue;
        }
        let score = if x.is_nan() || y.is_nan() {
            if x.is_nan() && y.is_nan() {
                0.0
            } else {
                f64::INFINITY
            }
        } else if k.starts_with(".risks") {
            (x - y).abs() / RISK_TIME_TOL_S
        } else if k.ends_with("severity") {
            // A ratio to its thresholds: its decision scale is 1.
            (x - y).abs() / METRIC_REL_TOL
        } else {
            (x - y).abs() / (METRIC_REL_TOL * y.abs()).max(METRIC_ABS_TOL)
        };
        if score > worst.0 {
            worst = (score, k.clone());
        }
    }
    worst
}

fn rhs_ns() -> f64 {
    let s = Scenario {
        deviation: tcs_core::Deviation { target_rate_deg_s: [0.1, 0.2, 0.5], ..Default::default() },
        ..Default::default()
    };
    let m = Model::new(&s);
    let mut y = m.initial_state(&s);
    y[tcs_core::model::idx::P + 1] += 1e-3;
    let modes: Modes = [true; 5];
    let mut dy = State::zeros();
    // The median of five batches of 400 000 evaluations.
    let n = 400_000;
    let mut batches: Vec<f64> = (0..5)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..n {
                y[0] += (i & 1) as f64 * 1e-9;
                m.rhs(std::hint::black_box(&y), &modes, &mut dy);
                std::hint::black_box(&dy);
            }
            t0.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    batches[2]
}

pub fn run(
    repo: &Path,
    json: bool,
    quick: bool,
    methods: &[Method],
    only: &[String],
    rtol_override: Option<f64>,
) -> anyhow::Result<i32> {
    let scenarios: Vec<(&str, &str, &str, f64)> = vec![
        ("s1", "S1 Case 1 (0.5 deg/s, 0.5 N, 3000 s)", "case1_target_spin", 3000.0),
        ("s2", "S2 Case 2 (0.1 m/s transversal, 0.5 N, 7000 s)", "case2_transversal", 7000.0),
        ("s3", "S3 Case 3 (-0.1 m/s longitudinal, 2 N, 2000 s)", "case3_longitudinal", 2000.0),
        ("s4", "S4 Table 3 reorbit (0.5 N, 22.59 h)", "table3_0p5n", 0.0),
    ];
    if let Some(bad) = only.iter().find(|o| !scenarios.iter().any(|(k, ..)| k == o)) {
        return Err(exit::BadInput(format!("--scenario: unknown scenario `{bad}` (s1, s2, s3, s4)")).into());
    }
    let ns = rhs_ns();
    let rtol = rtol_override.unwrap_or(tcs_core::params::Tolerance::default().rtol);
    let mut rows = Vec::new();
    for (key, label, file, dur) in scenarios {
        if (quick && file == "table3_0p5n") || (!only.is_empty() && !only.iter().any(|o| o == key)) {
            continue;
        }
        let mut s = load(repo, file)?;
        if dur > 0.0 {
            s.duration_s = Some(dur);
        }
        // The tight run does not depend on the method under test: one per scenario.
        let mut reference: Option<Metrics> = None;
        for &method in methods {
            let mut sm = s.clone();
            sm.tolerance.method = method;
            sm.tolerance.rtol = rtol;
            sm.tolerance.atol = rtol;
            let once = || -> anyhow::Result<(Metrics, f64)> {
                let t0 = Instant::now();
                let m = simulate(&sm, &RunOptions::default(), &mut NoObserver)
                    .map_err(|e| exit::Numerical(format!("{file}: {e}")))?;
                Ok((m, t0.elapsed().as_secs_f64()))
            };
            // The median of repeated runs (at least 1 s of them, at most 15),
            // so that one scheduling hiccup does not make the figure.
            let (m, first) = once()?;
            let mut walls = vec![first];
            while walls.len() < 15 && walls.iter().sum::<f64>() < 1.0 {
                walls.push(once()?.1);
            }
            walls.sort_by(f64::total_cmp);
            let wall = walls[walls.len() / 2];
            // Accuracy: against 1000× tighter (S4: the same check at 100×, the
            // tight run being the costly part).
            let (worst, name, ok) = if quick {
                (None, None, None)
            } else {
                if reference.is_none() {
                    let mut tight = sm.clone();
                    let f = if file == "table3_0p5n" { 100.0 } else { 1000.0 };
                    tight.tolerance.rtol = (rtol / f).max(1e-13);
                    tight.tolerance.atol = (rtol / f).max(1e-13);
                    tight.tolerance.method = Method::Dopri5;
                    let mt = simulate(&tight, &RunOptions::default(), &mut NoObserver)
                        .map_err(|e| exit::Numerical(format!("{file}: {e}")))?;
                    reference = Some(mt);
                }
                let (score, name) = compare(&m, reference.as_ref().unwrap());
                (Some(score * METRIC_REL_TOL), Some(name), Some(score <= 1.0))
            };
            let row = BenchRow {
                scenario: label.to_string(),
                method: format!("{method:?}").to_lowercase(),
                rtol,
                wall_s_per_run: wall,
                runs_per_core_second: 1.0 / wall,
                timed_runs: walls.len(),
                steps: m.solver.steps,
                rejected: m.solver.rejected,
                rhs_evaluations: m.solver.rhs_evaluations,
                jacobians: m.solver.jacobians,
                mode_switches: m.solver.mode_switches,
                accuracy_worst_rel: worst,
                accuracy_worst_metric: name,
                accuracy_ok: ok,
            };
            if !json {
                println!(
                    "{:<48} {:<9} rtol {:>6.0e}: {:>8.3} s/run {:>8.2} runs/core-s {:>9} steps {:>5} rej {:>10} rhs {:>8} jac  accuracy {}",
                    row.scenario,
                    row.method,
                    row.rtol,
                    row.wall_s_per_run,
                    row.runs_per_core_second,
                    row.steps,
                    row.rejected,
                    row.rhs_evaluations,
                    row.jacobians,
                    match (&row.accuracy_ok, row.accuracy_worst_rel, &row.accuracy_worst_metric) {
                        (Some(ok), Some(w), Some(n)) => format!("{} (worst {w:.1e} {n})", if *ok { "ok" } else { "FAIL" }),
                        _ => "not checked".into(),
                    }
                );
            }
            rows.push(row);
        }
    }
    let report = BenchReport { rhs_ns_per_evaluation: ns, rows };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("right-hand side: {ns:.0} ns per evaluation (single core)");
    }
    let failed: Vec<String> = report
        .rows
        .iter()
        .filter(|r| r.accuracy_ok == Some(false))
        .map(|r| format!("{} {}", r.scenario, r.method))
        .collect();
    if !failed.is_empty() {
        eprintln!("error: accuracy check FAILED for {}: {}", failed.len(), failed.join(", "));
        return Ok(exit::FAILED_RUNS);
    }
    Ok(exit::OK)
}
