//! `tcs campaign run`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tcs_campaign::report;
use tcs_campaign::runner::{self, write_atomic, RUNS};
use tcs_campaign::{Campaign, CampaignFile, Progress, RunConfig, RunRecord, RunnerError, Shard};
use tcs_core::RISK_NAMES;

use crate::exit::{self, BadInput};

/// Loads and validates a campaign file; errors name the file and field.
pub fn load(path: &Path) -> anyhow::Result<Campaign> {
    let file: CampaignFile = crate::input::read_json(path)?;
    Campaign::new(file).map_err(|e| BadInput(format!("{}: {e}", path.display())).into())
}

pub fn default_out(c: &Campaign) -> PathBuf {
    PathBuf::from("reports").join(&c.file.name)
}

pub fn runner_error(e: RunnerError) -> anyhow::Error {
    match e {
        RunnerError::Conflict(m) => BadInput(m).into(),
        RunnerError::Io(m) => anyhow::anyhow!(m),
    }
}

pub struct Args {
    pub file: PathBuf,
    pub out: Option<PathBuf>,
    pub threads: Option<usize>,
    pub resume: bool,
    pub dry_run: bool,
    pub quiet: bool,
    pub shard: Option<Shard>,
}

pub fn run(a: Args) -> anyhow::Result<i32> {
    let c = load(&a.file)?;
    let out = a.out.clone().unwrap_or_else(|| default_out(&c));
    if a.threads == Some(0) {
        return Err(BadInput("--threads: must be at least 1".into()).into());
    }
    if a.dry_run {
        let n = runner::dry_run(&c, &out, a.shard).map_err(runner_error)?;
        if !a.quiet {
            println!(
                "campaign {}: wrote the draws of {n} runs to {}",
                c.file.name,
                out.join(runner::SAMPLES).display()
            );
        }
        return Ok(exit::OK);
    }
    let cfg = RunConfig { out: out.clone(), threads: a.threads, resume: a.resume, shard: a.shard };
    let progress = CliProgress::new(a.quiet);
    if !a.quiet {
        let shard = a.shard.map(|s| format!(", shard {}/{}", s.k, s.n)).unwrap_or_default();
        eprintln!(
            "campaign {}: {} runs ({} samples × {} thrust levels{shard}), hash {}, output {}",
            c.file.name,
            c.total_runs(),
            c.samples,
            c.file.thrust_n.len(),
            &c.hash[..12],
            out.display()
        );
    }
    let outcome = runner::run(&c, &cfg, &progress).map_err(runner_error)?;
    let records = report::read_records(&out.join(RUNS)).with_context(|| "reading the journal")?;
    let (map, summary) = report::build(&c, records);
    write_atomic(&out.join("risk_map.json"), (serde_json::to_string_pretty(&map)? + "\n").as_bytes())
        .map_err(runner_error)?;
    write_atomic(&out.join("summary.json"), (serde_json::to_string_pretty(&summary)? + "\n").as_bytes())
        .map_err(runner_error)?;
    if !a.quiet {
        let rate = if outcome.wall_s > 0.0 { outcome.ran as f64 / outcome.wall_s } else { 0.0 };
        println!(
            "{} runs made ({} already done{}), {:.1} s on {} threads, {:.2} runs/s",
            outcome.ran,
            outcome.already_done,
            if outcome.dropped_torn_line { ", a torn last line dropped" } else { "" },
            outcome.wall_s,
            outcome.threads,
            rate
        );
        println!("risk probabilities (95% Wilson interval), per thrust level:");
        print!("{}", report::table(&map));
        println!("wrote {}/risk_map.json, summary.json, runs.jsonl, manifest.json", out.display());
    }
    Ok(exit::OK)
}

/// Progress on stderr: a bar on a terminal, plain lines every 10 s
/// otherwise, nothing with --quiet.
struct CliProgress {
    quiet: bool,
    bar: Mutex<Option<ProgressBar>>,
    done: AtomicU64,
    failed: AtomicU64,
    counts: [AtomicU64; 7],
    total: AtomicU64,
    already: AtomicU64,
    start: Mutex<Instant>,
    last_line: Mutex<Instant>,
}

impl CliProgress {
    fn new(quiet: bool) -> Self {
        Self {
            quiet,
            bar: Mutex::new(None),
            done: AtomicU64::new(0),
            failed: AtomicU64::new(0),
            counts: Default::default(),
            total: AtomicU64::new(0),
            already: AtomicU64::new(0),
            start: Mutex::new(Instant::now()),
            last_line: Mutex::new(Instant::now()),
        }
    }

    fn risk_text(&self) -> String {
        let mut s: Vec<String> =
            RISK_NAMES.iter().zip(&self.counts).map(|(n, c)| format!("{n} {}", c.load(Ordering::Relaxed))).collect();
        let f = self.failed.load(Ordering::Relaxed);
        if f > 0 {
            s.push(format!("failed {f}"));
        }
        s.join(", ")
    }
}

impl Progress for CliProgress {
    fn start(&self, in_scope: u64, already: u64) {
        self.total.store(in_scope, Ordering::Relaxed);
        self.already.store(already, Ordering::Relaxed);
        *self.start.lock().unwrap() = Instant::now();
        *self.last_line.lock().unwrap() = Instant::now();
        if self.quiet || !std::io::stderr().is_terminal() {
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(in_scope), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {pos}/{len} runs, {per_sec}, ETA {eta} | {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_position(already);
        bar.reset_eta();
        *self.bar.lock().unwrap() = Some(bar);
    }

    fn finished(&self, r: &RunRecord) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        for (k, t) in r.risks.as_array().iter().enumerate() {
            if t.is_some() {
                self.counts[k].fetch_add(1, Ordering::Relaxed);
            }
        }
        if r.status != tcs_campaign::Status::Ok {
            self.failed.fetch_add(1, Ordering::Relaxed);
        }
        if self.quiet {
            return;
        }
        if let Some(bar) = self.bar.lock().unwrap().as_ref() {
            bar.inc(1);
            bar.set_message(self.risk_text());
            return;
        }
        let mut last = self.last_line.lock().unwrap();
        let total = self.total.load(Ordering::Relaxed);
        let already = self.already.load(Ordering::Relaxed);
        if last.elapsed() >= Duration::from_secs(10) || done + already == total {
            *last = Instant::now();
            let el = self.start.lock().unwrap().elapsed().as_secs_f64();
            let rate = done as f64 / el.max(1e-9);
            let left = total.saturating_sub(done + already) as f64 / rate.max(1e-9);
            eprintln!(
                "runs {}/{} ({:.0}%), {:.2} runs/s, ETA {:.0} s | {}",
                done + already,
                total,
                100.0 * (done + already) as f64 / total.max(1) as f64,
                rate,
                left,
                self.risk_text()
            );
        }
    }

    fn end(&self) {
        if let Some(bar) = self.bar.lock().unwrap().take() {
            bar.finish_and_clear();
        }
    }
}
