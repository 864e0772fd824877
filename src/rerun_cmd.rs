//! `tcs campaign rerun DIR --index N` and `tcs campaign export DIR`.
//!
//! Rerun rebuilds run N of a campaign folder from its `campaign.json` (the
//! runner's copy) with the campaign's own sampler, reruns it with a time
//! series, writes what `tcs simulate --out` writes (plus the full scenario,
//! ready to edit and feed to `tcs simulate`) and checks that the margins,
//! performance values, risk times, end reason, status and solver work
//! equal the journal's line for N, value for value as serialised.

use std::path::{Path, PathBuf};

use serde_json::Value;
use tcs_campaign::design::sampling::Sampler;
use tcs_campaign::outputs::table;
use tcs_campaign::run::record::{execute_observed, RunRecord};
use tcs_campaign::run::runner::{self, readable, RUNS};
use tcs_campaign::Campaign;
use tcs_io::fsio;

use crate::exit::{self, BadInput};
use crate::simulate_cmd;

/// The journal's record of run `index`, if the journal holds it (the first
/// line with that index, as every reader takes). A damaged line other than
/// a torn last one is an error naming the line.
fn journal_record(journal: &Path, index: u64) -> anyhow::Result<Option<(u64, RunRecord)>> {
    let mut lines = fsio::JournalLines::open(journal)
        .map_err(anyhow::Error::from)?
        .ok_or_else(|| BadInput(format!("{}: missing: not a campaign output folder", journal.display())))?;
    #[derive(serde::Deserialize)]
    struct Idx {
        index: u64,
    }
    while let Some(line) = lines.next_line().map_err(anyhow::Error::from)? {
        let no = line.no;
        if !line.complete {
            return Ok(None); // a torn last line
        }
        if line.is_blank() {
            continue;
        }
        let idx: Idx = serde_json::from_slice(line.bytes)
            .map_err(|e| BadInput(format!("{}:{no}: not a run record: {e}", journal.display())))?;
        if idx.index == index {
            let rec = RunRecord::from_line(line.bytes)
                .map_err(|e| BadInput(format!("{}:{no}: not a run record: {e}", journal.display())))?;
            return Ok(Some((no, rec)));
        }
    }
    Ok(None)
}

/// Creates `dir/runs/run-N` (the default output), refusing a link at
/// either level: nothing is written outside the campaign folder.
fn default_out(dir: &Path, index: u64) -> anyhow::Result<PathBuf> {
    let runs = dir.join("runs");
    let out = runs.join(format!("run-{index}"));
    for p in [&runs, &out] {
        match std::fs::symlink_metadata(p) {
            Ok(m) if m.file_type().is_symlink() => {
                return Err(BadInput(format!(
                    "{}: is a symbolic link; tcs never writes through a link: remove it",
                    p.display()
                ))
                .into())
            }
            Ok(m) if !m.is_dir() => return Err(BadInput(format!("{}: not a folder", p.display())).into()),
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                std::fs::create_dir(p).map_err(|e| exit::Io(format!("creating {}: {e}", p.display())))?
            }
            Err(e) => return Err(exit::Io(format!("{}: {e}", p.display())).into()),
        }
    }
    Ok(out)
}

/// The compared fields of a record as (name, serialised value): the 16
/// margins, the 7 risk times, the 8 performance values (each risk's and
/// any counted one's), end reason, first risk, status, message and the
/// solver's work.
fn compared(r: &RunRecord) -> anyhow::Result<Vec<(String, Value)>> {
    let v = serde_json::to_value(r)?;
    let mut out = Vec::new();
    for m in tcs_campaign::run::record::Margin::NAMES {
        out.push((format!("margins.{m}"), v["margins"].get(m).cloned().unwrap_or(Value::Null)));
    }
    for risk in tcs_core::Risk::ALL {
        let n = risk.name();
        out.push((format!("risks.{n}"), v["risks"].get(n).cloned().unwrap_or(Value::Null)));
    }
    for n in tcs_core::Risk::ALL.iter().map(|r| r.name()).chain(["any"]) {
        out.push((format!("performance.{n}"), v["performance"].get(n).cloned().unwrap_or(Value::Null)));
    }
    for k in ["end_reason", "first_risk", "status", "message"] {
        out.push((k.to_string(), v.get(k).cloned().unwrap_or(Value::Null)));
    }
    for k in ["steps", "rhs_evaluations"] {
        out.push((format!("solver.{k}"), v["solver"].get(k).cloned().unwrap_or(Value::Null)));
    }
    Ok(out)
}

