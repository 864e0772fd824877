//! Merging shard folders into the outputs of a single-machine run.
//!
//! Every shard folder holds `manifest.json`, `campaign.json` and
//! `runs.jsonl`. Merge checks that all come from the same campaign (hash and
//! seed), that every run index is present exactly once, and reports missing
//! and duplicated indices by number. It then writes `runs.jsonl` (index
//! order), `manifest.json`, `campaign.json`, `risk_map.json` and
//! `summary.json`, byte-identical to a single-machine run of the campaign.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::design::spec::{Campaign, CampaignFile};
use crate::error::RunnerError;
use crate::run::runner::{self, short_hash, Manifest, CAMPAIGN_COPY, MANIFEST, RUNS};
use tcs_io::fsio::{self, FsError};

/// Why shards could not be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// Reading or writing `path` failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Different campaigns, a damaged folder, or no shards.
    #[error("{0}")]
    NotComparable(String),
    #[error(transparent)]
    File(#[from] FsError),
    /// Indices missing or present more than once.
    #[error("{message}")]
    Incomplete { message: String, missing: Vec<u64>, duplicated: Vec<u64> },
}

impl tcs_core::Classified for MergeError {
    fn kind(&self) -> tcs_core::ErrorKind {
        match self {
            MergeError::Io { .. } => tcs_core::ErrorKind::Io,
            MergeError::File(e) => e.kind(),
            MergeError::NotComparable(_) | MergeError::Incomplete { .. } => tcs_core::ErrorKind::BadInput,
        }
    }
}

impl From<RunnerError> for MergeError {
    fn from(e: RunnerError) -> Self {
        match e {
            RunnerError::Io { path, source } => MergeError::Io { path, source },
            RunnerError::Conflict(m) => MergeError::NotComparable(m),
            e @ (RunnerError::ThreadPool(_) | RunnerError::Record { .. } | RunnerError::Stopped { .. }) => {
                MergeError::NotComparable(e.to_string())
            }
            RunnerError::File(e) => MergeError::File(e),
        }
    }
}

/// Shard folder `d` (manifest `m`) belongs to campaign `c`, read from the
/// first shard's campaign.json; the first one disagreeing with itself is
/// named once, as damaged.
fn same_campaign(d: &Path, m: &Manifest, c: &Campaign, first: &Path) -> Result<(), MergeError> {
    if m.campaign_hash == c.hash && m.seed == c.file.seed {
        return Ok(());
    }
    let theirs = format!("campaign `{}` (hash {}, seed {})", m.campaign, short_hash(&m.campaign_hash), m.seed);
    let ours = format!("`{}` (hash {}, seed {})", c.file.name, short_hash(&c.hash), c.file.seed);
    Err(MergeError::NotComparable(if d == first {
        format!("{}: its {MANIFEST} names {theirs} but its {CAMPAIGN_COPY} is {ours}: a damaged folder", d.display())
    } else {
        format!("{} belongs to {theirs}, not {ours} of {}", d.display(), first.display())
    }))
}

/// `[1, 2, 3, 7, 9, 10]` → `"1-3, 7, 9-10"`.
pub fn ranges(v: &[u64]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if i == j { v[i].to_string() } else { format!("{}-{}", v[i], v[j]) });
        i = j + 1;
    }
    out.join(", ")
}

/// The shard folders named by `dirs`: a folder with `shard-*` subfolders
/// stands for those, any other folder for itself.
pub fn shard_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, MergeError> {
    let mut out = Vec::new();
    for d in dirs {
        let mut subs: Vec<PathBuf> = match fs::read_dir(d) {
            Ok(rd) => rd
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| {
                    p.is_dir() && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("shard-"))
                })
                .collect(),
            Err(e) => return Err(MergeError::Io { path: d.to_path_buf(), source: e }),
        };
        subs.sort();
        if subs.is_empty() {
            out.push(d.clone());
        } else {
            out.extend(subs);
        }
    }
    Ok(out)
}

/// What a merge found.
#[derive(Debug, Clone)]
pub struct Merged {
    pub shards: usize,
    pub runs: u64,
    pub campaign: String,
}

pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Merged, MergeError> {
    let shards = shard_dirs(dirs)?;
    if shards.is_empty() {
        return Err(MergeError::NotComparable("no shard folders given".into()));
    }
    let mut manifests = Vec::new();
    for d in &shards {
        let m = Manifest::read(d)?.ok_or_else(|| {
            MergeError::NotComparable(format!("{}: no {MANIFEST}: not a campaign output folder", d.display()))
        })?;
        manifests.push(m);
    }
    // Merging into one of its own shards would replace that shard's journal
    // and manifest with the whole campaign's: the shard could no longer be
    // merged again or resumed. (A whole campaign's folder merged into
    // itself is rewritten as it is.)
    if let Ok(o) = fs::canonicalize(out) {
        let own =
            shards.iter().zip(&manifests).find(|(d, m)| m.shard.is_some() && fs::canonicalize(d).is_ok_and(|d| d == o));
        if let Some((d, _)) = own {
            return Err(MergeError::NotComparable(format!(
                "--out {}: is the shard folder {} being merged: choose another --out",
                out.display(),
                d.display()
            )));
        }
    }
    let first = &shards[0];
    let copy = first.join(CAMPAIGN_COPY);
    let text = fsio::read_own(&copy, tcs_io::limits::MAX_INPUT_BYTES)?.ok_or_else(|| {
        MergeError::NotComparable(format!("{}: missing: not a tcs campaign output folder", copy.display()))
    })?;
    let text = String::from_utf8_lossy(&text);
    let file: CampaignFile = tcs_io::json::parse(&text, &copy.display().to_string())
        .map_err(|e| MergeError::NotComparable(format!("{}: not a campaign file: {e}", copy.display())))?;
    let c = Campaign::new(file).map_err(|e| MergeError::NotComparable(format!("{}: {e}", copy.display())))?;
    for (d, m) in shards.iter().zip(&manifests) {
        same_campaign(d, m, &c, first)?;
    }
    // Every index exactly once; keep the raw lines.
    let total = c.total_runs();
    let mut lines: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut seen = vec![0u32; total as usize];
    for d in &shards {
        let p = d.join(RUNS);
        runner::check_journal(&c, &p)?;
        // The runs of this shard's journal: a line repeated inside it is
        // one run (as every reader reads it); the same run in two shard
        // folders is a duplication.
        let mut own = std::collections::HashSet::new();
        let Some(mut journal) = fsio::JournalLines::open(&p)? else { continue };
        while let Some(line) = journal.next_line()? {
            let n = line.no;
            if !line.complete {
                break; // a torn last line: that run counts as missing
            }
            // The whole record must read back (the reports read it next).
            let idx = crate::run::record::RunRecord::from_line(line.bytes)
                .map_err(|e| MergeError::NotComparable(format!("{}:{n}: not a run record: {e}", p.display())))?;
            if idx.index >= total {
                return Err(MergeError::NotComparable(format!(
                    "{}:{n}: index {} outside 0..{total}",
                    p.display(),
                    idx.index
                )));
            }
            // (check_journal refused another content for one run.)
            if !own.insert(idx.index) {
                continue;
            }
            seen[idx.index as usize] += 1;
            lines.entry(idx.index).or_insert_with(|| line.bytes.to_vec());
        }
    }
    let missing: Vec<u64> = (0..total).filter(|i| seen[*i as usize] == 0).collect();
    let duplicated: Vec<u64> = (0..total).filter(|i| seen[*i as usize] > 1).collect();
    if !missing.is_empty() || !duplicated.is_empty() {
        let mut msg = format!("campaign `{}`: cannot merge {} shard folders:", c.file.name, shards.len());
        if !missing.is_empty() {
            msg += &format!(" {} missing run indices: {}", missing.len(), ranges(&missing));
        }
        if !duplicated.is_empty() {
            msg += &format!("; {} indices present more than once: {}", duplicated.len(), ranges(&duplicated));
        }
        msg += ". Rerun the shards that lack them with --resume (same --shard and --out), then merge again.";
        return Err(MergeError::Incomplete { message: msg, missing, duplicated });
    }
    let _lock = fsio::DirLock::acquire(out)?;
    fsio::check_targets(out, &runner::OUTPUT_NAMES)?;
    if Manifest::read(out)?.is_none() {
        runner::refuse_foreign_folder(out)?;
    }
    let journal = out.join(RUNS);
    // An older manifest saying `complete` must not survive a failing merge:
    // an incomplete one (0 runs done) replaces it first, so that a merge
    // that fails part way leaves a folder that is still the campaign's
    // (merged again, or resumed), and the complete one is written last.
    Manifest::new(&c, None, 0).write(out)?;
    fsio::write_with(&journal, |w| lines.values().try_for_each(|l| w.write_all(l)))?;
    runner::write_campaign_copy(&c, out)?;
    crate::pipeline::write_reports(&c, out)?;
    Manifest::new(&c, None, total).write(out)?;
    Ok(Merged { shards: shards.len(), runs: total, campaign: c.file.name.clone() })
}

#[cfg(test)]
mod tests {
    use super::ranges;

    #[test]
    fn ranges_compress() {
        assert_eq!(ranges(&[1, 2, 3, 7, 9, 10]), "1-3, 7, 9-10");
        assert_eq!(ranges(&[]), "");
        assert_eq!(ranges(&[5]), "5");
    }
}
