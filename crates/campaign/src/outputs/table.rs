//! The journal as a flat table: `runs.csv` (written next to `runs.jsonl`
//! with the reports) and `tcs campaign export` (CSV or Parquet).
//!
//! One row per record, in journal order (index order once a campaign is
//! complete), one typed column per field: no nested objects, no JSON in a
//! cell, an empty cell (a Parquet null) where a value is missing. Numbers are
//! written as in `runs.jsonl` (serde_json's shortest round-trip form), so a
//! cell parses back to the same bits as the journal's value. Column names
//! carry their unit: the dispersed fields' paths already do
//! (`deviation.target_rate_deg_s.z`); a dimensionless field gets `_1`
//! (`params.j2_1`).

use std::io::Write;
use std::path::Path;

use tcs_core::Risk;

use crate::design::spec::Campaign;
use crate::run::record::{Margin, RunRecord, Status};

/// The flat table next to the journal.
pub use crate::run::runner::RUNS_CSV;

/// The type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Unsigned integer (Parquet INT64, always within i64).
    U64,
    /// Double.
    F64,
    /// UTF-8 text.
    Text,
}

/// One column: its name (with unit) and type; every column but `index`,
/// `variant` (a campaign with variants only), `thrust_n`, `sample` and
/// `status` may be empty.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    pub name: String,
    pub kind: Kind,
    pub nullable: bool,
}

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    U64(u64),
    F64(f64),
    Text(String),
    Null,
}

/// Unit suffixes that a field name may end with (SI names as used in the
/// scenario schema).
const UNIT_SUFFIXES: [&str; 13] =
    ["_m", "_s", "_kg", "_n", "_deg", "_deg_s", "_m_s", "_pa", "_kg_m2", "_n_m", "_n_s_m", "_m3_s2", "_m_s2"];

fn is_component(part: &str) -> bool {
    matches!(part, "x" | "y" | "z" | "theta" | "phi") || part.chars().all(|c| c.is_ascii_digit())
}

/// The column name of a dispersed field: its path when the field's name
/// carries a unit, else the path with `_1` (dimensionless) appended.
pub fn value_column(path: &str) -> String {
    let field = path.split('.').rev().find(|p| !is_component(p)).unwrap_or(path);
    if UNIT_SUFFIXES.iter().any(|u| field.ends_with(u)) {
        path.to_string()
    } else {
        format!("{path}_1")
    }
}

/// The dispersed fields' paths of a campaign, in the records' (sorted) order.
pub fn value_paths(c: &Campaign) -> Vec<String> {
    let mut p: Vec<String> = c.dims.iter().map(|d| d.path.clone()).chain(c.fixed.iter().map(|f| f.0.clone())).collect();
    p.sort();
    p
}

/// The columns of a campaign's table, in order.
pub fn columns(c: &Campaign) -> Vec<Column> {
    let col = |name: &str, kind, nullable| Column { name: name.to_string(), kind, nullable };
    let mut v = vec![col("index", Kind::U64, false)];
    // The variant's name, only in a campaign with variants.
    if !c.variants.is_empty() {
        v.push(col("variant", Kind::Text, false));
    }
    v.extend([col("thrust_n", Kind::F64, false), col("sample", Kind::U64, false)]);
    v.extend(value_paths(c).iter().map(|p| col(&value_column(p), Kind::F64, false)));
    v.push(col("status", Kind::Text, false));
    v.push(col("end_reason", Kind::Text, true));
    v.push(col("first_risk", Kind::Text, true));
    v.extend(Risk::ALL.iter().map(|r| col(&format!("{}_first_time_s", r.name()), Kind::F64, true)));
    for m in Margin::ALL {
        v.push(col(m.name(), if m.is_count() { Kind::U64 } else { Kind::F64 }, true));
    }
    // Performance values: dimensionless, ≥ 0 exactly when the risk occurred.
    v.extend(Risk::ALL.iter().map(|r| col(&format!("{}_performance", r.name()), Kind::F64, true)));
    v.push(col("any_performance", Kind::F64, true));
    v.push(col("solver_steps", Kind::U64, true));
    v.push(col("solver_rhs_evaluations", Kind::U64, true));
    v.push(col("message", Kind::Text, true));
    v
}

