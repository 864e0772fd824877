//! Running a campaign: the journal `runs.jsonl`, resume, parallel runs.
//!
//! Every finished run is appended to `DIR/runs.jsonl` at once, as one
//! `write` of one line, so killing the process loses at most the runs in
//! flight and leaves at worst a torn last line. `--resume` checks
//! `DIR/manifest.json` (campaign hash, seed, total runs), drops a torn last
//! line and runs only the missing indices. When every run in scope is done
//! the journal is rewritten in index order, so the same campaign gives the
//! same bytes on 1 thread, on N threads and after an interrupt plus resume.

use std::collections::BTreeSet;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::design::sampling::{RunSpec, Sampler};
use crate::design::spec::Campaign;
use crate::error::RunnerError;
use crate::run::record::{execute, RunRecord};
use tcs_core::Risk;
use tcs_io::fsio;

/// Version of the output formats (manifest, records, risk map, summary).
pub const SCHEMA_VERSION: u32 = 4;
/// How every line of `runs.jsonl` and `samples.jsonl` begins: a torn last
/// line is dropped only when it is a beginning of one
/// ([`tcs_io::seal::is_cut_from`]).
pub const RECORD_START: &str = "{\"index\":";
pub const TCS_VERSION: &str = env!("CARGO_PKG_VERSION");

pub const MANIFEST: &str = "manifest.json";
pub const RUNS: &str = "runs.jsonl";
pub const SAMPLES: &str = "samples.jsonl";
/// A copy of the campaign file, so that `merge` can rebuild the reports.
pub const CAMPAIGN_COPY: &str = "campaign.json";
pub const RISK_MAP: &str = "risk_map.json";
pub const SUMMARY: &str = "summary.json";
/// The journal as a flat table ([`crate::outputs::table`]).
pub const RUNS_CSV: &str = "runs.csv";

/// Which run indices a process is responsible for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number.
    pub k: u64,
    pub n: u64,
}

/// `shard K/N`, or `all its runs` for a folder of the whole campaign.
fn shard_words(s: Option<Shard>) -> String {
    s.map_or("all its runs".into(), |s| format!("shard {}/{}", s.k, s.n))
}

impl Shard {
    /// Shard k of n holds the indices i with i mod n = k − 1 (round robin, so
    /// every shard gets every thrust level and a fair share of slow runs).
    pub fn contains(&self, i: u64) -> bool {
        i % self.n == self.k - 1
    }
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub schema_version: u32,
    pub campaign: String,
    pub campaign_hash: String,
    pub seed: u64,
    pub tcs_version: String,
    pub total_runs: u64,
    pub shard: Option<Shard>,
    /// Runs this folder is responsible for.
    pub runs_in_scope: u64,
    pub runs_done: u64,
    pub complete: bool,
}

fn io(path: &Path, e: std::io::Error) -> RunnerError {
    RunnerError::Io { path: path.to_path_buf(), source: e }
}

/// Every file name tcs writes in a campaign folder: none may be a link.
pub const OUTPUT_NAMES: [&str; 7] = [MANIFEST, RUNS, SAMPLES, CAMPAIGN_COPY, RISK_MAP, SUMMARY, RUNS_CSV];

/// `&h[..12]` without panicking on a short or non-ASCII (hand-edited) hash.
pub fn short_hash(h: &str) -> String {
    h.chars().take(12).collect()
}

/// Progress callbacks (the CLI draws bars; tests pass [`NoProgress`]).
pub trait Progress: Sync {
    fn start(&self, _in_scope: u64, _already_done: u64) {}
    fn finished(&self, _r: &RunRecord) {}
    fn end(&self) {}
    /// Asked before each run: `true` stops the campaign (the CLI never
    /// asks; the Python binding on a KeyboardInterrupt). The runs in flight
    /// finish and stay in the journal; [`run`] then writes the manifest and
    /// returns [`RunnerError::Stopped`], and a resume finishes the folder.
    fn stop_requested(&self) -> bool {
        false
    }
}

pub struct NoProgress;
impl Progress for NoProgress {}

/// Options of a campaign run.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub out: PathBuf,
    pub threads: Option<usize>,
    pub resume: bool,
    pub shard: Option<Shard>,
}

/// What a campaign run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub in_scope: u64,
    pub already_done: u64,
    pub ran: u64,
    pub wall_s: f64,
    pub threads: usize,
    /// A torn last line was found and dropped (its run was made again).
    pub dropped_torn_line: bool,
}

