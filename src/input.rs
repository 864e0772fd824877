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

/// The kinds of input file, each with the command that runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    Scenario,
    Campaign,
    Envelope,
    Rare,
    Sensitivity,
}

impl FileKind {
    fn name(self) -> &'static str {
        match self {
            Self::Scenario => "a scenario file",
            Self::Campaign => "a campaign file",
            Self::Envelope => "an envelope file",
            Self::Rare => "a rare-event study file",
            Self::Sensitivity => "a sensitivity study file",
        }
    }

    fn command(self) -> &'static str {
        match self {
            Self::Scenario => "tcs simulate",
            Self::Campaign => "tcs campaign run",
            Self::Envelope => "tcs envelope",
            Self::Rare => "tcs rare",
            Self::Sensitivity => "tcs sensitivity",
        }
    }

    /// What a JSON object looks like it is, by the keys only one kind has
    /// (`None`: nothing tells).
    pub fn of(v: &serde_json::Value) -> Option<Self> {
        let o = v.as_object()?;
        let has = |k: &str| o.contains_key(k);
        if has("rare") {
            Some(Self::Rare)
        } else if has("sensitivity") {
            Some(Self::Sensitivity)
        } else if has("axes") || has("planes") || has("probabilistic") {
            Some(Self::Envelope)
        } else if has("dispersions")
            || has("samples")
            || has("variants")
            || o.get("thrust_n").is_some_and(|t| t.is_array())
        {
            Some(Self::Campaign)
        } else if has("deviation") || has("params") || o.get("thrust_n").is_some_and(|t| t.is_number()) {
            Some(Self::Scenario)
        } else {
            None
        }
    }
}

/// [`read_json`] of a file that should be `kind`: when it does not parse
/// and looks like another kind of input, the error says which and the
/// command that runs it (a campaign file given to `tcs simulate`).
pub fn read_kind<T: DeserializeOwned + Serialize>(path: &Path, kind: FileKind) -> anyhow::Result<T> {
    read_json(path).map_err(|e| hint_kind(e, path, kind))
}

/// Adds to `e`, the error of reading `path` as `kind`, what kind of file
/// it looks like instead, if another.
pub fn hint_kind(e: anyhow::Error, path: &Path, kind: FileKind) -> anyhow::Error {
    let other = tcs_io::input::read_json::<serde_json::Value>(path).ok().as_ref().and_then(FileKind::of);
    match other {
        Some(k) if k != kind => BadInput(format!(
            "{}: this is {}, not {}: run it with `{} {}` ({e:#})",
            path.display(),
            k.name(),
            kind.name(),
            k.command(),
            path.display()
        ))
        .into(),
        _ => e,
    }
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