fn text_of<T: serde::Serialize>(x: &T) -> String {
    match serde_json::to_value(x) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(v) => v.to_string(),
        Err(_) => String::new(),
    }
}

/// The cells of one record, in the order of [`columns`] (`with_variant`:
/// the campaign has variants, and the table its `variant` column). A record
/// whose dispersed fields are not `paths` is an error (it belongs to another
/// campaign).
pub fn row(paths: &[String], with_variant: bool, r: &RunRecord) -> Result<Vec<Cell>, String> {
    if r.values.len() != paths.len() || r.values.keys().zip(paths).any(|(a, b)| a != b) {
        return Err(format!(
            "run {}: its `values` hold {:?}, not this campaign's dispersed fields {:?}",
            r.index,
            r.values.keys().collect::<Vec<_>>(),
            paths
        ));
    }
    let mut v = vec![Cell::U64(r.index)];
    if with_variant {
        let name =
            r.variant.clone().ok_or_else(|| format!("run {}: no `variant` in a campaign with variants", r.index))?;
        v.push(Cell::Text(name));
    }
    v.extend([Cell::F64(r.thrust_n), Cell::U64(r.sample)]);
    v.extend(r.values.values().map(|x| Cell::F64(*x)));
    v.push(Cell::Text(text_of(&r.status)));
    v.push(r.end_reason.map_or(Cell::Null, |e| Cell::Text(e.name().to_string())));
    v.push(r.first_risk.clone().map_or(Cell::Null, Cell::Text));
    v.extend(Risk::ALL.iter().map(|k| r.risks.get(*k).map_or(Cell::Null, Cell::F64)));
    match &r.margins {
        Some(m) => {
            for k in Margin::ALL {
                let x = k.of(m);
                v.push(if k.is_count() { Cell::U64(x as u64) } else { Cell::F64(x) });
            }
        }
        None => v.extend(Margin::ALL.map(|_| Cell::Null)),
    }
    match &r.performance {
        Some(p) => {
            v.extend(Risk::ALL.iter().map(|k| Cell::F64(p.get(*k))));
            v.push(Cell::F64(p.any));
        }
        None => v.extend((0..=Risk::COUNT).map(|_| Cell::Null)),
    }
    match &r.solver {
        Some(w) => v.extend([Cell::U64(w.steps), Cell::U64(w.rhs_evaluations)]),
        None => v.extend([Cell::Null, Cell::Null]),
    }
    v.push(r.message.clone().map_or(Cell::Null, Cell::Text));
    Ok(v)
}

/// A CSV field (RFC 4180): quoted when it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes one CSV line.
pub fn write_csv_row(w: &mut impl Write, cells: &[Cell]) -> std::io::Result<()> {
    for (i, c) in cells.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        match c {
            Cell::U64(x) => write!(w, "{x}")?,
            // The journal's text of the number (shortest round trip).
            Cell::F64(x) => w.write_all(serde_json::to_string(x).map_err(std::io::Error::other)?.as_bytes())?,
            Cell::Text(s) => w.write_all(csv_field(s).as_bytes())?,
            Cell::Null => {}
        }
    }
    w.write_all(b"\n")
}

/// Writes the CSV header.
pub fn write_csv_header(w: &mut impl Write, cols: &[Column]) -> std::io::Result<()> {
    let names: Vec<String> = cols.iter().map(|c| csv_field(&c.name)).collect();
    writeln!(w, "{}", names.join(","))
}

/// Why the journal could not be turned into a table.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A line of the journal that is not a record of this campaign
    /// (`path:line: why`).
    #[error("{0}")]
    Bad(String),
    #[error("{}: {source}", path.display())]
    Io { path: std::path::PathBuf, source: std::io::Error },
    /// Writing the table failed (the caller knows the file).
    #[error("writing: {0}")]
    Write(std::io::Error),
}

impl tcs_core::Classified for TableError {
    fn kind(&self) -> tcs_core::ErrorKind {
        match self {
            TableError::Bad(_) => tcs_core::ErrorKind::BadInput,
            TableError::Io { .. } | TableError::Write(_) => tcs_core::ErrorKind::Io,
        }
    }
}