impl Manifest {
    pub fn new(c: &Campaign, shard: Option<Shard>, done: u64) -> Self {
        let in_scope = scope(c, shard).count() as u64;
        Self {
            schema_version: SCHEMA_VERSION,
            campaign: c.file.name.clone(),
            campaign_hash: c.hash.clone(),
            seed: c.file.seed,
            tcs_version: TCS_VERSION.to_string(),
            total_runs: c.total_runs(),
            shard,
            runs_in_scope: in_scope,
            runs_done: done,
            complete: done == in_scope,
        }
    }

    pub fn read(dir: &Path) -> Result<Option<Self>, RunnerError> {
        let p = dir.join(MANIFEST);
        match fsio::read_own(&p, tcs_io::limits::MAX_INPUT_BYTES)? {
            Some(t) => serde_json::from_slice(&t)
                .map(Some)
                .map_err(|e| RunnerError::Conflict(format!("{}: not a tcs manifest: {e}", p.display()))),
            None => Ok(None),
        }
    }

    pub fn write(&self, dir: &Path) -> Result<(), RunnerError> {
        let _one_at_a_time = MANIFEST_WRITE.lock().unwrap_or_else(|e| e.into_inner());
        let p = dir.join(MANIFEST);
        write_atomic(&p, (serde_json::to_string_pretty(self).expect("manifest") + "\n").as_bytes())
    }
}

/// Held while a manifest is written; [`write_interrupted_manifest`] keeps
/// it until the process exits, so that no older count lands after its own.
static MANIFEST_WRITE: Mutex<()> = Mutex::new(());
/// Held around each journal append; [`write_interrupted_manifest`] keeps it
/// too, so that the journal holds exactly the runs its manifest counts.
static JOURNAL_WRITE: Mutex<()> = Mutex::new(());

/// Keeps journal appends and manifest writes out until dropped (the
/// process exits first).
pub struct Guards {
    _journal: std::sync::MutexGuard<'static, ()>,
    _manifest: std::sync::MutexGuard<'static, ()>,
}

/// On an interrupt (SIGINT, SIGTERM): writes the manifest with the runs the
/// journal holds now and returns the guard that keeps any other manifest
/// write out until the caller exits. The journal itself needs nothing: each
/// line is one write, and a torn last line is dropped by `--resume`.
pub fn write_interrupted_manifest(
    c: &Campaign,
    shard: Option<Shard>,
    dir: &Path,
) -> Result<(u64, Guards), RunnerError> {
    let journal_guard = JOURNAL_WRITE.lock().unwrap_or_else(|e| e.into_inner());
    let guard = MANIFEST_WRITE.lock().unwrap_or_else(|e| e.into_inner());
    let m = Manifest::new(c, shard, 0);
    let done = journal_lines(&dir.join(RUNS))?.min(m.runs_in_scope);
    // Every run done: the runner has written (or is about to write) the
    // final manifest after compacting; leave it.
    if done < m.runs_in_scope {
        let m = Manifest::new(c, shard, done);
        let p = dir.join(MANIFEST);
        write_atomic(&p, (serde_json::to_string_pretty(&m).expect("manifest") + "\n").as_bytes())?;
    }
    Ok((done, Guards { _journal: journal_guard, _manifest: guard }))
}

/// Writes a file through a unique temporary and a rename, never through a
/// link ([`fsio::write_file`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunnerError> {
    Ok(fsio::write_file(path, bytes)?)
}

/// The indices in scope, in order.
pub fn scope(c: &Campaign, shard: Option<Shard>) -> impl Iterator<Item = u64> {
    (0..c.total_runs()).filter(move |i| shard.is_none_or(|s| s.contains(*i)))
}

/// Reads a journal: the indices present (first occurrence wins) and whether a
/// torn last line was dropped (the file is truncated to its last full line).
/// A damaged line anywhere else is an error naming its line number.
pub fn read_journal(path: &Path, total_runs: u64) -> Result<(BTreeSet<u64>, bool), RunnerError> {
    let mut done = BTreeSet::new();
    let mut one = OneResult::default();
    let Some(mut lines) = fsio::JournalLines::open(path)? else { return Ok((done, false)) };
    let mut good_len: u64 = 0;
    let mut torn = false;
    while let Some(line) = lines.next_line()? {
        let (no, n) = (line.no, line.bytes.len() as u64);
        let checked = RunRecord::from_line(line.bytes);
        let why = checked.as_ref().err().map(ToString::to_string).unwrap_or_default();
        let ours = tcs_io::seal::is_cut_from(line.bytes, RECORD_START);
        match (checked.ok(), line.complete) {
            (Some(r), true) if r.index < total_runs => {
                one.see(path, no, r.index, line.bytes)?;
                done.insert(r.index);
                good_len += n;
            }
            (_, false) if ours => {
                torn = true;
                break;
            }
            (_, false) => {
                return Err(RunnerError::Conflict(format!(
                    "{}:{no}: not a run record, nor the beginning of one cut off: not this campaign's journal",
                    path.display()
                )))
            }
            (Some(r), true) => {
                return Err(RunnerError::Conflict(format!(
                    "{}:{no}: run index {} is outside this campaign's 0..{total_runs}",
                    path.display(),
                    r.index
                )))
            }
            (None, true) => {
                // A line cut off that is the last one is a torn write too
                // (one that reads as JSON but not as its record is an edit).
                if ours && tcs_io::seal::is_torn(line.bytes) && lines.rest_is_blank()? {
                    torn = true;
                    break;
                }
                return Err(RunnerError::Conflict(format!("{}:{no}: not a run record: {why}", path.display())));
            }
        }
    }
    if torn {
        fsio::check_target(path)?;
        let f = OpenOptions::new().write(true).open(path).map_err(|e| io(path, e))?;
        f.set_len(good_len).map_err(|e| io(path, e))?;
    }
    Ok((done, torn))
}

