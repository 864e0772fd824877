//! `tcs envelope` and `tcs regress`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use tcs_campaign::envelope::{self, Envelope, EnvelopeFile};
use tcs_campaign::regress::{self, Options};
use tcs_campaign::report::{RiskMap, Summary};
use tcs_campaign::runner::write_atomic;

use crate::campaign_cmd::runner_error;
use crate::exit::{self, BadInput};

pub fn envelope(file: &Path, out: Option<&Path>, threads: Option<usize>, quiet: bool) -> anyhow::Result<i32> {
    let f: EnvelopeFile = crate::input::read_json(file)?;
    let env = Envelope::new(f).map_err(|e| BadInput(format!("{}: {e}", file.display())))?;
    let out: PathBuf = out.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("reports").join(&env.file.name));
    if threads == Some(0) {
        return Err(BadInput("--threads: must be at least 1".into()).into());
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build()?;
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
                eprint!("\r{n} simulations, {:.1}/s, {el:.0} s", n as f64 / el.max(1e-9));
            } else {
                eprintln!("{n} simulations, {:.1}/s, {el:.0} s", n as f64 / el.max(1e-9));
            }
        }
    };
    let report = pool.install(|| envelope::run(&env, &on_probe));
    if show {
        eprint!("\r\x1b[K");
    }
    let wall = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("envelope.json"), (serde_json::to_string_pretty(&report)? + "\n").as_bytes())
        .map_err(runner_error)?;
    let md = envelope::markdown(&report);
    write_atomic(&out.join("envelope.md"), md.as_bytes()).map_err(runner_error)?;
    if !quiet {
        // A summary: the critical deviations and any non-monotone boundary
        // (the whole of it is in envelope.md).
        for t in envelope::tables(&report).iter().filter(|t| t.title != "Each risk on its own") {
            if t.title == "Critical deviations" || t.title == "Non-monotone boundaries" {
                println!("{}:", t.title);
                for r in &t.rows {
                    println!("  {}", r.join(" | "));
                }
            }
        }
        println!("{} simulations in {wall:.1} s; wrote {}/envelope.json and envelope.md", report.runs, out.display());
    }
    Ok(exit::OK)
}

fn read<T: serde::de::DeserializeOwned>(dir: &Path, name: &str) -> anyhow::Result<T> {
    crate::input::read_json(&dir.join(name))
}

pub fn regress(baseline: &Path, current: &Path, o: &Options, json: Option<&Path>) -> anyhow::Result<i32> {
    let ma: RiskMap = read(baseline, "risk_map.json")?;
    let sa: Summary = read(baseline, "summary.json")?;
    let mb: RiskMap = read(current, "risk_map.json")?;
    let sb: Summary = read(current, "summary.json")?;
    let c = regress::compare((&ma, &sa), (&mb, &sb), o)
        .map_err(|e| BadInput(format!("{} vs {}: not comparable: {e}", baseline.display(), current.display())))?;
    print!("{}", regress::table(&c, o));
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(&c)? + "\n")
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(if c.changed() { exit::CHANGED } else { exit::OK })
}