impl From<tcs_io::fsio::FsError> for TableError {
    fn from(e: tcs_io::fsio::FsError) -> Self {
        match e {
            tcs_io::fsio::FsError::Io { path, source } => TableError::Io { path, source },
            e => TableError::Bad(e.to_string()),
        }
    }
}

impl TableError {
    /// A [`TableError::Write`] as an I/O error on `out`.
    pub fn on(self, out: &Path) -> Self {
        match self {
            TableError::Write(e) => TableError::Io { path: out.to_path_buf(), source: e },
            e => e,
        }
    }
}

/// Reads the journal line by line and hands each record's cells to `f`.
/// A torn last line (a campaign being written) is skipped; any other line
/// that is not a record of `c` is an error naming the line.
pub fn for_each_row(
    c: &Campaign,
    journal: &Path,
    mut f: impl FnMut(&[Cell]) -> std::io::Result<()>,
) -> Result<u64, TableError> {
    let fs_error = |e: tcs_io::fsio::FsError| match e {
        tcs_io::fsio::FsError::Io { path, source } => TableError::Io { path, source },
        e => TableError::Bad(e.to_string()),
    };
    let mut lines = tcs_io::fsio::JournalLines::open(journal)
        .map_err(fs_error)?
        .ok_or_else(|| TableError::Bad(format!("{}: missing: not a campaign output folder", journal.display())))?;
    // Every check resume and merge make, first: an export believes no
    // line they refuse.
    crate::run::runner::check_journal(c, journal).map_err(|e| match e {
        crate::error::RunnerError::Io { path, source } => TableError::Io { path, source },
        e => TableError::Bad(e.to_string()),
    })?;
    let paths = value_paths(c);
    let mut rows = 0u64;
    // A run repeated (the same line twice) is one row: the first.
    let mut seen = std::collections::HashSet::new();
    while let Some(line) = lines.next_line().map_err(fs_error)? {
        let no = line.no;
        if !line.complete {
            return Ok(rows); // a torn last line
        }
        if line.is_blank() {
            continue;
        }
        let bad = |why: String| TableError::Bad(format!("{}:{no}: {why}", journal.display()));
        let r = RunRecord::from_line(line.bytes).map_err(|e| bad(format!("not a run record: {e}")))?;
        if r.campaign_hash != c.hash {
            return Err(bad(format!(
                "run {} belongs to campaign hash {}, not this folder's campaign `{}` ({})",
                r.index,
                crate::run::runner::short_hash(&r.campaign_hash),
                c.file.name,
                crate::run::runner::short_hash(&c.hash)
            )));
        }
        if r.index >= c.total_runs() {
            return Err(bad(format!("run index {} outside 0..{}", r.index, c.total_runs())));
        }
        if r.status == Status::Planned {
            return Err(bad("a planned (dry-run) record in a journal".into()));
        }
        if !seen.insert(r.index) {
            continue;
        }
        let cells = row(&paths, !c.variants.is_empty(), &r).map_err(bad)?;
        f(&cells).map_err(TableError::Write)?;
        rows += 1;
    }
    Ok(rows)
}

/// The campaign of an output folder, from its `campaign.json` (the copy the
/// runner writes), checked against its `manifest.json` when there is one.
/// Errors name the file.
pub fn folder_campaign(dir: &Path) -> Result<Campaign, TableError> {
    let copy = dir.join(crate::run::runner::CAMPAIGN_COPY);
    let text = tcs_io::fsio::read_own(&copy, tcs_io::limits::MAX_INPUT_BYTES)
        .map_err(|e| TableError::Bad(e.to_string()))?
        .ok_or_else(|| TableError::Bad(format!("{}: missing: not a tcs campaign output folder", copy.display())))?;
    let text = String::from_utf8(text).map_err(|e| TableError::Bad(format!("{}: not UTF-8: {e}", copy.display())))?;
    let file: crate::design::spec::CampaignFile = tcs_io::json::parse(&text, &copy.display().to_string())
        .map_err(|e| TableError::Bad(format!("not a campaign file: {e}")))?;
    let c = Campaign::new(file).map_err(|e| TableError::Bad(format!("{}: {e}", copy.display())))?;
    let manifest = crate::run::runner::Manifest::read(dir).map_err(|e| TableError::Bad(e.to_string()))?;
    if let Some(m) = manifest {
        if m.campaign_hash != c.hash || m.seed != c.file.seed {
            return Err(TableError::Bad(format!(
                "{}: campaign hash {} (seed {}) is not that of {} ({}, seed {}): the folder's files belong to two campaigns",
                dir.join(crate::run::runner::MANIFEST).display(),
                crate::run::runner::short_hash(&m.campaign_hash),
                m.seed,
                copy.display(),
                crate::run::runner::short_hash(&c.hash),
                c.file.seed
            )));
        }
    }
    Ok(c)
}