/// Rewrites the journal in index order, one line per index (first wins).
pub fn compact(path: &Path) -> Result<(), RunnerError> {
    let mut lines = fsio::JournalLines::open(path)?
        .ok_or_else(|| io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "missing")))?;
    let mut spans: Vec<(u64, u64, usize)> = Vec::new();
    while let Some(line) = lines.next_line()? {
        #[derive(Deserialize)]
        struct Idx {
            index: u64,
        }
        let offset = line.offset;
        let idx: Idx = serde_json::from_slice(line.bytes)
            .map_err(|e| RunnerError::Conflict(format!("{}: damaged record at byte {offset}: {e}", path.display())))?;
        spans.push((idx.index, offset, line.bytes.len()));
    }
    spans.sort_by_key(|s| s.0);
    spans.dedup_by_key(|s| s.0);
    let mut src = File::open(path).map_err(|e| io(path, e))?;
    fsio::write_with(path, |out| {
        let mut buf = Vec::new();
        for (_, off, len) in spans {
            buf.resize(len, 0);
            src.seek(SeekFrom::Start(off))?;
            src.read_exact(&mut buf)?;
            out.write_all(&buf)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Complete lines of a journal (what `--resume` would keep), without
/// changing the file.
pub fn journal_lines(path: &Path) -> Result<u64, RunnerError> {
    let Some(mut lines) = fsio::JournalLines::open(path)? else { return Ok(0) };
    let mut n = 0;
    while let Some(line) = lines.next_line()? {
        if line.complete && !line.is_blank() {
            n += 1;
        }
    }
    Ok(n)
}

/// The first field of `rec` that is not what campaign `c` draws for its
/// index (its hash, thrust level, sample, values bit for bit), if any.
pub fn draw_mismatch(c: &Campaign, sampler: &Sampler, rec: &RunRecord) -> Option<&'static str> {
    if rec.campaign_hash != c.hash {
        return Some("campaign_hash");
    }
    spec_mismatch(sampler, &sampler.run(rec.index), rec)
}

/// The first field where `rec` is not the run `spec` of `sampler`'s
/// campaign: its campaign hash, index, variant, thrust, sample or drawn
/// values (bit for bit). A study's evaluations are checked with their own
/// spec (index and sample 0, the values the study's coordinates give).
pub fn spec_mismatch(sampler: &Sampler, spec: &RunSpec, rec: &RunRecord) -> Option<&'static str> {
    let same_values = rec.values.len() == spec.values.len()
        && rec.values.iter().zip(&spec.values).all(|(x, y)| x.0 == &y.0 && x.1.to_bits() == y.1.to_bits());
    if rec.campaign_hash != sampler.campaign_hash() {
        Some("campaign_hash")
    } else if rec.index != spec.index {
        Some("index")
    } else if rec.variant != sampler.variant_name(spec.variant) {
        Some("variant")
    } else if rec.thrust_n.to_bits() != spec.thrust_n.to_bits() {
        Some("thrust_n")
    } else if rec.sample != spec.sample {
        Some("sample")
    } else if !same_values {
        Some("values")
    } else {
        None
    }
}

/// Where an `ok` record's outcome is not what its own margins and its
/// scenario give, the first that differs: its performance values must be
/// what its margins give under the campaign's counted risks and the
/// scenario's thresholds (bit for bit: the same arithmetic made them), and
/// no risk may come after the scenario's end (`duration_s`). With
/// [`RunRecord::check`] (risk times ⇔ performance signs) this ties every
/// verdict of the line to its margins.
pub fn performance_mismatch(sampler: &Sampler, rec: &RunRecord) -> Option<String> {
    outcome_mismatch(sampler, &sampler.run(rec.index), rec, sampler.stops_at_first_risk())
}

/// [`performance_mismatch`] of the record of run `spec`, made with
/// (`may_stop`) or without a stop at the first counted risk.
pub fn outcome_mismatch(sampler: &Sampler, spec: &RunSpec, rec: &RunRecord, may_stop: bool) -> Option<String> {
    let (Some(m), Some(p)) = (&rec.margins, &rec.performance) else { return None };
    let Ok(s) = sampler.scenario(spec) else {
        return Some("an ok run whose draws make no valid scenario".into());
    };
    match rec.end_reason {
        Some(tcs_core::EndReason::Graveyard) if s.end != tcs_core::End::Graveyard => {
            return Some(
                "end_reason graveyard in a run whose scenario ends at its duration: the line was edited".into(),
            )
        }
        Some(tcs_core::EndReason::FirstRisk) if !may_stop => {
            return Some("end_reason first_risk in a run made without stop_at_first_risk: the line was edited".into())
        }
        _ => {}
    }
    let end = s.t_end_s();
    for (name, t) in [("tether_slack_time_s", m.tether_slack_time_s), ("bridle_slack_time_s", m.bridle_slack_time_s)] {
        // (Summed over the four bridles: up to four times the run.)
        let most = if name.starts_with("bridle") { 4.0 * end } else { end };
        if t > most * (1.0 + 1e-12) {
            return Some(format!(
                "margins.{name} = {} s is longer than the run can be ({} s): the line was edited",
                tcs_core::Num(t),
                tcs_core::Num(most)
            ));
        }
    }
    if let Some((r, t)) = rec.risks.iter().find_map(|(r, t)| t.filter(|&t| t > end).map(|t| (r, t))) {
        return Some(format!(
            "risks.{} = {} s is after the run's end (its scenario runs at most {} s): the line was edited",
            r.name(),
            tcs_core::Num(t),
            tcs_core::Num(end)
        ));
    }
    let load = tcs_core::params::Derived::new(&s.params, &s.thresholds).rupture_load;
    let want = crate::run::record::performance_values(m, &s.thresholds, load, sampler.counted());
    let field = tcs_core::Risk::ALL
        .into_iter()
        .find(|&r| want.get(r).to_bits() != p.get(r).to_bits())
        .map(|r| r.name())
        .or((want.any.to_bits() != p.any.to_bits()).then_some("any"))?;
    Some(format!(
        "performance.{field} is not what its margins give under the campaign's thresholds: the line was edited"
    ))
}

/// One run, one result: the first line of each index seen in a journal (a
/// hash of its bytes and its line number). A second line for a run must
/// repeat the first byte for byte.
#[derive(Default)]
pub struct OneResult(std::collections::HashMap<u64, (u64, u64)>);

impl OneResult {
    /// Line `no` of `path` holds run `index`: `true` for the run's first
    /// line, `false` for a repeat of it; another content is an error
    /// naming both lines.
    pub fn see(&mut self, path: &Path, no: u64, index: u64, bytes: &[u8]) -> Result<bool, RunnerError> {
        use std::hash::{Hash, Hasher};
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        bytes.hash(&mut hasher);
        let h = hasher.finish();
        match self.0.get(&index) {
            Some(&(h0, _)) if h0 == h => Ok(false),
            Some(&(_, no0)) => Err(RunnerError::Conflict(format!(
                "{}:{no}: run {index} is also line {no0}, with other content: one run, two results",
                path.display()
            ))),
            None => {
                self.0.insert(index, (h, no));
                Ok(true)
            }
        }
    }
}

/// Every check a reader of campaign `c`'s journal makes before it believes
/// a line, in one read-only pass (a torn last line is left to the reader):
/// each line read by [`RunRecord::from_line`] (seal, syntax, the record's
/// own logic), its index inside the campaign, a second line for a run
/// only as a repeat of the first, its draws the campaign's and its
/// performance values what its margins give. `--resume`, `merge`,
/// `export`, `report`, `regress` and `rerun` all call it: none believes a
/// line another refuses. Names file:line.
pub fn check_journal(c: &Campaign, path: &Path) -> Result<(), RunnerError> {
    let Some(mut lines) = fsio::JournalLines::open(path)? else { return Ok(()) };
    let total = c.total_runs();
    let sampler = Sampler::new(c);
    let mut one = OneResult::default();
    while let Some(line) = lines.next_line()? {
        let no = line.no;
        if line.is_blank() {
            continue;
        }
        let ours = tcs_io::seal::is_cut_from(line.bytes, RECORD_START);
        let cut = ours && tcs_io::seal::is_torn(line.bytes);
        let complete = line.complete;
        let rec = match RunRecord::from_line(line.bytes) {
            Ok(r) if complete => r,
            // A line cut off at the end: the reader drops it.
            _ if ours && !complete => return Ok(()),
            _ if cut && lines.rest_is_blank()? => return Ok(()),
            Err(e) => return Err(RunnerError::Conflict(format!("{}:{no}: not a run record: {e}", path.display()))),
            Ok(_) => return Err(RunnerError::Conflict(format!("{}:{no}: not a run record", path.display()))),
        };
        if rec.index >= total {
            return Err(RunnerError::Conflict(format!(
                "{}:{no}: run index {} is outside this campaign's 0..{total}",
                path.display(),
                rec.index
            )));
        }
        if one.see(path, no, rec.index, line.bytes)? {
            belongs(c, &sampler, path, no, &rec)?;
        }
    }
    Ok(())
}

/// Run `rec` (line `no` of `path`) is the run campaign `c` makes at its
/// index (its hash, thrust level, sample and draws), and its performance
/// values are what its margins give.
fn belongs(c: &Campaign, sampler: &Sampler, path: &Path, no: u64, rec: &RunRecord) -> Result<(), RunnerError> {
    if let Some(field) = draw_mismatch(c, sampler, rec) {
        return Err(RunnerError::Conflict(format!(
            "{}:{no}: field `{field}` of run {} is not what campaign `{}` (hash {}, seed {}) draws: not comparable, the journal belongs to another campaign or seed",
            path.display(),
            rec.index,
            c.file.name,
            short_hash(&c.hash),
            c.file.seed
        )));
    }
    if let Some(why) = performance_mismatch(sampler, rec) {
        return Err(RunnerError::Conflict(format!("{}:{no}: run {}: {why}", path.display(), rec.index)));
    }
    Ok(())
}

/// A campaign folder's reports, table and copy of the file are rewritten
/// by every run into it: each must be the file tcs wrote (by how each
/// begins), so that a user's file of one of those names is refused, not
/// replaced.
fn refuse_foreign_outputs(dir: &Path) -> Result<(), RunnerError> {
    let report: &[u8] = b"{\n  \"schema_version\": ";
    let starts: [(&str, &[u8], &str); 4] = [
        (RISK_MAP, report, "a risk map"),
        (SUMMARY, report, "a summary"),
        (CAMPAIGN_COPY, b"{\n  \"name\": ", "the campaign's copy"),
        (RUNS_CSV, b"index,", "a run table"),
    ];
    for (name, start, what) in starts {
        let p = dir.join(name);
        if fsio::begins_with(&p, start)? == Some(false) {
            return Err(RunnerError::Conflict(format!(
                "{}: exists and is not {what} tcs wrote: tcs does not replace a file it did not write; move it",
                p.display()
            )));
        }
    }
    Ok(())
}

/// Checks that every record of the journal is the run this campaign makes
/// at its index (thrust level, sample and every drawn value), so that a
/// journal of another seed or dispersion cannot be resumed or reported
/// under this campaign, and that its performance values are what its
/// margins give. Names the line and the field that differ.
pub fn check_journal_belongs(c: &Campaign, path: &Path) -> Result<(), RunnerError> {
    let Some(mut lines) = fsio::JournalLines::open(path)? else { return Ok(()) };
    let sampler = Sampler::new(c);
    while let Some(line) = lines.next_line()? {
        let no = line.no;
        if !line.complete {
            return Ok(()); // a torn last line: dropped by the reader
        }
        let Ok(rec) = RunRecord::from_line(line.bytes) else {
            continue; // reported by read_journal
        };
        if rec.index >= c.total_runs() {
            continue; // reported by read_journal
        }
        belongs(c, &sampler, path, no, &rec)?;
    }
    Ok(())
}

/// Checks that `dir` can hold this campaign: empty, or (with `resume`) the
/// same campaign.
fn prepare(c: &Campaign, cfg: &RunConfig) -> Result<(), RunnerError> {
    fs::create_dir_all(&cfg.out).map_err(|e| io(&cfg.out, e))?;
    fsio::check_targets(&cfg.out, &OUTPUT_NAMES)?;
    let existing = Manifest::read(&cfg.out)?;
    let journal = cfg.out.join(RUNS);
    match existing {
        Some(m) => {
            if m.campaign_hash != c.hash || m.seed != c.file.seed || m.shard != cfg.shard {
                return Err(RunnerError::Conflict(format!(
                    "{} holds campaign `{}` (hash {}, seed {}, {}), not `{}` (hash {}, seed {}, {}): use another --out",
                    cfg.out.display(),
                    m.campaign,
                    short_hash(&m.campaign_hash),
                    m.seed,
                    shard_words(m.shard),
                    c.file.name,
                    short_hash(&c.hash),
                    c.file.seed,
                    shard_words(cfg.shard)
                )));
            }
            // A complete run of the same campaign is simply reported again;
            // a partial one is only continued on request.
            if !cfg.resume && journal.exists() && !m.complete {
                return Err(RunnerError::Conflict(format!(
                    "{} already holds {} of {} runs of this campaign: add --resume to finish it, or use another --out",
                    cfg.out.display(),
                    journal_lines(&journal)?.min(m.runs_in_scope),
                    m.runs_in_scope
                )));
            }
            check_journal_belongs(c, &journal)?;
            refuse_foreign_outputs(&cfg.out)?;
        }
        None => {
            if journal.exists() {
                return Err(RunnerError::Conflict(format!(
                    "{} has a {RUNS} but no {MANIFEST}: not a tcs campaign folder",
                    cfg.out.display()
                )));
            }
            refuse_foreign_folder(&cfg.out)?;
        }
    }
    Ok(())
}

/// A campaign is written only into a new or empty folder or one of its
/// own (with its manifest): a folder without a manifest may hold what a
/// cluster run puts there before the merge (`shard-K-of-N` folders, the
/// `NAME.sbatch` script of `tcs campaign slurm` and Slurm's
/// `slurm-JOB_TASK.log` files) and a dry run's samples, and nothing else,
/// so that `--out .` in a folder of the user's replaces none of the user's
/// files (their own `summary.json`, `runs.csv`).
pub fn refuse_foreign_folder(dir: &Path) -> Result<(), RunnerError> {
    let foreign = fsio::foreign_entries(dir, |name, is_dir| {
        if is_dir {
            name.starts_with("shard-") && name.contains("-of-")
        } else {
            name == SAMPLES || name.ends_with(".sbatch") || (name.starts_with("slurm-") && name.ends_with(".log"))
        }
    })?;
    match foreign.first() {
        None => Ok(()),
        Some(first) => Err(RunnerError::Conflict(format!(
            "{}: not empty and not a tcs campaign folder (no {MANIFEST}; it holds `{first}`{}): tcs writes a campaign only into a new or empty folder or one of its own; use another --out",
            dir.display(),
            if foreign.len() > 1 { format!(" and {} more", foreign.len() - 1) } else { String::new() }
        ))),
    }
}

/// Runs every missing run in scope, in parallel, appending to the journal;
/// then compacts the journal and writes the manifest.
pub fn run(c: &Campaign, cfg: &RunConfig, progress: &dyn Progress) -> Result<Outcome, RunnerError> {
    prepare(c, cfg)?;
    let journal = cfg.out.join(RUNS);
    let (done, torn) = read_journal(&journal, c.total_runs())?;
    let in_scope = scope(c, cfg.shard).count() as u64;
    let already = scope(c, cfg.shard).filter(|i| done.contains(i)).count() as u64;
    let to_run = in_scope - already;
    Manifest::new(c, cfg.shard, already).write(&cfg.out)?;
    write_campaign_copy(c, &cfg.out)?;

    let threads = tcs_io::limits::pool_threads(cfg.threads, to_run);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RunnerError::ThreadPool(format!("could not start {threads} worker threads: {e}")))?;
    let file = fsio::open_append(&journal)?;
    let writer = Mutex::new((file, already, Instant::now()));
    let write_error: Mutex<Option<RunnerError>> = Mutex::new(None);
    let sampler = Sampler::new(c);
    progress.start(in_scope, already);
    let t0 = Instant::now();
    pool.install(|| {
        // The missing indices are streamed to the pool, never collected.
        scope(c, cfg.shard).filter(|i| !done.contains(i)).par_bridge().for_each(|i| {
            if write_error.lock().unwrap().is_some() || progress.stop_requested() {
                return;
            }
            let rec = readable(execute(&sampler, i, c.file.stop_at_first_risk));
            let line = match rec.to_line() {
                Ok(l) => l + "\n",
                Err(e) => {
                    *write_error.lock().unwrap() = Some(RunnerError::Record { index: i, message: e.to_string() });
                    return;
                }
            };
            let mut w = writer.lock().unwrap();
            let appended = {
                let _one = JOURNAL_WRITE.lock().unwrap_or_else(|e| e.into_inner());
                w.0.write_all(line.as_bytes())
            };
            if let Err(e) = appended {
                *write_error.lock().unwrap() = Some(io(&journal, e));
                return;
            }
            // The manifest's progress counter, at most once a second, so
            // that it is right (to a second) after an interrupt.
            w.1 += 1;
            if w.2.elapsed().as_secs_f64() >= 1.0 {
                w.2 = Instant::now();
                if let Err(e) = Manifest::new(c, cfg.shard, w.1).write(&cfg.out) {
                    *write_error.lock().unwrap() = Some(e);
                    return;
                }
            }
            drop(w);
            progress.finished(&rec);
        })
    });
    let wall_s = t0.elapsed().as_secs_f64();
    progress.end();
    if let Some(e) = write_error.into_inner().unwrap() {
        return Err(e);
    }
    drop(writer);
    if progress.stop_requested() {
        // Stopped: the journal as written (a resume compacts it), the
        // manifest with its count.
        let (done, _) = read_journal(&journal, c.total_runs())?;
        let done_in_scope = scope(c, cfg.shard).filter(|i| done.contains(i)).count() as u64;
        if done_in_scope < in_scope {
            Manifest::new(c, cfg.shard, done_in_scope).write(&cfg.out)?;
            return Err(RunnerError::Stopped { done: done_in_scope, in_scope });
        }
    }
    compact(&journal)?;
    let (done, _) = read_journal(&journal, c.total_runs())?;
    let done_in_scope = scope(c, cfg.shard).filter(|i| done.contains(i)).count() as u64;
    Manifest::new(c, cfg.shard, done_in_scope).write(&cfg.out)?;
    Ok(Outcome { in_scope, already_done: already, ran: to_run, wall_s, threads, dropped_torn_line: torn })
}

