//! `tcs rare` and `tcs sensitivity`: rare-event and sensitivity studies.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tcs_campaign::studies::study::{self, Study, StudyConfig, StudyError, StudyProgress};
use tcs_campaign::studies::EstimateError;

use crate::exit::{self, BadInput};

pub use crate::cli::StudyArgs as Args;

fn load(path: &Path, block: &str) -> anyhow::Result<Study> {
    let v: serde_json::Value = crate::input::read_json(path)?;
    let kind = if block == "rare" { crate::input::FileKind::Rare } else { crate::input::FileKind::Sensitivity };
    Study::from_value(v, block)
        .map_err(|e| crate::input::hint_kind(BadInput(format!("{}: {e}", path.display())).into(), path, kind))
}

fn study_error(e: StudyError) -> anyhow::Result<i32> {
    match e {
        StudyError::Runner(e) => Err(anyhow::Error::from(e)),
        e @ StudyError::Stopped(EstimateError::Settings(_)) => Err(anyhow::Error::from(e)),
        StudyError::Stopped(m @ EstimateError::Stopped(_)) => {
            errln!("error: the study stopped: {m}\n(the journal keeps every run made; fix the cause, then rerun with --resume)");
            Ok(exit::FAILED_RUNS)
        }
    }
}

/// Runs counted on stderr: a spinner on a terminal, a line every 10 s
/// otherwise, nothing with --quiet.
struct Counter {
    quiet: bool,
    bar: Mutex<Option<ProgressBar>>,
    ran: AtomicU64,
    replayed: AtomicU64,
    last: Mutex<Instant>,
    start: Mutex<Instant>,
}

impl Counter {
    fn new(quiet: bool) -> Self {
        Self {
            quiet,
            bar: Mutex::new(None),
            ran: AtomicU64::new(0),
            replayed: AtomicU64::new(0),
            last: Mutex::new(Instant::now()),
            start: Mutex::new(Instant::now()),
        }
    }
}

impl StudyProgress for Counter {
    fn level_start(&self, thrust_n: f64, max_runs: u64) {
        if self.quiet {
            return;
        }
        *self.start.lock().unwrap() = Instant::now();
        self.ran.store(0, Ordering::Relaxed);
        self.replayed.store(0, Ordering::Relaxed);
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{spinner} {prefix} {pos} runs, {per_sec} | {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_prefix(format!("{thrust_n} N:"));
            bar.set_message(format!("at most {max_runs}"));
            *self.bar.lock().unwrap() = Some(bar);
        } else {
            errln!("{thrust_n} N: at most {max_runs} runs");
        }
    }

    fn run_done(&self, cached: bool) {
        if cached {
            self.replayed.fetch_add(1, Ordering::Relaxed);
        } else {
            self.ran.fetch_add(1, Ordering::Relaxed);
        }
        if self.quiet {
            return;
        }
        if let Some(bar) = self.bar.lock().unwrap().as_ref() {
            bar.inc(1);
            return;
        }
        let mut last = self.last.lock().unwrap();
        if last.elapsed() >= Duration::from_secs(10) {
            *last = Instant::now();
            let ran = self.ran.load(Ordering::Relaxed);
            let el = self.start.lock().unwrap().elapsed().as_secs_f64().max(1e-9);
            errln!(
                "  {ran} runs made, {} replayed, {:.3} runs/s",
                self.replayed.load(Ordering::Relaxed),
                ran as f64 / el
            );
        }
    }

    fn level_end(&self, summary: &str) {
        if let Some(bar) = self.bar.lock().unwrap().take() {
            bar.finish_and_clear();
        }
        if !self.quiet {
            errln!("{summary}");
        }
    }
}

fn prepare(a: &Args, s: &Study) -> anyhow::Result<(PathBuf, tcs_io::fsio::DirLock)> {
    crate::input::check_threads(a.workers.threads)?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("reports").join(&s.campaign.file.name));
    let lock = tcs_io::fsio::DirLock::acquire(&out).map_err(anyhow::Error::from)?;
    Ok((out, lock))
}

/// A probability or bound to three significant digits: 0.0123, 0.5,
/// 1.17e-3, 2.96e-15.
fn sig(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&x.abs()) {
        crate::term::sig3(x)
    } else {
        format!("{x:.2e}")
    }
}

fn print_outcome(o: &study::StudyOutcome, t0: Instant) -> anyhow::Result<()> {
    outln!(
        "{} runs made, {} replayed from the journal, {:.1} s on {} thread{}",
        o.ran,
        o.replayed,
        t0.elapsed().as_secs_f64(),
        o.threads,
        if o.threads == 1 { "" } else { "s" }
    );
    Ok(())
}