/// Writes the journal of `dir` as CSV to `out` (a unique temporary renamed
/// into place; never through a link). Returns the rows written.
pub fn write_csv(c: &Campaign, journal: &Path, out: &Path) -> Result<u64, TableError> {
    let cols = columns(c);
    let mut result = Ok(0);
    let written = tcs_io::fsio::write_with(out, |w| {
        write_csv_header(w, &cols)?;
        result = for_each_row(c, journal, |cells| write_csv_row(w, cells));
        match &result {
            Ok(_) => Ok(()),
            Err(_) => Err(std::io::Error::other("journal error")),
        }
    });
    let rows = result.map_err(|e| e.on(out))?;
    written?;
    Ok(rows)
}

/// The journal of a campaign as the bytes of `runs.csv` (header and rows),
/// in memory: what `tcs.load_campaign` reads (the same text as
/// [`write_csv`] writes).
pub fn csv_bytes(c: &Campaign, journal: &Path) -> Result<Vec<u8>, TableError> {
    let mut buf = Vec::new();
    write_csv_header(&mut buf, &columns(c)).map_err(TableError::Write)?;
    for_each_row(c, journal, |cells| write_csv_row(&mut buf, cells))?;
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every dispersion path of the default scenario names its unit, except
    /// the one dimensionless parameter (J2), which gets `_1`.
    #[test]
    fn every_value_column_has_a_unit() {
        let paths = crate::design::paths::valid_paths();
        let plain: Vec<&String> = paths.iter().filter(|p| value_column(p) != **p).collect();
        assert_eq!(plain, ["params.j2"], "paths without a unit");
        assert_eq!(value_column("params.j2"), "params.j2_1");
        assert_eq!(value_column("deviation.target_rate_deg_s.z"), "deviation.target_rate_deg_s.z");
        assert_eq!(value_column("params.bridle_points_m.0.x"), "params.bridle_points_m.0.x");
    }

    /// Column names are unique (a risk's first time is `<risk>_first_time_s`:
    /// `tether_slack_time_s` is the margin, the total slack time).
    #[test]
    fn column_names_are_unique() {
        let file: crate::design::spec::CampaignFile = serde_json::from_str(
            r#"{"name": "t", "seed": 1, "samples": 2, "thrust_n": [0.5],
                "dispersions": {"params.j2": {"uniform": [0, 0.001]}, "params.node_mass_kg": {"fixed": 1}}}"#,
        )
        .unwrap();
        let c = Campaign::new(file).unwrap();
        let names: Vec<String> = columns(&c).into_iter().map(|c| c.name).collect();
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "{names:?}");
        // 3 + 2 values + 3 + 7 risks + 16 margins + 8 performance + 2 solver + message.
        assert_eq!(names.len(), 42);
        assert_eq!(names[3..5], ["params.j2_1", "params.node_mass_kg"]);
        assert!(names.contains(&"tether_slack_first_time_s".to_string()));
        assert!(names.contains(&"tether_slack_time_s".to_string()));
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("ok"), "ok");
        assert_eq!(csv_field("t = 3, state [1, 2]"), "\"t = 3, state [1, 2]\"");
        assert_eq!(csv_field("a \"b\"\nc"), "\"a \"\"b\"\"\nc\"");
        let mut b = Vec::new();
        write_csv_row(&mut b, &[Cell::U64(3), Cell::F64(0.1), Cell::F64(300.0), Cell::Null, Cell::Text("x,y".into())])
            .unwrap();
        assert_eq!(String::from_utf8(b).unwrap(), "3,0.1,300.0,,\"x,y\"\n");
    }
}