/// A record that reads back: JSON has no inf or NaN (serde_json writes them
/// as null, which a number field cannot read), so a run with a non-finite
/// margin or risk time is recorded as a numerical failure instead of a line
/// that would make the journal unreadable.
pub fn readable(mut rec: RunRecord) -> RunRecord {
    let times: Vec<f64> = rec.risks.iter().filter_map(|(_, t)| t).collect();
    // (Draws and thrust levels are finite by validation.)
    let finite = rec.margins.is_none_or(|m| m.as_array().iter().all(|x| x.is_finite()))
        && rec.performance.is_none_or(|p| Risk::ALL.iter().all(|r| p.get(*r).is_finite()) && p.any.is_finite())
        && times.iter().all(|t| t.is_finite());
    if !finite {
        let what = format!("non-finite result (margins {:?}, risk times {:?})", rec.margins, times);
        rec.status = crate::run::record::Status::NumericalFailure;
        rec.end_reason = Some(tcs_core::EndReason::NumericalFailure);
        rec.message = Some(what);
        rec.margins = None;
        rec.performance = None;
        rec.risks = tcs_core::Risks::default();
        rec.first_risk = None;
    }
    rec
}

/// A `samples.jsonl` that a dry run may replace: none, or one whose first
/// line is a planned record tcs wrote (sealed). Anything else is the
/// user's file of that name, which is refused, not overwritten.
fn refuse_foreign_samples(path: &Path) -> Result<(), RunnerError> {
    let Some(mut lines) = fsio::JournalLines::open(path)? else { return Ok(()) };
    let ours = match lines.next_line()? {
        Some(line) => RunRecord::from_line(line.bytes).is_ok_and(|r| r.status == crate::run::record::Status::Planned),
        None => false,
    };
    if ours {
        return Ok(());
    }
    Err(RunnerError::Conflict(format!(
        "{}: not the draws of a tcs --dry-run (its first line is no planned run record): tcs does not replace a file it did not write; use another --out",
        path.display()
    )))
}

