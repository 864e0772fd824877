//! `tcs envelope` and `tcs regress`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tcs_campaign::outputs::regress::{self, Options};
use tcs_campaign::outputs::report::{RiskMap, Summary};
use tcs_campaign::studies::envelope::{self, Envelope, EnvelopeFile, EnvelopeReport};
use tcs_io::fsio;

use crate::exit::{self, BadInput};

#[expect(clippy::too_many_lines, reason = "load, lock, run with progress, write and summarise an envelope")]
pub fn envelope(
    file: &Path,
    out: Option<&Path>,
    threads: Option<usize>,
    quiet: bool,
    allow_failures: bool,
) -> anyhow::Result<i32> {
    let f: EnvelopeFile = crate::input::read_kind(file, crate::input::FileKind::Envelope)?;
    let env = Envelope::new(f).map_err(|e| BadInput(format!("{}: {e}", file.display())))?;
    let out: PathBuf = out.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("reports").join(&env.file.name));
    crate::input::check_threads(threads)?;
    let _lock = fsio::DirLock::acquire(&out).map_err(anyhow::Error::from)?;
    fsio::check_targets(&out, &["envelope.json", "envelope.md", envelope::PROBES]).map_err(anyhow::Error::from)?;
    // An envelope is written only into a new or empty folder or one of its
    // own (its envelope.json or probe journal): nothing of the user's is
    // replaced.
    if !out.join("envelope.json").exists() && !out.join(envelope::PROBES).exists() {
        let foreign = fsio::foreign_entries(&out, |_, _| false)?;
        if let Some(first) = foreign.first() {
            return Err(BadInput(format!(
                "--out {}: not empty and not a tcs envelope folder (no envelope.json or {}; it holds `{first}`): tcs writes an envelope only into a new or empty folder or one of its own; use another --out",
                out.display(),
                envelope::PROBES
            ))
            .into());
        }
    }
    // The folder may hold this file's envelope (it is made again), not
    // another one's: that would be lost.
    let existing = out.join("envelope.json");
    if existing.exists() {
        #[derive(serde::Deserialize, serde::Serialize)]
        struct Owner {
            hash: String,
        }
        let owner: Owner = crate::input::read_json(&existing).map_err(|e| {
            BadInput(format!(
                "--out {}: holds an envelope.json that is not a tcs envelope ({e}); choose another --out",
                out.display()
            ))
        })?;
        if owner.hash != env.hash {
            return Err(BadInput(format!(
                "--out {}: holds the envelope of another file (hash {}, this file {}); choose another --out or remove it",
                out.display(),
                tcs_campaign::run::runner::short_hash(&owner.hash),
                tcs_campaign::run::runner::short_hash(&env.hash)
            ))
            .into());
        }
    }
    let pool = worker_pool(threads)?;
    let t0 = Instant::now();
    let done = std::sync::atomic::AtomicU64::new(0);
    let last = std::sync::Mutex::new(Instant::now());
    let show = !quiet && std::io::stderr().is_terminal();
    let on_probe = || {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if quiet {
            return;
        }
        let mut l = last.lock().unwrap_or_else(|e| e.into_inner());
        // A live counter on a terminal, a line every 10 s in a log.
        let every = if show { 0.2 } else { 10.0 };
        if l.elapsed().as_secs_f64() >= every {
            *l = Instant::now();
            let el = t0.elapsed().as_secs_f64();
            if show {
                err!("\r{n} simulations, {:.1}/s, {el:.0} s", n as f64 / el.max(1e-9));
            } else {
                errln!("{n} simulations, {:.1}/s, {el:.0} s", n as f64 / el.max(1e-9));
            }
        }
    };
    let journal = envelope::ProbeJournal::open(&out.join(envelope::PROBES), &env).map_err(anyhow::Error::from)?;
    let report = pool.install(|| envelope::run(&env, &on_probe, Some(&journal)));
    if show {
        err!("\r\x1b[K");
    }
    let wall = t0.elapsed().as_secs_f64();
    fsio::write_file(&out.join("envelope.json"), (serde_json::to_string_pretty(&report)? + "\n").as_bytes())
        .map_err(anyhow::Error::from)?;
    let md = envelope::markdown(&report);
    crate::input::refuse_foreign_start(&out.join("envelope.md"), b"# Safe envelope: ", "an envelope.md tcs wrote")?;
    fsio::write_file(&out.join("envelope.md"), md.as_bytes()).map_err(anyhow::Error::from)?;
    if !quiet {
        // A summary: the critical deviations and any non-monotone boundary
        // (the whole of it is in envelope.md).
        for t in envelope::tables(&report).iter().filter(|t| t.title != "Each risk on its own") {
            if t.title == "Critical deviations" {
                outln!("{}:", t.title);
                // One line per deviation when it fits, else one per thrust level.
                for r in &t.rows {
                    let cells: Vec<String> =
                        t.header.iter().skip(1).zip(r.iter().skip(1)).map(|(h, c)| format!("{h}: {c}")).collect();
                    let one = format!("  {}: {}", r[0], cells.join("; "));
                    if crate::term::width(&one) <= crate::term::WIDTH {
                        outln!("{one}");
                    } else {
                        out!("{}", crate::term::wrap(&format!("{}:", r[0]), "  ", "    "));
                        for c in &cells {
                            out!("{}", crate::term::wrap(c, "    ", "      "));
                        }
                    }
                }
            } else if t.title == "Non-monotone boundaries" {
                outln!("{}:", t.title);
                for r in &t.rows {
                    // deviation, F (N), risk, switches
                    let head = format!("{}, F = {} N, {}:", r[0], r[1], r[2]);
                    out!("{}", crate::term::wrap(&head, "  ", "    "));
                    out!("{}", crate::term::wrap(&r[3..].join(" "), "    ", "    "));
                }
            }
        }
        outln!("{} simulations in {wall:.1} s; wrote {}/envelope.json and envelope.md", report.runs, out.display());
        let replayed = journal.replayed.load(std::sync::atomic::Ordering::Relaxed);
        if replayed > 0 {
            outln!("({replayed} of them replayed from {}/{})", out.display(), envelope::PROBES);
        }
    }
    if let Some(e) = journal.error.lock().unwrap_or_else(|e| e.into_inner()).take() {
        errln!("warning: {}/{e}: the envelope is complete, but its journal is not", out.display());
    }
    let failed = failed_probes(&report);
    if failed.is_empty() {
        return Ok(exit::OK);
    }
    let first: Vec<&str> = failed.iter().take(crate::campaign_cmd::FIRST_FAILED).map(String::as_str).collect();
    errln!(
        "{}: {} scan points or rays failed (numerically, or a value the model refuses; counted as unsafe): {}{}{}",
        if allow_failures { "warning" } else { "error" },
        failed.len(),
        first.join("; "),
        if failed.len() > first.len() { "; ..." } else { "" },
        if allow_failures { "" } else { "; exit 5 (pass --allow-failures to accept)" }
    );
    Ok(if allow_failures { exit::OK } else { exit::FAILED_RUNS })
}

