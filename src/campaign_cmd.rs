//! `tcs campaign run`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tcs_campaign::outputs::report;
use tcs_campaign::run::runner;
use tcs_campaign::{Campaign, CampaignFile, Progress, RunConfig, RunRecord, Shard};
use tcs_core::Risk;

use crate::exit::{self, BadInput};

/// Loads and validates a campaign file; errors name the file and field.
pub fn load(path: &Path) -> anyhow::Result<Campaign> {
    let file: CampaignFile = crate::input::read_kind(path, crate::input::FileKind::Campaign)?;
    Campaign::new(file).map_err(|e| BadInput(format!("{}: {e}", path.display())).into())
}

pub fn default_out(c: &Campaign) -> PathBuf {
    PathBuf::from("reports").join(&c.file.name)
}

pub struct Args {
    pub file: PathBuf,
    pub out: Option<PathBuf>,
    pub threads: Option<usize>,
    pub resume: bool,
    pub dry_run: bool,
    pub quiet: bool,
    pub allow_failures: bool,
    pub shard: Option<Shard>,
    /// Where the shard came from (printed).
    pub shard_source: Option<String>,
}

/// The output folder of a shard inside the campaign's folder.
pub fn shard_folder(out: &Path, s: Shard) -> PathBuf {
    out.join(format!("shard-{}-of-{}", s.k, s.n))
}

/// Parses `K/N`.
pub fn parse_shard(text: &str) -> anyhow::Result<Shard> {
    let bad = || BadInput(format!("--shard: expected K/N with 1 ≤ K ≤ N, got `{text}`"));
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (u64, u64) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || k == 0 || k > n {
        return Err(bad().into());
    }
    Ok(Shard { k, n })
}

fn env_u64(name: &str) -> anyhow::Result<Option<u64>> {
    match std::env::var(name) {
        Ok(v) => v.trim().parse().map(Some).map_err(|_| BadInput(format!("{name}={v}: not a number")).into()),
        Err(_) => Ok(None),
    }
}

