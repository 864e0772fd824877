//! `tcs bench`: the standard scenarios S1–S4, their cost (CPU and wall
//! time, machine-independent counts) and the accuracy contract
//! (`tcs_campaign::studies::accuracy`), optionally its verdict part over a
//! campaign; plus the cost of one right-hand-side evaluation.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use tcs_core::model::{Model, Modes, State};
use tcs_core::params::Method;
use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{Metrics, NoObserver, Scenario};

use tcs_campaign::studies::accuracy;

use crate::exit;

#[derive(Debug, Serialize)]
pub struct BenchRow {
    pub scenario: String,
    pub method: String,
    pub rtol: f64,
    /// Median wall time of `timed_runs` identical runs (one core).
    pub wall_s_per_run: f64,
    /// Median CPU time of this thread per run: what "per core-second"
    /// counts, unaffected by other processes sharing the machine.
    pub cpu_s_per_run: f64,
    pub runs_per_core_second: f64,
    pub timed_runs: usize,
    pub steps: u64,
    pub rejected: u64,
    pub rhs_evaluations: u64,
    pub jacobians: u64,
    pub mode_switches: u64,
    pub event_evaluations: u64,
    /// The accuracy contract (`tcs_campaign::studies::accuracy`): null with `--quick`.
    pub accuracy: Option<Accuracy>,
}

/// The contract's outcome for one row.
#[derive(Debug, Serialize)]
pub struct Accuracy {
    pub ok: bool,
    pub ensemble_members: usize,
    /// The largest |value − tight| / tol over the well-conditioned metrics
    /// (≤ 1 passes) and its metric.
    pub worst_score: f64,
    pub worst_metric: String,
    /// Metrics whose ensemble of perturbed tight runs spreads wider than
    /// their tol: each must lie within the ensemble's range.
    pub ill_conditioned: Vec<accuracy::MetricCheck>,
    /// Metrics that break the contract.
    pub failures: Vec<accuracy::MetricCheck>,
}

#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub rhs_ns_per_evaluation: f64,
    pub rows: Vec<BenchRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verdicts: Option<accuracy::VerdictReport>,
}

/// What `tcs bench` runs.
pub struct BenchOptions<'a> {
    pub json: bool,
    pub quick: bool,
    pub methods: &'a [Method],
    pub only: &'a [BenchScenario],
    pub rtol: Option<f64>,
    /// Members of each conditioning ensemble (the tight run included).
    pub ensemble: usize,
    /// A campaign file whose every run's verdict is checked.
    pub verdicts: Option<&'a Path>,
    /// A `control` section applied to S1–S4.
    pub control: Option<&'a Path>,
}

/// The standard scenarios `tcs bench` runs (`--scenario`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchScenario {
    S1,
    S2,
    S3,
    S4,
}

/// The shipped scenario files the benchmark runs, embedded in the binary
/// (an installed `tcs bench` needs no checkout).
fn load(name: &str) -> anyhow::Result<Scenario> {
    let text = match name {
        "case1_target_spin" => include_str!("../campaigns/scenarios/case1_target_spin.json"),
        "case2_transversal" => include_str!("../campaigns/scenarios/case2_transversal.json"),
        "case3_longitudinal" => include_str!("../campaigns/scenarios/case3_longitudinal.json"),
        "table3_0p5n" => include_str!("../campaigns/scenarios/table3_0p5n.json"),
        other => anyhow::bail!("internal error: no embedded scenario {other}"),
    };
    Ok(tcs_io::input::parse_json(text, &format!("campaigns/scenarios/{name}.json"))?)
}