/// The probes of every axis (scan and bisections) and the rays of an
/// envelope whose run failed numerically. (Runs of the probabilistic
/// envelope that fail count as unsafe in its `failures`, not here.)
pub fn failed_probes(r: &EnvelopeReport) -> Vec<String> {
    let mut out = Vec::new();
    for a in &r.axes {
        for p in a.probes.iter().filter(|p| p.failure.is_some()) {
            out.push(format!("axis `{}` at F = {} N, magnitude {}", a.name, a.thrust_n, p.magnitude));
        }
    }
    for p in &r.planes {
        for ray in p.rays.iter().filter(|ray| ray.risk.as_deref() == Some("numerical_failure")) {
            out.push(format!("plane `{}` at F = {} N, ray {}°", p.name, p.thrust_n, ray.angle_deg));
        }
    }
    out
}

fn read<T: serde::de::DeserializeOwned + serde::Serialize>(dir: &Path, name: &str) -> anyhow::Result<T> {
    let p = dir.join(name);
    if fsio::check_target(&p).is_err() || !p.is_file() {
        return Err(BadInput(format!(
            "{}: missing or not a regular file: not a tcs campaign output folder",
            p.display()
        ))
        .into());
    }
    crate::input::read_json(&p)
}

/// The tcs file of one of `dirs` that `p` would overwrite, if any.
fn input_file(p: &Path, dirs: &[&Path]) -> Option<PathBuf> {
    let canon = |q: &Path| -> Option<PathBuf> {
        let parent = q.parent().filter(|x| !x.as_os_str().is_empty()).unwrap_or(Path::new("."));
        Some(std::fs::canonicalize(parent).ok()?.join(q.file_name()?))
    };
    let target = canon(p)?;
    const FILES: [&str; 5] = ["risk_map.json", "summary.json", "manifest.json", "runs.jsonl", "campaign.json"];
    dirs.iter().flat_map(|d| FILES.iter().map(move |f| d.join(f))).find(|f| canon(f).as_ref() == Some(&target))
}