/// The shard of this process: `--shard K/N`, else Slurm's job-array
/// variables (SLURM_ARRAY_TASK_ID, _COUNT, _MIN, _STEP), else a Kubernetes
/// Indexed Job's JOB_COMPLETION_INDEX with `--shard-count` or
/// TCS_SHARD_COUNT. Returns the shard and a line saying where it came from.
pub fn resolve_shard(flag: Option<&str>, shard_count: Option<u64>) -> anyhow::Result<(Option<Shard>, Option<String>)> {
    if let Some(f) = flag {
        if shard_count.is_some() {
            return Err(BadInput(
                "--shard-count goes with JOB_COMPLETION_INDEX; --shard K/N names its count itself: give one of the two"
                    .into(),
            )
            .into());
        }
        return Ok((Some(parse_shard(f)?), None));
    }
    let (slurm_id, slurm_count) = (env_u64("SLURM_ARRAY_TASK_ID")?, env_u64("SLURM_ARRAY_TASK_COUNT")?);
    if slurm_id.is_some() && slurm_count.is_none() {
        return Err(BadInput(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: not a job array tcs can shard (run the batch script of `tcs campaign slurm`, or pass --shard K/N)"
                .into(),
        )
        .into());
    }
    if let (Some(id), Some(count)) = (slurm_id, slurm_count) {
        let min = env_u64("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = env_u64("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let k = id.checked_sub(min).map(|x| x / step + 1).unwrap_or(0);
        if k == 0 || k > count {
            return Err(BadInput(format!(
                "SLURM_ARRAY_TASK_ID={id} (min {min}, step {step}) is not one of {count} tasks"
            ))
            .into());
        }
        let s = Shard { k, n: count };
        return Ok((
            Some(s),
            Some(format!("shard {k}/{count} from SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_COUNT={count}")),
        ));
    }
    if let Some(idx) = env_u64("JOB_COMPLETION_INDEX")? {
        let n = match shard_count.or(env_u64("TCS_SHARD_COUNT")?) {
            Some(n) => n,
            None => return Err(BadInput(
                "JOB_COMPLETION_INDEX is set but the shard count is not: pass --shard-count N or set TCS_SHARD_COUNT"
                    .into(),
            )
            .into()),
        };
        if n == 0 || idx >= n {
            return Err(BadInput(format!("JOB_COMPLETION_INDEX={idx} is not below the shard count {n}")).into());
        }
        let s = Shard { k: idx + 1, n };
        return Ok((Some(s), Some(format!("shard {}/{n} from JOB_COMPLETION_INDEX={idx}", idx + 1))));
    }
    Ok((None, None))
}

pub fn run(a: Args) -> anyhow::Result<i32> {
    let c = load(&a.file)?;
    // As `campaign slurm --shards`: at most one shard per run.
    if let Some(s) = a.shard.filter(|s| s.n > c.total_runs().max(1)) {
        return Err(BadInput(format!(
            "--shard {}/{}: the shard count must be in 1..={} (the campaign's runs)",
            s.k,
            s.n,
            c.total_runs()
        ))
        .into());
    }
    let base_out = a.out.clone().unwrap_or_else(|| default_out(&c));
    let out = match a.shard {
        Some(s) => shard_folder(&base_out, s),
        None => base_out,
    };
    crate::input::check_threads(a.threads)?;
    let _lock = tcs_io::fsio::DirLock::acquire(&out).map_err(anyhow::Error::from)?;
    if a.dry_run {
        let n = runner::dry_run(&c, &out, a.shard).map_err(anyhow::Error::from)?;
        if !a.quiet {
            outln!("campaign {}: wrote the draws of {n} runs to {}", c.file.name, out.join(runner::SAMPLES).display());
        }
        return Ok(exit::OK);
    }
    let cfg = RunConfig { out: out.clone(), threads: a.threads, resume: a.resume, shard: a.shard };
    let progress = CliProgress::new(a.quiet);
    if !a.quiet {
        if let Some(src) = &a.shard_source {
            errln!("{src}");
        }
        let shard = a.shard.map(|s| format!(", shard {}/{}", s.k, s.n)).unwrap_or_default();
        let variants = match c.variants.len() {
            0 => String::new(),
            n => format!(" × {n} variants"),
        };
        errln!(
            "campaign {}: {} runs ({} samples × {} thrust levels{variants}{shard}), hash {}, output {}",
            c.file.name,
            c.total_runs(),
            c.samples,
            c.file.thrust_n.len(),
            runner::short_hash(&c.hash),
            out.display()
        );
    }
    on_interrupt_write_manifest(&c, a.shard, &out);
    let tcs_campaign::pipeline::Finished { outcome, map, failed, first_failed } =
        tcs_campaign::pipeline::run_and_report(&c, &cfg, &progress).map_err(anyhow::Error::from)?;
    if !a.quiet {
        let rate = if outcome.wall_s > 0.0 { outcome.ran as f64 / outcome.wall_s } else { 0.0 };
        outln!(
            "{} made ({} already done{}), {:.1} s on {}, {} runs/s",
            crate::term::count(outcome.ran, "run"),
            outcome.already_done,
            if outcome.dropped_torn_line { ", a torn last line dropped" } else { "" },
            outcome.wall_s,
            crate::term::count(outcome.threads as u64, "thread"),
            crate::term::sig3(rate)
        );
        outln!(
            "risk probabilities (95% Wilson interval), per {}thrust level:",
            if c.variants.is_empty() { "" } else { "variant and " }
        );
        out!("{}", report::table(&map));
        outln!("any = at least one of: {}", map.counted_risks.join(", "));
        if a.shard.is_some() {
            outln!("wrote {}/ (this shard's runs; `tcs campaign merge` combines the shards)", out.display());
        } else {
            outln!("wrote {}/risk_map.json, summary.json, runs.jsonl, runs.csv, manifest.json", out.display());
        }
    }
    Ok(failures_code(failed, &first_failed, outcome.in_scope, a.allow_failures))
}

/// SIGINT and SIGTERM (Ctrl-C, `scancel`, a batch time limit): the manifest
/// gets the journal's count at once, then the process exits 128 + signal.
/// The signals are blocked in every thread and taken by one waiting thread,
/// so no run is cut inside a write.
#[cfg(unix)]
fn on_interrupt_write_manifest(c: &Campaign, shard: Option<Shard>, out: &Path) {
    // SAFETY: plain libc calls on a local signal set; the mask is set
    // before the worker threads exist, which inherit it.
    let set = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        set
    };
    let (c, out) = (c.clone(), out.to_path_buf());
    std::thread::spawn(move || {
        let mut sig: libc::c_int = 0;
        // SAFETY: waits on the set blocked above.
        if unsafe { libc::sigwait(&set, &mut sig) } != 0 {
            return;
        }
        match runner::write_interrupted_manifest(&c, shard, &out) {
            Ok((done, _guard)) => {
                errln!(
                    "interrupted: {} holds {done} runs; finish with --resume (same --out{})",
                    out.display(),
                    if shard.is_some() { " and --shard" } else { "" }
                );
                std::process::exit(128 + sig);
            }
            Err(e) => {
                errln!("interrupted: {e}");
                std::process::exit(128 + sig);
            }
        }
    });
}