pub struct RerunArgs {
    pub dir: PathBuf,
    pub index: u64,
    pub out: Option<PathBuf>,
    pub sample_every: f64,
    pub plot: bool,
}

#[expect(clippy::too_many_lines, reason = "rerun, compare field by field with the journal, write and report")]
pub fn rerun(a: RerunArgs) -> anyhow::Result<i32> {
    let c: Campaign = table::folder_campaign(&a.dir).map_err(anyhow::Error::from)?;
    let total = c.total_runs();
    if a.index >= total {
        return Err(BadInput(format!(
            "--index {}: campaign `{}` of {} has runs 0..{} ({} in all)",
            a.index,
            c.file.name,
            a.dir.display(),
            total.saturating_sub(1),
            total
        ))
        .into());
    }
    let journal = a.dir.join(RUNS);
    // Every check resume and merge make, on the whole journal.
    runner::check_journal(&c, &journal).map_err(anyhow::Error::from)?;
    let found = journal_record(&journal, a.index)?;
    let sampler = Sampler::new(&c);
    if let Some((no, rec)) = &found {
        // The line must be this campaign's run at this index.
        if let Some(f) = tcs_campaign::run::runner::draw_mismatch(&c, &sampler, rec) {
            return Err(BadInput(format!(
                "{}:{no}: field `{f}` of run {} is not what campaign `{}` ({}) draws: the journal belongs to another campaign",
                journal.display(),
                a.index,
                c.file.name,
                runner::short_hash(&c.hash)
            ))
            .into());
        }
    }
    let scenario_preview = sampler.scenario(&sampler.run(a.index));
    let duration = scenario_preview.as_ref().map(|s| s.t_end_s()).unwrap_or(0.0);
    simulate_cmd::check_sample_every(a.sample_every, duration)?;
    let out = match &a.out {
        Some(o) => o.clone(),
        None => default_out(&a.dir, a.index)?,
    };
    simulate_cmd::prepare_out(&out)?;
    // A scenario.json there that is not this run's was edited (or is
    // another run's): it is the user's now, not replaced.
    if let Ok(s) = &scenario_preview {
        let p = out.join("scenario.json");
        let want = serde_json::to_string_pretty(s)? + "\n";
        if let Some(have) = fsio::read_own(&p, tcs_io::limits::MAX_OUTPUT_READ_BYTES).map_err(anyhow::Error::from)? {
            if have != want.as_bytes() {
                return Err(BadInput(format!(
                    "{}: is not run {}'s scenario (edited, or another run's): tcs does not replace it; move it or use another --out",
                    p.display(),
                    a.index
                ))
                .into());
            }
        }
    }
    let stop = c.file.stop_at_first_risk;
    let executed = simulate_cmd::stream_timeseries(&out.join("timeseries.csv"), |ts| {
        let e = execute_observed(&sampler, a.index, stop, Some(a.sample_every), ts);
        let keep = e.scenario.is_some();
        (e, keep)
    })?;
    let record = readable(executed.record);
    if let Some(s) = &executed.scenario {
        simulate_cmd::write_scenario_and_metrics(&out, s, executed.metrics.as_ref())?;
    }
    let mut wrote: Vec<&str> = Vec::new();
    if executed.metrics.is_some() {
        wrote.push("metrics.json");
    }
    if executed.scenario.is_some() {
        wrote.extend(["timeseries.csv", "scenario.json"]);
    }
    outln!(
        "campaign {} run {}{}: thrust {} N, sample {}, {}",
        c.file.name,
        a.index,
        record.variant.as_ref().map(|v| format!(" (variant {v})")).unwrap_or_default(),
        record.thrust_n,
        record.sample,
        record.values.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", ")
    );
    outln!(
        "  status {}, end reason {}, first risk {}",
        serde_json::to_value(record.status)?.as_str().unwrap_or("?"),
        record.end_reason.map_or("none", |e| e.name()),
        record.first_risk.as_deref().unwrap_or("none")
    );
    if let Some(m) = &record.message {
        outln!("  message: {m}");
    }
    if wrote.is_empty() {
        outln!("  wrote nothing (the sample is invalid: no scenario)");
    } else {
        outln!("  wrote {}/{}", out.display(), wrote.join(", "));
    }
    if stop {
        outln!(
            "  note: the campaign stops each run at its first counted risk (stop_at_first_risk); `tcs simulate` of scenario.json runs to the end"
        );
    }
    let code = match &found {
        None => {
            outln!(
                "run {} is not in {} (a partial campaign, or another shard's run): nothing to compare",
                a.index,
                journal.display()
            );
            exit::OK
        }
        Some((no, journal_rec)) => {
            let (want, got) = (compared(journal_rec)?, compared(&record)?);
            let diffs: Vec<String> = want
                .iter()
                .zip(&got)
                .filter(|(w, g)| w.1 != g.1)
                .map(|(w, g)| format!("{} (runs.jsonl {}, rerun {})", w.0, w.1, g.1))
                .collect();
            if diffs.is_empty() {
                let margins = if record.margins.is_some() {
                    format!("16 margins, {} performance values", tcs_core::Risk::COUNT + 1)
                } else {
                    "no margins (a failed run)".to_string()
                };
                outln!(
                    "run {} reproduced: {margins}, {} risk times, end reason, status and solver work equal {}:{no}",
                    a.index,
                    tcs_core::Risk::COUNT,
                    journal.display()
                );
                exit::OK
            } else {
                errln!(
                    "error: run {} differs from {}:{no} in {} fields: {}; exit {}",
                    a.index,
                    journal.display(),
                    diffs.len(),
                    diffs.join("; "),
                    exit::CHANGED
                );
                exit::CHANGED
            }
        }
    };
    if a.plot && !wrote.is_empty() && executed.metrics.is_some() {
        let plot = crate::report_cmd::run(&out)?;
        return Ok(if code != exit::OK { code } else { plot });
    }
    Ok(code)
}

