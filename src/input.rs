//! Reading input files: errors name the file, the field path and the line.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;
use tcs_campaign::fsio::{self, FsError};
use tcs_campaign::limits::MAX_INPUT_BYTES;

use crate::exit::{BadInput, Io};

/// A file error as exit 2 (a link, a device, too large) or exit 4 (I/O).
pub fn fs_error(e: FsError) -> anyhow::Error {
    if e.is_bad_input() {
        BadInput(e.to_string()).into()
    } else {
        Io(e.to_string()).into()
    }
}

/// Reads an input file: a regular file of at most [`MAX_INPUT_BYTES`],
/// valid UTF-8. A missing or unreadable file is bad input (exit 2).
pub fn read_text(path: &Path, limit_bytes: u64) -> anyhow::Result<String> {
    let bytes = fsio::read_limited(path, limit_bytes).map_err(|e| match e {
        FsError::Io { path, source } => BadInput(format!("{}: cannot read: {source}", path.display())).into(),
        e => fs_error(e),
    })?;
    String::from_utf8(bytes).map_err(|e| BadInput(format!("{}: not UTF-8 text: {e}", path.display())).into())
}

/// Parses a JSON file into `T` strictly ([`tcs_campaign::json`]); a failure
/// names the file, the field path (e.g. `deviation.target_rate_deg_s`) and
/// the line and column.
pub fn read_json<T: DeserializeOwned + Serialize>(path: &Path) -> anyhow::Result<T> {
    let text = read_text(path, MAX_INPUT_BYTES)?;
    parse_json(&text, &path.display().to_string())
}

pub fn parse_json<T: DeserializeOwned + Serialize>(text: &str, origin: &str) -> anyhow::Result<T> {
    tcs_campaign::json::parse(text, origin).map_err(|e| BadInput(e.to_string()).into())
}

/// `--threads N`: 1 ..= [`tcs_campaign::limits::MAX_THREADS`].
pub fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    let max = tcs_campaign::limits::MAX_THREADS;
    match threads {
        Some(n) if n == 0 || n > max => Err(BadInput(format!("--threads: must be in 1..={max}, got {n}")).into()),
        _ => Ok(()),
    }
}

/// Refuses an `--out` that is one of the campaign folder `dir`'s own files
/// (the journal, the manifest, the maps: what the command reads or what
/// the folder needs), apart from `own`, the command's own output there.
pub fn refuse_own_file(out: &Path, dir: &Path, own: &str) -> anyhow::Result<()> {
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let same_folder = match (std::fs::canonicalize(parent), std::fs::canonicalize(dir)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    let name = out.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if same_folder && name != own && tcs_campaign::runner::OUTPUT_NAMES.contains(&name) {
        return Err(BadInput(format!("--out {}: would overwrite the folder's {name}", out.display())).into());
    }
    Ok(())
}