/// CPU time of the calling thread (s).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn rhs_ns() -> f64 {
    let s = Scenario {
        deviation: tcs_core::Deviation { target_rate_deg_s: [0.1, 0.2, 0.5], ..Default::default() },
        ..Default::default()
    };
    let m = Model::new(&s);
    let mut y = m.initial_state(&s);
    y[tcs_core::model::idx::P + 1] += 1e-3;
    let modes = Modes::all_taut();
    let mut dy = State::zeros();
    // The median of five batches of 400 000 evaluations.
    let n = 400_000;
    let mut batches: Vec<f64> = (0..5)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..n {
                y[0] += (i & 1) as f64 * 1e-9;
                m.rhs(0.0, std::hint::black_box(&y), &modes, &mut dy);
                std::hint::black_box(&dy);
            }
            t0.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    batches[2]
}

#[expect(
    clippy::too_many_lines,
    reason = "the benchmark's scenario table, its runs and its printed table in one place"
)]
pub fn run(o: &BenchOptions) -> anyhow::Result<i32> {
    let scenarios: Vec<(BenchScenario, &str, &str, f64)> = vec![
        (BenchScenario::S1, "S1 Case 1 (0.5 deg/s, 0.5 N, 3000 s)", "case1_target_spin", 3000.0),
        (BenchScenario::S2, "S2 Case 2 (0.1 m/s transversal, 0.5 N, 7000 s)", "case2_transversal", 7000.0),
        (BenchScenario::S3, "S3 Case 3 (-0.1 m/s longitudinal, 2 N, 2000 s)", "case3_longitudinal", 2000.0),
        (BenchScenario::S4, "S4 Table 3 reorbit (0.5 N, 22.59 h)", "table3_0p5n", 0.0),
    ];
    // The control section and the verdict campaign are read and checked
    // before any row runs.
    let control = match o.control {
        None => None,
        Some(path) => {
            let c: tcs_core::control::Control = crate::input::read_json(path)?;
            c.validate().map_err(|e| exit::BadInput(format!("--control {}: {e}", path.display())))?;
            Some(c)
        }
    };
    let verdict_campaign = match o.verdicts {
        None => None,
        Some(path) => {
            let mut c = crate::campaign_cmd::load(path)?;
            if c.total_runs() > accuracy::MAX_VERDICT_RUNS {
                return Err(exit::BadInput(format!(
                    "--verdicts {}: {} runs; the verdict check takes at most {} (a default and a tight run each)",
                    path.display(),
                    c.total_runs(),
                    accuracy::MAX_VERDICT_RUNS
                ))
                .into());
            }
            if let Some(r) = o.rtol {
                // The campaign's base at the tolerance under test.
                c = c.at_tolerance(r).map_err(|e| exit::BadInput(format!("--verdicts {}: {e}", path.display())))?;
            }
            Some((path, c))
        }
    };
    let ns = rhs_ns();
    let rtol = o.rtol.unwrap_or(tcs_core::params::Tolerance::default().rtol);
    let mut rows = Vec::new();
    for (key, label, file, dur) in scenarios {
        if (o.quick && file == "table3_0p5n") || (!o.only.is_empty() && !o.only.contains(&key)) {
            continue;
        }
        let mut s = load(file)?;
        if dur > 0.0 {
            s.duration_s = Some(dur);
        }
        let label = match &control {
            Some(c) => {
                s.control = c.clone();
                format!("{label} + control")
            }
            None => label.to_string(),
        };
        // The ensemble does not depend on the method under test: one per
        // scenario (its tight runs at 1000× the tolerance under test).
        let mut ensemble: Option<Vec<Metrics>> = None;
        for &method in o.methods {
            let mut sm = s.clone();
            sm.tolerance.method = method;
            sm.tolerance.rtol = rtol;
            sm.tolerance.atol = rtol;
            let once = || -> anyhow::Result<(Metrics, f64, f64)> {
                let (t0, c0) = (Instant::now(), thread_cpu_s());
                let m = simulate(&sm, &RunOptions::default(), &mut NoObserver)
                    .map_err(|e| exit::Numerical(format!("{file}: {e}")))?;
                Ok((m, t0.elapsed().as_secs_f64(), thread_cpu_s() - c0))
            };
            // The median of repeated runs (at least 1 s of them, at most 15),
            // so that one scheduling hiccup does not make the figure.
            let (m, w, c) = once()?;
            let (mut walls, mut cpus) = (vec![w], vec![c]);
            while walls.len() < 15 && walls.iter().sum::<f64>() < 1.0 {
                let (_, w, c) = once()?;
                walls.push(w);
                cpus.push(c);
            }
            let median = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let (wall, cpu) = (median(&mut walls), median(&mut cpus));
            let acc = if o.quick {
                None
            } else {
                if ensemble.is_none() {
                    // S4's tight runs are the costly part: fewer members.
                    let members = if file == "table3_0p5n" { o.ensemble.min(3) } else { o.ensemble };
                    ensemble = Some(
                        accuracy::ensemble(&sm, members, &RunOptions::default())
                            .map_err(|e| exit::Numerical(format!("{file} (tight run): {e}")))?,
                    );
                }
                let r = accuracy::check(&m, ensemble.as_ref().unwrap());
                let worst = r.worst();
                Some(Accuracy {
                    ok: r.ok(),
                    ensemble_members: r.ensemble_members,
                    worst_score: worst.map_or(0.0, |c| c.score),
                    worst_metric: worst.map_or(String::new(), |c| c.metric.clone()),
                    ill_conditioned: r.ill_conditioned().cloned().collect(),
                    failures: r.failures().cloned().collect(),
                })
            };
            let row = BenchRow {
                scenario: label.clone(),
                method: format!("{method:?}").to_lowercase(),
                rtol,
                wall_s_per_run: wall,
                cpu_s_per_run: cpu,
                runs_per_core_second: 1.0 / cpu,
                timed_runs: walls.len(),
                steps: m.solver.steps,
                rejected: m.solver.rejected,
                rhs_evaluations: m.solver.rhs_evaluations,
                jacobians: m.solver.jacobians,
                mode_switches: m.solver.mode_switches,
                event_evaluations: m.solver.event_evaluations,
                accuracy: acc,
            };
            if !o.json {
                print_row(&row)?;
            }
            rows.push(row);
        }
    }
    let verdicts = match verdict_campaign {
        None => None,
        Some((path, c)) => {
            let done = std::sync::atomic::AtomicU64::new(0);
            let total = c.total_runs();
            let quiet = o.json;
            let rep = accuracy::verdict_check(&c, o.ensemble, &|_| {
                let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if !quiet && (k % 50 == 0 || k == total) {
                    err!("\rverdicts: {k}/{total} runs ");
                }
            });
            if !o.json {
                errln!();
                print_verdicts(path, &rep)?;
            }
            Some(rep)
        }
    };
    let report = BenchReport { rhs_ns_per_evaluation: ns, rows, verdicts };
    if o.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        outln!("right-hand side: {ns:.0} ns per evaluation (single core)");
    }
    let failed: Vec<String> = report
        .rows
        .iter()
        .filter(|r| r.accuracy.as_ref().is_some_and(|a| !a.ok))
        .map(|r| format!("{} {}", r.scenario, r.method))
        .collect();
    let campaign_failed = report.verdicts.as_ref().is_some_and(|v| !v.ok());
    if !failed.is_empty() || campaign_failed {
        if !failed.is_empty() {
            errln!("error: accuracy contract FAILED for {}: {}", failed.len(), failed.join(", "));
        }
        if let Some(v) = report.verdicts.as_ref().filter(|v| !v.ok()) {
            errln!(
                "error: the campaign part of the contract FAILED: {} verdict and {} margin violations ({} allowed), \
                 {} risk probabilities off the tight campaign's",
                v.violations(),
                v.margin_violations(),
                v.allowed_violations(),
                v.probability_failures().count()
            );
        }
        return Ok(exit::FAILED_RUNS);
    }
    Ok(exit::OK)
}