/// The runs of a folder's runs.jsonl, if it has one.
fn runs_of(dir: &Path) -> anyhow::Result<Option<Vec<tcs_campaign::RunRecord>>> {
    let p = dir.join(tcs_campaign::run::runner::RUNS);
    if fsio::check_target(&p).is_err() || !p.is_file() {
        return Ok(None);
    }
    // With the folder's campaign, every check resume and merge make.
    if dir.join(tcs_campaign::run::runner::CAMPAIGN_COPY).is_file() {
        let c = tcs_campaign::outputs::table::folder_campaign(dir).map_err(anyhow::Error::from)?;
        tcs_campaign::run::runner::check_journal(&c, &p).map_err(anyhow::Error::from)?;
    }
    let records =
        tcs_campaign::outputs::report::read_records(&p).map_err(|e| BadInput(format!("{}: {e}", p.display())))?;
    Ok(Some(records))
}

/// The first field in which two campaign files differ, their tolerances
/// (the base scenario's `tolerance` and any variant's `tolerance…`
/// override) left out; `None` when they differ in tolerance only.
fn non_tolerance_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    fn strip(v: &serde_json::Value) -> serde_json::Value {
        let mut v = v.clone();
        if let Some(base) = v.get_mut("base").and_then(|b| b.as_object_mut()) {
            base.remove("tolerance");
        }
        if let Some(vs) = v.get_mut("variants").and_then(|x| x.as_array_mut()) {
            for var in vs {
                if let Some(o) = var.get_mut("overrides").and_then(|o| o.as_object_mut()) {
                    o.retain(|k, _| k != "tolerance" && !k.starts_with("tolerance."));
                }
            }
        }
        // Free text is not part of what is compared.
        if let Some(o) = v.as_object_mut() {
            o.remove("description");
        }
        v
    }
    fn first(path: &str, a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
        use serde_json::Value::{Array, Object};
        match (a, b) {
            (Object(x), Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(w)) => first(&p, u, w),
                        _ => Some(p),
                    }
                })
            }
            (Array(x), Array(y)) if x.len() == y.len() => {
                x.iter().zip(y).enumerate().find_map(|(i, (u, w))| first(&format!("{path}[{i}]"), u, w))
            }
            _ => (a != b).then(|| path.to_string()),
        }
    }
    first("", &strip(a), &strip(b))
}

