//! `tcs campaign merge` and `tcs campaign slurm`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use tcs_campaign::merge;

use crate::campaign_cmd::{default_out, load};
use crate::exit::{self, BadInput};

pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<i32> {
    let t0 = Instant::now();
    match merge::merge(dirs, out) {
        Ok(m) => {
            outln!(
                "merged {} shard folders of campaign {}: {} runs, every index once, in {:.2} s; wrote {}/risk_map.json, summary.json, runs.jsonl, runs.csv, manifest.json",
                m.shards,
                m.campaign,
                m.runs,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            Ok(exit::OK)
        }
        Err(e) => Err(e.into()),
    }
}

pub struct SlurmArgs {
    pub file: PathBuf,
    pub shards: u64,
    pub out: Option<PathBuf>,
    pub partition: Option<String>,
    pub time: Option<String>,
    pub cpus_per_task: u32,
    pub submit: bool,
    pub wait: bool,
}

/// One word for the shell: `'...'`, each `'` written `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// A value pasted into an `#SBATCH` line (which sbatch reads itself, not
/// the shell): letters, digits and `._:-` only, else exit 2 naming the option.
fn sbatch_value(option: &str, v: &str) -> anyhow::Result<()> {
    if v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || "._:-,".contains(c)) {
        return Err(BadInput(format!(
            "--{option}: `{}` may only hold letters, digits and . _ : - ,",
            v.escape_debug()
        ))
        .into());
    }
    Ok(())
}

/// The sbatch script: one array task per shard, many runs per task; each
/// task resumes its own shard folder, so resubmitting a failed task is safe.
pub fn script(tcs: &Path, campaign: &Path, out: &Path, name: &str, a: &SlurmArgs) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=tcs-{name}\n");
    s += &format!("#SBATCH --array=0-{}\n", a.shards - 1);
    s += &format!("#SBATCH --cpus-per-task={}\n", a.cpus_per_task);
    if let Some(p) = &a.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &a.time {
        s += &format!("#SBATCH --time={t}\n");
    }
    // sbatch reads its #SBATCH lines itself: split on white space, with
    // double quotes for a value holding spaces (slurm() refuses `"` and line
    // breaks in the folder's path).
    let log = format!("{}/slurm-%A_%a.log", out.display());
    if log.chars().all(|c| c.is_ascii_alphanumeric() || "._/%-".contains(c)) {
        s += &format!("#SBATCH --output={log}\n");
    } else {
        s += &format!("#SBATCH --output=\"{log}\"\n");
    }
    s += "# Written by `tcs campaign slurm`. The shard comes from SLURM_ARRAY_TASK_ID/COUNT.\n";
    s += "set -euo pipefail\n";
    s += &format!(
        "exec {} campaign run {} --out {} --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" --resume --quiet\n",
        shell_quote(&tcs.display().to_string()),
        shell_quote(&campaign.display().to_string()),
        shell_quote(&out.display().to_string())
    );
    s
}

pub fn slurm(a: SlurmArgs) -> anyhow::Result<i32> {
    let c = load(&a.file)?;
    if a.shards == 0 || a.shards > c.total_runs().max(1) {
        return Err(BadInput(format!("--shards: must be in 1..={} (the campaign's runs)", c.total_runs())).into());
    }
    if let Some(p) = &a.partition {
        sbatch_value("partition", p)?;
    }
    if let Some(t) = &a.time {
        sbatch_value("time", t)?;
    }
    for (what, p) in [("--out", a.out.as_deref()), ("campaign file", Some(a.file.as_path()))] {
        if p.is_some_and(|p| p.to_string_lossy().contains(['\n', '\r', '"'])) {
            return Err(
                BadInput(format!("{what}: a path with a line break or `\"` cannot go into an sbatch script")).into()
            );
        }
    }
    if a.wait && !a.submit {
        return Err(BadInput("--wait needs --submit".into()).into());
    }
    let out = a.out.clone().unwrap_or_else(|| default_out(&c));
    tcs_io::fsio::check_target_dir(&out).map_err(anyhow::Error::from)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let campaign = a.file.canonicalize()?;
    let tcs = std::env::current_exe()?;
    let path = out.join(format!("{}.sbatch", c.file.name));
    crate::input::refuse_foreign_start(&path, b"#!/bin/bash\n#SBATCH --job-name=tcs-", "a batch script tcs wrote")?;
    tcs_io::fsio::write_file(&path, script(&tcs, &campaign, &out, &c.file.name, &a).as_bytes())
        .map_err(anyhow::Error::from)?;
    outln!(
        "wrote {} ({} array tasks, {} runs each on average, shards in {}/shard-K-of-{})",
        path.display(),
        a.shards,
        c.total_runs().div_ceil(a.shards),
        out.display(),
        a.shards
    );
    if !a.submit {
        outln!("submit with: sbatch {}", shell_quote(&path.display().to_string()));
        return Ok(exit::OK);
    }
    let o = Command::new("sbatch").arg("--parsable").arg(&path).output().context("running sbatch")?;
    if !o.status.success() {
        bail!("sbatch failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let job = String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap_or("").to_string();
    outln!("submitted job array {job}");
    if !a.wait {
        outln!("merge when done: tcs campaign merge {} --out {}", out.display(), out.display());
        return Ok(exit::OK);
    }
    let t0 = Instant::now();
    loop {
        let q = Command::new("squeue").args(["-h", "-j", &job, "-o", "%i"]).output().context("running squeue")?;
        if q.status.success() && String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    outln!("job array {job} finished after {:.1} s", t0.elapsed().as_secs_f64());
    merge(std::slice::from_ref(&out), &out)
}