/// Output formats of `campaign export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Csv,
    Parquet,
}

/// An existing `--out` file is replaced only when it is a table tcs
/// exported (a CSV beginning with its `index,` column, or a file that
/// begins and ends with Parquet's `PAR1`): any other file is the user's,
/// and refused.
fn refuse_foreign_table(out: &Path, format: Format) -> anyhow::Result<()> {
    let what = "a table tcs exported";
    match format {
        Format::Csv => crate::input::refuse_foreign_start(out, b"index,", what),
        Format::Parquet => {
            crate::input::refuse_foreign_start(out, b"PAR1", what)?;
            // Parquet also ends with its magic.
            use std::io::{Read, Seek, SeekFrom};
            let Some(mut f) = tcs_io::fsio::open_own(out).map_err(anyhow::Error::from)? else { return Ok(()) };
            let mut last = [0u8; 4];
            if f.seek(SeekFrom::End(-4)).and_then(|_| f.read_exact(&mut last)).is_ok() && &last == b"PAR1" {
                return Ok(());
            }
            Err(crate::input::foreign(out, what))
        }
    }
}

pub fn export(dir: &Path, format: Format, out: Option<&Path>) -> anyhow::Result<i32> {
    let c: Campaign = table::folder_campaign(dir).map_err(anyhow::Error::from)?;
    let journal = dir.join(RUNS);
    let default = match format {
        Format::Csv => table::RUNS_CSV,
        Format::Parquet => tcs_campaign::outputs::parquet_out::RUNS_PARQUET,
    };
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| dir.join(default));
    crate::input::refuse_own_file(&out, dir, default)?;
    refuse_foreign_table(&out, format)?;
    let t0 = std::time::Instant::now();
    let rows = match format {
        Format::Csv => table::write_csv(&c, &journal, &out),
        Format::Parquet => tcs_campaign::outputs::parquet_out::write_parquet(&c, &journal, &out),
    }
    .map_err(anyhow::Error::from)?;
    outln!(
        "exported {rows} runs of campaign {} to {} ({} columns) in {:.2} s",
        c.file.name,
        out.display(),
        table::columns(&c).len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(exit::OK)
}
