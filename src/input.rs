//! Reading input files for the CLI: [`tcs_io::input`] with its failures as
//! `anyhow` errors, and the check that an `--out` file does not overwrite a
//! campaign folder's own files.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::exit::BadInput;

/// Parses a JSON input file into `T` strictly ([`tcs_io::input::read_json`]).
pub fn read_json<T: DeserializeOwned + Serialize>(path: &Path) -> anyhow::Result<T> {
    Ok(tcs_io::input::read_json(path)?)
}

/// `--threads N`: 1 ..= [`tcs_io::limits::MAX_THREADS`].
pub fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    Ok(tcs_io::input::check_threads(threads)?)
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
    if same_folder && name != own && tcs_campaign::run::runner::OUTPUT_NAMES.contains(&name) {
        return Err(BadInput(format!("--out {}: would overwrite the folder's {name}", out.display())).into());
    }
    Ok(())
}

/// Refuses to replace `path` when it exists and is not a file of type `T`
/// as tcs writes it (strict JSON of that output's type): a user's file of
/// that name is never replaced. `what` names the output in the message.
pub fn refuse_foreign_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> anyhow::Result<()> {
    let Some(bytes) =
        tcs_io::fsio::read_own(path, tcs_io::limits::MAX_OUTPUT_READ_BYTES).map_err(anyhow::Error::from)?
    else {
        return Ok(());
    };
    if serde_json::from_slice::<T>(&bytes).is_ok() {
        return Ok(());
    }
    Err(foreign(path, what))
}

/// Refuses to replace `path` when it exists and does not begin with
/// `start`, how every such file of tcs begins.
pub fn refuse_foreign_start(path: &Path, start: &[u8], what: &str) -> anyhow::Result<()> {
    match tcs_io::fsio::begins_with(path, start).map_err(anyhow::Error::from)? {
        Some(false) => Err(foreign(path, what)),
        _ => Ok(()),
    }
}

/// The refusal to replace `path`, not `what` tcs writes there.
pub fn foreign(path: &Path, what: &str) -> anyhow::Error {
    BadInput(format!(
        "{}: exists and is not {what}: tcs does not replace a file it did not write; move it or write elsewhere",
        path.display()
    ))
    .into()
}