/// The campaign part of the contract, as the terminal shows it.
fn print_verdicts(path: &Path, rep: &accuracy::VerdictReport) -> anyhow::Result<()> {
    outln!(
        "verdicts of {}: {} runs, {} differ from the tight run ({} ill-conditioned, {} violations), {} not compared",
        path.display(),
        rep.runs,
        rep.differences.len(),
        rep.differences.len() - rep.violations(),
        rep.violations(),
        rep.not_compared.len()
    );
    for d in &rep.differences {
        outln!(
            "  run {}: [{}] vs tight [{}]{}",
            d.index,
            d.run.join(", "),
            d.tight.join(", "),
            if d.ill_conditioned { " (ill-conditioned)" } else { " VIOLATION" }
        );
        for e in &d.evidence {
            outln!("    {e}");
        }
    }
    outln!(
        "decisions: {} counted risks' margins or first times off by more than 1e-3 relative ({} ill-conditioned, {} violations)",
        rep.margin_differences.len(),
        rep.margin_differences.len() - rep.margin_violations(),
        rep.margin_violations()
    );
    for d in rep.margin_differences.iter().filter(|d| !d.ill_conditioned) {
        let what = if d.quantity == "margin" { "margin" } else { "first time" };
        outln!(
            "  run {}: {} {what} {:.6} vs tight {:.6} (tol {:.1e}) VIOLATION",
            d.index,
            d.risk,
            d.run,
            d.tight,
            d.tol
        );
    }
    let worst = rep.probabilities.iter().max_by(|a, b| a.score.total_cmp(&b.score));
    if let Some(w) = worst {
        outln!(
            "risk probabilities: worst {} at {} N{}: {}/{} vs tight {}/{} ({} ill-conditioned flips), {:.3} half-widths (at most {}){}",
            w.risk,
            tcs_core::Num(w.thrust_n),
            if w.variant > 0 { format!(" (variant {})", w.variant) } else { String::new() },
            w.count,
            w.runs,
            w.tight_count,
            w.runs,
            w.ill_conditioned_flips,
            w.score,
            accuracy::PROBABILITY_HALF_WIDTHS,
            if w.ok { "" } else { " FAILED" }
        );
    }
    outln!(
        "violations: {} of {} allowed (1 per 1 000 runs){}",
        rep.violations() + rep.margin_violations(),
        rep.allowed_violations(),
        if rep.ok() { "" } else { " FAILED" }
    );
    Ok(())
}