pub fn regress(
    baseline: &Path,
    current: &Path,
    mut o: Options,
    across_tolerances: bool,
    json: Option<&Path>,
) -> anyhow::Result<i32> {
    let ma: RiskMap = read(baseline, "risk_map.json")?;
    let sa: Summary = read(baseline, "summary.json")?;
    let mb: RiskMap = read(current, "risk_map.json")?;
    let sb: Summary = read(current, "summary.json")?;
    let not_comparable =
        |e: String| BadInput(format!("{} vs {}: not comparable: {e}", baseline.display(), current.display()));
    if across_tolerances {
        let fa: serde_json::Value = read(baseline, "campaign.json")?;
        let fb: serde_json::Value = read(current, "campaign.json")?;
        if let Some(field) = non_tolerance_difference(&fa, &fb) {
            return Err(not_comparable(format!(
                "--across-tolerances: the campaigns differ in `{field}`, not only in their tolerance"
            ))
            .into());
        }
        o.across_tolerances = true;
    }
    let chaos = baseline.join(regress::CHAOS_FILE);
    if fsio::check_target(&chaos).is_ok() && chaos.is_file() {
        o.chaos = Some(crate::input::read_json(&chaos)?);
    }
    let (ra, rb) = (runs_of(baseline)?, runs_of(current)?);
    let runs = ra.as_deref().zip(rb.as_deref()).map(|(a, b)| regress::Runs { baseline: a, current: b });
    let c = regress::compare_runs((&ma, &sa), (&mb, &sb), runs, &o).map_err(|e| not_comparable(e.to_string()))?;
    let o = &o;
    // The JSON file first: a closed stdout must not lose it. Never over a
    // file of the folders being compared.
    if let Some(p) = json {
        if let Some(clash) = input_file(p, &[baseline, current]) {
            return Err(BadInput(format!(
                "--json {}: that is {}, an input of this comparison; write the report elsewhere",
                p.display(),
                clash.display()
            ))
            .into());
        }
        crate::input::refuse_foreign_json::<regress::Comparison>(p, "a regress report tcs wrote")?;
        fsio::write_file(p, (serde_json::to_string_pretty(&c)? + "\n").as_bytes()).map_err(anyhow::Error::from)?;
    }
    out!("{}", regress::table(&c, o));
    Ok(if c.changed() { exit::CHANGED } else { exit::OK })
}

/// `tcs regress --calibrate DIR`: the chaos calibration of a finished
/// campaign folder, written to DIR/chaos.json.
pub fn calibrate(dir: &Path, members: usize, threads: Option<usize>, quiet: bool) -> anyhow::Result<i32> {
    let file: tcs_campaign::CampaignFile = read(dir, "campaign.json")?;
    let c = tcs_campaign::Campaign::new(file)
        .map_err(|e| BadInput(format!("{}: {e}", dir.join("campaign.json").display())))?;
    let summary: Summary = read(dir, "summary.json")?;
    if summary.campaign.hash != c.hash {
        return Err(BadInput(format!(
            "{}: summary.json belongs to another campaign than campaign.json",
            dir.display()
        ))
        .into());
    }
    // The folder becomes a baseline: its journal, when there is one, must
    // pass what every reader checks; its chaos.json must be tcs's own.
    tcs_campaign::run::runner::check_journal(&c, &dir.join(tcs_campaign::run::runner::RUNS))
        .map_err(anyhow::Error::from)?;
    crate::input::refuse_foreign_json::<regress::Chaos>(&dir.join(regress::CHAOS_FILE), "a chaos.json tcs wrote")?;
    let total = c.total_runs() * members as u64;
    if !quiet {
        errln!(
            "calibrating {}: {} perturbed replicas of {} runs (initial states × (1 ± 1e-9)), {total} runs",
            dir.display(),
            members,
            c.total_runs()
        );
    }
    let done = std::sync::atomic::AtomicU64::new(0);
    let pool = worker_pool(threads)?;
    let chaos = pool.install(|| {
        tcs_campaign::studies::accuracy::chaos_calibration(&c, &summary, members, &|| {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if !quiet && (k % 100 == 0 || k == total) {
                err!("\r{k}/{total} runs ");
            }
        })
    });
    if !quiet {
        errln!();
    }
    let p = dir.join(regress::CHAOS_FILE);
    fsio::write_file(&p, (serde_json::to_string_pretty(&chaos)? + "\n").as_bytes()).map_err(anyhow::Error::from)?;
    outln!("wrote {}", p.display());
    Ok(exit::OK)
}

/// The worker pool of an envelope or a calibration (threads as
/// `tcs_io::limits::pool_threads` allows); a refusal of the system is an
/// I/O-class error (exit 4).
fn worker_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, tcs_campaign::RunnerError> {
    let n = tcs_io::limits::pool_threads(threads, u64::MAX);
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| tcs_campaign::RunnerError::ThreadPool(format!("could not start {n} worker threads: {e}")))
}