/// `tcs rare FILE`.
pub fn rare(a: Args) -> anyhow::Result<i32> {
    let s = load(&a.file, "rare")?;
    let (out, _lock) = prepare(&a, &s)?;
    let study::StudyKind::Rare(block) = &s.kind else { unreachable!("loaded as a rare study") };
    if !a.workers.quiet {
        errln!(
            "rare {}: P({}) by {} at {} thrust levels, {} dispersed inputs, hash {}, output {}",
            s.campaign.file.name,
            if s.risk_name == "any" { format!("any of {}", s.risks.names().join(", ")) } else { s.risk_name.clone() },
            serde_json::to_value(block.method).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(),
            s.campaign.file.thrust_n.len(),
            s.campaign.dims.len(),
            tcs_campaign::run::runner::short_hash(&s.hash),
            out.display()
        );
    }
    let cfg = StudyConfig { out: out.clone(), threads: a.workers.threads, resume: a.resume };
    let t0 = Instant::now();
    let (report, outcome) = match study::run_rare(&s, &cfg, &Counter::new(a.workers.quiet)) {
        Ok(x) => x,
        Err(e) => return study_error(e),
    };
    if !a.workers.quiet {
        print_outcome(&outcome, t0)?;
        outln!("| F (N) | P({}) | CoV | 95% interval | β | runs | brute force, same CoV |", report.risk);
        outln!("| --- | --- | --- | --- | --- | --- | --- |");
        for r in &report.results {
            outln!(
                "| {} | {}{} | {} | [{}, {}] | {} | {} | {} |",
                r.thrust_n,
                sig(r.probability),
                if r.stalled {
                    " (stalled)"
                } else if r.converged {
                    ""
                } else {
                    " (not converged)"
                },
                r.cov.map_or("—".into(), |c| format!("{c:.2}")),
                r.ci95[0].map_or("—".into(), sig),
                r.ci95[1].map_or("—".into(), sig),
                r.reliability_index.map_or("—".into(), |b| format!("{b:.2}")),
                r.runs,
                r.brute_force_runs_same_cov.map_or("—".into(), |b| format!("{:.0}", b))
            );
        }
        for r in &report.results {
            if let (Some(b), Some(pf), Some(a)) = (r.beta, r.form_probability, &r.importance_factors) {
                let mut a: Vec<(&String, &f64)> = a.iter().collect();
                a.sort_by(|x, y| y.1.total_cmp(x.1).then(x.0.cmp(y.0)));
                let top: Vec<String> = a.iter().take(3).map(|(k, v)| format!("{k} {:.2}", v)).collect();
                outln!(
                    "{} N: FORM β = {b:.2}, Φ(−β) = {} against P = {}; importance factors α²: {}",
                    r.thrust_n,
                    sig(pf),
                    sig(r.probability),
                    top.join(", ")
                );
            }
        }
        for r in &report.results {
            for w in &r.warnings {
                outln!("warning: {} N: {w}", r.thrust_n);
            }
        }
        outln!("wrote {}/rare.json, evaluations.jsonl, failures/ (scenario files for tcs simulate)", out.display());
    }
    Ok(exit::OK)
}

/// `tcs sensitivity FILE`.
pub fn sensitivity(a: Args) -> anyhow::Result<i32> {
    let s = load(&a.file, "sensitivity")?;
    let (out, _lock) = prepare(&a, &s)?;
    let study::StudyKind::Sensitivity(block) = &s.kind else { unreachable!("loaded as a sensitivity study") };
    let d = s.campaign.dims.len();
    if !a.workers.quiet {
        errln!(
            "sensitivity {}: {} inputs, N = {}, {} runs per thrust level × {}, hash {}, output {}",
            s.campaign.file.name,
            d,
            block.samples,
            block.samples * (d + 2),
            s.campaign.file.thrust_n.len(),
            tcs_campaign::run::runner::short_hash(&s.hash),
            out.display()
        );
    }
    let cfg = StudyConfig { out: out.clone(), threads: a.workers.threads, resume: a.resume };
    let t0 = Instant::now();
    let (report, outcome) = match study::run_sensitivity(&s, &cfg, &Counter::new(a.workers.quiet)) {
        Ok(x) => x,
        Err(e) => return study_error(e),
    };
    if !a.workers.quiet {
        print_outcome(&outcome, t0)?;
        outln!("largest total Sobol' indices (first-order in brackets) of each risk's performance value:");
        for r in &report.results {
            outln!("{} N:", r.thrust_n);
            for o in r.outputs.iter().filter(|o| o.output.starts_with("performance.")) {
                if o.note.is_some() {
                    outln!("  {:<15} constant: no index", o.output.trim_start_matches("performance."));
                    continue;
                }
                let mut v: Vec<(&String, f64)> = o.total.iter().map(|(k, x)| (k, *x)).collect();
                v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
                // As many of the top three as fit in 100 columns.
                let mut line = format!("  {:<15} ", o.output.trim_start_matches("performance."));
                for (i, (k, x)) in v.iter().take(3).enumerate() {
                    let item =
                        format!("{}{} {:.2} ({:.2})", if i > 0 { ", " } else { "" }, short_path(k), x, o.first[*k]);
                    if line.chars().count() + item.chars().count() > 100 {
                        break;
                    }
                    line += &item;
                }
                outln!("{line}");
                for w in &o.warnings {
                    out!("{}", crate::term::wrap(&format!("warning: {w}"), "    ", "      "));
                }
            }
        }
        outln!("wrote {}/sensitivity.json, evaluations.jsonl", out.display());
    }
    Ok(exit::OK)
}

/// `deviation.target_rate_deg_s.z` → `target_rate_deg_s.z`.
pub fn short_path(p: &str) -> &str {
    p.strip_prefix("deviation.").unwrap_or(p)
}