#[cfg(not(unix))]
fn on_interrupt_write_manifest(_: &Campaign, _: Option<Shard>, _: &Path) {}

/// Failed-run indices named in the message.
pub use tcs_campaign::pipeline::FIRST_FAILED;

/// Prints the failed runs on stderr (never silent) and gives the exit code:
/// 5 when some failed, unless `allow` (then 0 with the same message).
pub fn failures_code(failed: u64, first: &[u64], of: u64, allow: bool) -> i32 {
    if failed == 0 {
        return exit::OK;
    }
    let list: Vec<String> = first.iter().map(u64::to_string).collect();
    let more = if failed as usize > first.len() { ", ..." } else { "" };
    errln!(
        "{}: {failed} of {of} runs failed (first indices: {}{more}); their records carry the message{}",
        if allow { "warning" } else { "error" },
        list.join(", "),
        if allow { "" } else { "; exit 5 (pass --allow-failures to accept)" }
    );
    if allow {
        exit::OK
    } else {
        exit::FAILED_RUNS
    }
}

/// Columns of a plain progress line: it must not wrap on an 80-column terminal.
pub const PROGRESS_WIDTH: usize = 79;

/// `head | counts`, with as many of the comma-separated counts as fit in
/// [`PROGRESS_WIDTH`] columns (the rest cut, marked `...`).
fn progress_line(head: &str, counts: &str) -> String {
    let parts: Vec<&str> = counts.split(", ").filter(|p| !p.is_empty()).collect();
    let mut line = head.to_string();
    for (i, part) in parts.iter().enumerate() {
        let sep = if i == 0 { " | " } else { ", " };
        // Room for ", ..." unless this is the last count.
        let reserve = if i + 1 == parts.len() { 0 } else { 5 };
        if crate::term::width(&line) + sep.len() + crate::term::width(part) + reserve > PROGRESS_WIDTH {
            if i > 0 {
                line += ", ...";
            }
            break;
        }
        line += sep;
        line += part;
    }
    line
}

/// Progress on stderr: a bar on a terminal, plain lines every 10 s
/// otherwise, nothing with --quiet.
struct CliProgress {
    quiet: bool,
    bar: Mutex<Option<ProgressBar>>,
    done: AtomicU64,
    failed: AtomicU64,
    counts: [AtomicU64; Risk::COUNT],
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
            Risk::ALL.iter().zip(&self.counts).map(|(r, c)| format!("{r} {}", c.load(Ordering::Relaxed))).collect();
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
            // wide_msg: the risk counts are cut at the terminal's width.
            ProgressStyle::with_template("{bar:20} {pos}/{len} runs, ETA {eta} | {wide_msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_position(already);
        bar.reset_eta();
        *self.bar.lock().unwrap() = Some(bar);
    }

    fn finished(&self, r: &RunRecord) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        for r in r.risks.occurred().iter() {
            self.counts[r.index()].fetch_add(1, Ordering::Relaxed);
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
            let head = format!(
                "runs {}/{} ({:.0}%), {} runs/s, ETA {:.0} s",
                done + already,
                total,
                100.0 * (done + already) as f64 / total.max(1) as f64,
                crate::term::sig3(rate),
                left
            );
            errln!("{}", progress_line(&head, &self.risk_text()));
        }
    }

    fn end(&self) {
        if let Some(bar) = self.bar.lock().unwrap().take() {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_fit_in_80_columns() {
        let counts =
            "tether_slack 71, bridle_slack 72, collision 10, rupture 0, intertwist 40, attitude_loss 59, spin 2";
        let l = progress_line("runs 72/72 (100%), 11.7 runs/s, ETA 0 s", counts);
        assert_eq!(l, "runs 72/72 (100%), 11.7 runs/s, ETA 0 s | tether_slack 71, bridle_slack 72, ...");
        assert!(crate::term::width(&l) <= PROGRESS_WIDTH, "{l}");
        // A long head keeps only itself; a short list is whole.
        let head = "runs 9999999/10000000 (100%), 12.3 runs/s, ETA 81234 s";
        assert_eq!(progress_line(head, "tether_slack 9999999, spin 2"), head);
        let short = progress_line("runs 1/2 (50%), 1.00 runs/s, ETA 1 s", "spin 0");
        assert_eq!(short, "runs 1/2 (50%), 1.00 runs/s, ETA 1 s | spin 0");
    }
}