fn print_row(row: &BenchRow) -> anyhow::Result<()> {
    outln!("{} — {} at rtol {:.0e}", row.scenario, row.method, row.rtol);
    outln!(
        "  {:.4} s/run ({:.1} runs/core-s; wall {:.4} s), {} steps, {} rejected, {} RHS, {} Jacobians",
        row.cpu_s_per_run,
        row.runs_per_core_second,
        row.wall_s_per_run,
        row.steps,
        row.rejected,
        row.rhs_evaluations,
        row.jacobians
    );
    match &row.accuracy {
        None => outln!("  accuracy not checked (--quick)"),
        Some(a) => {
            outln!(
                "  accuracy {} (worst {:.2} of tol at {}; ensemble of {})",
                if a.ok { "ok" } else { "FAIL" },
                a.worst_score,
                a.worst_metric,
                a.ensemble_members
            );
            for c in &a.ill_conditioned {
                if let (Some(v), Some((lo, hi))) = (c.value, c.ensemble_range) {
                    outln!(
                        "    ill-conditioned: {} = {v:.6} in [{lo:.6}, {hi:.6}] {}",
                        c.metric,
                        if c.ok { "ok" } else { "FAIL" }
                    );
                } else {
                    outln!(
                        "    ill-conditioned: {} (differs between members) {}",
                        c.metric,
                        if c.ok { "ok" } else { "FAIL" }
                    );
                }
            }
            for c in a.failures.iter().filter(|c| !c.ill_conditioned) {
                outln!("    FAIL {}: {:?} vs tight {:?} (tol {:?})", c.metric, c.value, c.tight, c.tol);
            }
        }
    }
    Ok(())
}