/// Writes the draws of every run in scope to `DIR/samples.jsonl`, without
/// simulating: the same records as `runs.jsonl` with status `planned`.
pub fn dry_run(c: &Campaign, out: &Path, shard: Option<Shard>) -> Result<u64, RunnerError> {
    if Manifest::read(out)?.is_none() {
        refuse_foreign_folder(out)?;
    }
    fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let path = out.join(SAMPLES);
    refuse_foreign_samples(&path)?;
    let sampler = Sampler::new(c);
    let mut n = 0;
    fsio::write_with(&path, |w| {
        for i in scope(c, shard) {
            let spec = sampler.run(i);
            let mut rec = RunRecord::planned(&spec);
            rec.campaign_hash = c.hash.clone();
            rec.variant = sampler.variant_name(spec.variant);
            rec.status = crate::run::record::Status::Planned;
            if let Err(e) = sampler.scenario(&spec) {
                rec.status = crate::run::record::Status::InvalidSample;
                rec.message = Some(e.to_string());
            }
            w.write_all(rec.to_line()?.as_bytes())?;
            w.write_all(b"\n")?;
            n += 1;
        }
        Ok(())
    })?;
    Ok(n)
}

/// Writes `campaign.json`, the campaign as parsed (defaults filled in).
pub fn write_campaign_copy(c: &Campaign, dir: &Path) -> Result<(), RunnerError> {
    let text = serde_json::to_string_pretty(&c.file).expect("campaign serialises") + "\n";
    write_atomic(&dir.join(CAMPAIGN_COPY), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::record::{Margins, Status};

    #[test]
    fn a_non_finite_margin_becomes_a_readable_failure() {
        let mut rec = RunRecord {
            index: 3,
            variant: None,
            campaign_hash: "h".into(),
            thrust_n: 0.5,
            sample: 3,
            values: [("deviation.swing_deg.theta".to_string(), 1.0)].into_iter().collect(),
            status: Status::Ok,
            message: None,
            end_reason: Some(tcs_core::EndReason::Duration),
            risks: tcs_core::Risks::default(),
            first_risk: None,
            margins: Some(Margins {
                tether_tension_max_n: f64::INFINITY,
                bridle_tension_max_n: 1.0,
                distance_min_m: f64::NAN,
                psi1_max_deg: 0.0,
                tug_euler_max_abs_deg: 0.0,
                theta_max_abs_deg: 0.0,
                phi_max_abs_deg: 0.0,
                tether_slack_depth_max_m: 0.0,
                tether_slack_time_s: 0.0,
                tether_slack_episodes: 0,
                tether_slack_severity: 0.0,
                bridle_slack_depth_max_m: 0.0,
                bridle_slack_time_s: 0.0,
                bridle_slack_episodes: 0,
                bridle_slack_severity: 0.0,
                retaut_jump_max_n: 0.0,
            }),
            performance: None,
            solver: None,
        };
        // As written before: a line that cannot be read back.
        let line = serde_json::to_string(&rec).unwrap();
        assert!(serde_json::from_str::<RunRecord>(&line).is_err(), "{line}");
        rec = readable(rec);
        assert_eq!(rec.status, Status::NumericalFailure);
        assert_eq!(rec.end_reason, Some(tcs_core::EndReason::NumericalFailure));
        assert!(rec.message.as_deref().unwrap().starts_with("non-finite result"));
        let line = serde_json::to_string(&rec).unwrap();
        assert_eq!(serde_json::from_str::<RunRecord>(&line).unwrap(), rec);
    }

    /// Asks to stop once `after` runs have finished.
    struct StopAfter {
        after: u64,
        seen: std::sync::atomic::AtomicU64,
    }

    impl Progress for StopAfter {
        fn finished(&self, _r: &RunRecord) {
            self.seen.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
        fn stop_requested(&self) -> bool {
            self.seen.load(std::sync::atomic::Ordering::SeqCst) >= self.after
        }
    }

    /// A stop request (the Python binding's Ctrl-C) ends the run with
    /// `Stopped` and a manifest that counts the journal; a resume finishes it
    /// to the bytes of an uninterrupted run. A request that comes after the
    /// last run changes nothing.
    #[test]
    fn a_stop_request_leaves_a_resumable_folder() {
        let file: crate::design::spec::CampaignFile = serde_json::from_str(
            r#"{"name": "stop", "seed": 2, "samples": 6, "thrust_n": [0.5, 2], "base": {"duration_s": 50},
                "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 2]}}}"#,
        )
        .unwrap();
        let c = Campaign::new(file).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let cfg = |dir: &str, resume| RunConfig { out: tmp.path().join(dir), threads: Some(1), resume, shard: None };
        run(&c, &cfg("full", false), &NoProgress).unwrap();
        let stop = StopAfter { after: 5, seen: Default::default() };
        match run(&c, &cfg("cut", false), &stop) {
            Err(RunnerError::Stopped { done: 5, in_scope: 12 }) => {}
            other => panic!("{other:?}"),
        }
        let m = Manifest::read(&tmp.path().join("cut")).unwrap().unwrap();
        assert_eq!((m.runs_done, m.complete), (5, false));
        assert_eq!(journal_lines(&tmp.path().join("cut").join(RUNS)).unwrap(), 5);
        let o = run(&c, &cfg("cut", true), &NoProgress).unwrap();
        assert_eq!((o.already_done, o.ran), (5, 7));
        let read = |d: &str| std::fs::read(tmp.path().join(d).join(RUNS)).unwrap();
        assert_eq!(read("cut"), read("full"));
        let late = StopAfter { after: 12, seen: Default::default() };
        run(&c, &cfg("late", false), &late).unwrap();
        assert_eq!(read("late"), read("full"));
    }
}
