//! The analyst's loop: `tcs campaign rerun` (one run of a campaign folder
//! again, bit for bit, with its time series), `runs.csv` and `tcs campaign
//! export` (CSV, Parquet). Every number is checked against the journal
//! `runs.jsonl` the campaign wrote: the source of truth.

use crate::common;

use crate::common::{tcs, tmpdir};

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

/// 2 thrust levels × 6 samples of 300 s runs (12 runs, ~1 s).
const CAMPAIGN: &str = r#"{
  "name": "analyst",
  "seed": 11,
  "samples": 6,
  "thrust_n": [0.5, 2],
  "base": { "duration_s": 300 },
  "dispersions": {
    "deviation.target_rate_deg_s.z": { "uniform": [0.0, 2.5] },
    "deviation.rel_velocity_m_s.y": { "normal": { "mean": -0.3, "std": 0.3, "truncate": [-1.0, 0.2] } },
    "params.node_mass_kg": { "fixed": 1.0 }
  }
}"#;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Runs the campaign into `dir/out` and returns the folder.
fn campaign(dir: &Path) -> PathBuf {
    let file = dir.join("campaign-file.json");
    std::fs::write(&file, CAMPAIGN).unwrap();
    let out = dir.join("out");
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o).1);
    out
}

fn journal(out: &Path) -> Vec<Value> {
    std::fs::read_to_string(out.join("runs.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

#[test]
fn rerun_reproduces_its_journal_line_and_simulate_reproduces_the_rerun() {
    let dir = tmpdir("analyst-rerun");
    let out = campaign(&dir);
    let lines = journal(&out);
    assert_eq!(lines.len(), 12);
    // One run per thrust level.
    for index in [3usize, 10] {
        let o = tcs(&["campaign", "rerun", s(&out), "--index", &index.to_string()]);
        let (stdout, stderr) = text(&o);
        assert_eq!(o.status.code(), Some(0), "{stdout}{stderr}");
        assert!(
            stdout.contains(&format!(
                "run {index} reproduced: 16 margins, 8 performance values, 7 risk times, end reason, status and solver work equal"
            )),
            "{stdout}"
        );
        let run = out.join(format!("runs/run-{index}"));
        let line = &lines[index];
        assert_eq!(line["index"], index as u64);
        // metrics.json agrees with the journal, number for number.
        let m = json(&run.join("metrics.json"));
        assert_eq!(m["risks"], line["risks"], "run {index}: risks");
        assert_eq!(m["end_reason"], line["end_reason"]);
        for k in ["tether_tension_max_n", "distance_min_m", "psi1_max_deg"] {
            assert_eq!(m[k], line["margins"][k], "run {index}: {k}");
        }
        assert_eq!(m["solver"]["steps"], line["solver"]["steps"]);
        assert_eq!(m["final"]["t_s"], 300.0);
        // scenario.json is the run's scenario: thrust and every applied value.
        let sc = json(&run.join("scenario.json"));
        assert_eq!(sc["thrust_n"], line["thrust_n"]);
        assert_eq!(sc["thrust_n"], if index < 6 { 0.5 } else { 2.0 });
        assert_eq!(sc["deviation"]["target_rate_deg_s"][2], line["values"]["deviation.target_rate_deg_s.z"]);
        assert_eq!(sc["deviation"]["rel_velocity_m_s"][1], line["values"]["deviation.rel_velocity_m_s.y"]);
        assert_eq!(sc["params"]["node_mass_kg"], 1.0);
        assert_eq!(sc["duration_s"], 300.0);
        // One row a second, 0..=300 s, plus the header.
        let ts = std::fs::read_to_string(run.join("timeseries.csv")).unwrap();
        assert_eq!(ts.lines().count(), 302);
        assert!(ts.lines().last().unwrap().starts_with("300,"), "{}", ts.lines().last().unwrap());
        // `tcs simulate` of the written scenario gives the same bytes.
        let sim = dir.join(format!("sim-{index}"));
        let o = tcs(&["simulate", s(&run.join("scenario.json")), "--out", s(&sim)]);
        assert!(o.status.success(), "{}", text(&o).1);
        for f in ["metrics.json", "timeseries.csv"] {
            assert!(std::fs::read(run.join(f)).unwrap() == std::fs::read(sim.join(f)).unwrap(), "{f} differs");
        }
    }
}

#[test]
fn rerun_names_the_fields_that_differ_and_exits_1() {
    let dir = tmpdir("analyst-differ");
    let out = campaign(&dir);
    let mut lines = journal(&out);
    // A margin no performance value depends on (one that does is refused
    // before any rerun, as an edited line).
    let before = lines[4]["margins"]["tether_slack_time_s"].as_f64().unwrap();
    lines[4]["margins"]["tether_slack_time_s"] = (before + 1.0).into();
    // And the solver's work (an end reason the scenario cannot have, a
    // graveyard end in a duration run, would be a damaged line).
    let rhs = lines[4]["solver"]["rhs_evaluations"].as_u64().unwrap();
    lines[4]["solver"]["rhs_evaluations"] = (rhs + 1).into();
    let body: String = lines.iter().map(|l| common::reseal(l) + "\n").collect();
    std::fs::write(out.join("runs.jsonl"), body).unwrap();
    let alt = dir.join("alt");
    let o = tcs(&["campaign", "rerun", s(&out), "--index", "4", "--out", s(&alt)]);
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stdout}{stderr}");
    assert!(stderr.contains("run 4 differs from"), "{stderr}");
    assert!(stderr.contains("in 2 fields"), "{stderr}");
    assert!(
        stderr.contains(&format!("margins.tether_slack_time_s (runs.jsonl {}, rerun {before})", before + 1.0)),
        "{stderr}"
    );
    assert!(stderr.contains(&format!("solver.rhs_evaluations (runs.jsonl {}, rerun {rhs})", rhs + 1)), "{stderr}");
    // The files are written all the same, into --out.
    assert!(alt.join("metrics.json").exists() && alt.join("scenario.json").exists());
    assert!(!out.join("runs").exists());
}

#[test]
fn rerun_refuses_bad_folders_indices_and_journals() {
    let dir = tmpdir("analyst-bad");
    let out = campaign(&dir);
    let code = |args: &[&str]| {
        let o = tcs(args);
        (o.status.code(), text(&o).1)
    };
    let (c, e) = code(&["campaign", "rerun", s(&out), "--index", "12"]);
    assert_eq!(c, Some(2));
    assert!(e.contains("--index 12: campaign `analyst`") && e.contains("has runs 0..11 (12 in all)"), "{e}");
    let (c, e) = code(&["campaign", "rerun", s(&dir), "--index", "0"]);
    assert_eq!(c, Some(2));
    assert!(e.contains(&format!("{}: missing", dir.join("campaign.json").display())), "{e}");
    let (c, e) = code(&["campaign", "rerun", s(&out), "--index", "0", "--sample-every", "1e-6"]);
    assert_eq!(c, Some(2));
    assert!(e.contains("--sample-every: 1e-6 s over a 300 s run gives 3.000e8 rows of timeseries.csv, more than the limit of 1000000 rows"), "{e}");
    // runs/ planted as a link: refused, the target untouched.
    let victim = dir.join("victim");
    std::fs::create_dir_all(&victim).unwrap();
    std::os::unix::fs::symlink(&victim, out.join("runs")).unwrap();
    let (c, e) = code(&["campaign", "rerun", s(&out), "--index", "0"]);
    assert_eq!(c, Some(2));
    assert!(e.contains("runs: is a symbolic link"), "{e}");
    assert_eq!(std::fs::read_dir(&victim).unwrap().count(), 0);
    std::fs::remove_file(out.join("runs")).unwrap();

    let original = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let mut lines: Vec<String> = original.lines().map(str::to_string).collect();
    // A damaged line before the one looked for names its line.
    lines[1] = "{oops".into();
    std::fs::write(out.join("runs.jsonl"), lines.join("\n") + "\n").unwrap();
    let (c, e) = code(&["campaign", "rerun", s(&out), "--index", "5"]);
    assert_eq!(c, Some(2));
    assert!(e.contains("runs.jsonl:2: not a run record"), "{e}");
    // A line whose draws are not this campaign's.
    let mut v: Value = serde_json::from_str(original.lines().nth(5).unwrap()).unwrap();
    v["values"]["deviation.target_rate_deg_s.z"] = 9.0.into();
    let mut lines: Vec<String> = original.lines().map(str::to_string).collect();
    lines[5] = common::reseal(&v);
    std::fs::write(out.join("runs.jsonl"), lines.join("\n") + "\n").unwrap();
    let (c, e) = code(&["campaign", "rerun", s(&out), "--index", "5"]);
    assert_eq!(c, Some(2));
    assert!(e.contains("runs.jsonl:6: field `values` of run 5 is not what campaign `analyst`"), "{e}");
    // A partial journal: the run is made, nothing compared.
    std::fs::write(out.join("runs.jsonl"), original.lines().take(6).map(|l| format!("{l}\n")).collect::<String>())
        .unwrap();
    let o = tcs(&["campaign", "rerun", s(&out), "--index", "8"]);
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(stdout.contains("run 8 is not in") && stdout.contains("nothing to compare"), "{stdout}");
    assert!(out.join("runs/run-8/metrics.json").exists());
}

/// `simulate --sample-every`: at most 1 000 000 rows (limits.rs); the
/// shipped default scenario runs 3000 s, so 0.0025 s (1.2e6 rows) is
/// refused before anything runs or is written, 1 s gives 3001 rows.
#[test]
fn simulate_bounds_and_streams_its_time_series() {
    let dir = tmpdir("analyst-series");
    let scen = common::repo().join("campaigns/scenarios/reference.json");
    let out = dir.join("o");
    let o = tcs(&["simulate", s(&scen), "--out", s(&out), "--sample-every", "0.0025"]);
    assert_eq!(o.status.code(), Some(2));
    let e = text(&o).1;
    assert!(e.contains("--sample-every: 0.0025 s over a 3000 s run gives 1.200e6 rows of timeseries.csv, more than the limit of 1000000 rows"), "{e}");
    assert!(!out.exists());
    let o = tcs(&["simulate", s(&scen), "--out", s(&out), "--sample-every", "1"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(ts.lines().count(), 1 + 3001);
    assert!(ts.lines().nth(3001).unwrap().starts_with("3000,"));
    // No temporary file left beside the outputs.
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["metrics.json", "scenario.json", "timeseries.csv"]);
}

/// The terminal: the campaign summary fits in 100 columns (apart from the
/// output path it names), each plain
/// progress line in 79 (no wrap at 80), "1 thread", 3 significant digits.
#[test]
fn campaign_terminal_output_fits_the_terminal() {
    let dir = tmpdir("analyst-term");
    let file = dir.join("c.json");
    std::fs::write(&file, CAMPAIGN).unwrap();
    let out = dir.join("out");
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&out), "--threads", "1"]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    // (Paths are the user's: counted as the 3 columns of "DIR".)
    let widest = |t: &str| t.replace(s(&out), "DIR").lines().map(|l| l.chars().count()).max().unwrap_or(0);
    assert!(widest(&stdout) <= 100, "{stdout}");
    let progress: Vec<&str> = stderr.lines().filter(|l| l.starts_with("runs ")).collect();
    assert!(!progress.is_empty() && progress.iter().all(|l| l.chars().count() <= 79), "{stderr}");
    assert!(progress.last().unwrap().starts_with("runs 12/12 (100%), "), "{stderr}");
    let made = stdout.lines().next().unwrap();
    assert!(made.starts_with("12 runs made (0 already done), ") && made.contains(" s on 1 thread, "), "{made}");
    // The rate: 3 significant digits (e.g. 12.3 runs/s, 0.987 runs/s).
    let rate = made.rsplit(", ").next().unwrap().trim_end_matches(" runs/s");
    let digits = rate.chars().filter(char::is_ascii_digit).collect::<String>();
    assert!(digits.trim_start_matches('0').len() == 3 || rate.parse::<f64>().unwrap() >= 1000.0, "{made}");
    // The table: one column per thrust level, one row per risk and any.
    assert!(stdout.contains("F = 0.5 N") && stdout.contains("F = 2 N") && stdout.contains("n (failed)"), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("any  ")).count(), 1, "{stdout}");

    // Six thrust levels: two blocks (4 + 2 columns), still within 100 columns.
    let six = CAMPAIGN
        .replace(r#""thrust_n": [0.5, 2]"#, r#""thrust_n": [0.5, 1, 2, 3, 5, 10]"#)
        .replace(r#""samples": 6"#, r#""samples": 2"#)
        .replace(r#""duration_s": 300"#, r#""duration_s": 60"#);
    std::fs::write(&file, six).unwrap();
    let out = dir.join("six");
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&out)]);
    let stdout = text(&o).0.replace(s(&out), "DIR");
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(stdout.lines().all(|l| l.chars().count() <= 100), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("n (failed)")).count(), 2, "{stdout}");
    assert!(stdout.contains("F = 5 N") && stdout.contains("F = 10 N"), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("any  ")).count(), 2, "{stdout}");
}

/// Parses a CSV line without quotes (every cell of these runs is plain).
fn cells(line: &str) -> Vec<&str> {
    assert!(!line.contains('"'), "{line}");
    line.split(',').collect()
}

/// The journal's value of a column: (column, record) → Some(number),
/// None for a missing value; text columns are compared as text.
fn journal_number(col: &str, rec: &Value) -> Option<f64> {
    let v = match col {
        "index" | "thrust_n" | "sample" => &rec[col],
        "solver_steps" => &rec["solver"]["steps"],
        "solver_rhs_evaluations" => &rec["solver"]["rhs_evaluations"],
        c if c.ends_with("_first_time_s") => &rec["risks"][c.trim_end_matches("_first_time_s")],
        c if c.ends_with("_performance") => &rec["performance"][c.trim_end_matches("_performance")],
        c if rec["values"].get(c).is_some() => &rec["values"][c],
        c => &rec["margins"][c],
    };
    assert!(v.is_number() || v.is_null(), "{col}: {v}");
    v.as_f64()
}

const TEXT_COLUMNS: [&str; 4] = ["status", "end_reason", "first_risk", "message"];

#[test]
fn runs_csv_and_the_csv_export_are_the_journal_as_a_table() {
    let dir = tmpdir("analyst-csv");
    let out = campaign(&dir);
    let lines = journal(&out);
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    let header = cells(rows[0]);
    // 3 + 3 values + 3 + 7 risks + 16 margins + 8 performance values + 2 solver + message.
    assert_eq!(header.len(), 43, "{header:?}");
    assert_eq!(
        header[..6],
        [
            "index",
            "thrust_n",
            "sample",
            "deviation.rel_velocity_m_s.y",
            "deviation.target_rate_deg_s.z",
            "params.node_mass_kg"
        ]
    );
    assert_eq!(rows.len(), 1 + 12);
    let mut empty_risk_cells = 0;
    for (row, rec) in rows[1..].iter().zip(&lines) {
        let row = cells(row);
        assert_eq!(row.len(), header.len());
        for (col, cell) in header.iter().zip(&row) {
            if TEXT_COLUMNS.contains(col) {
                let want = rec[*col].as_str().unwrap_or("");
                assert_eq!(*cell, want, "{col}");
                continue;
            }
            match journal_number(col, rec) {
                // The same bits as the journal's number.
                Some(x) => assert_eq!(cell.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{col}: {cell} vs {x}"),
                None => {
                    assert_eq!(*cell, "", "{col}");
                    empty_risk_cells += 1;
                }
            }
        }
    }
    // Some risk never occurs in some run: those cells are empty, not "null".
    assert!(empty_risk_cells > 0);
    assert!(!csv.contains("null"));
    // The export writes the same bytes, where it is told to.
    let exported = dir.join("export.csv");
    let o = tcs(&["campaign", "export", s(&out), "--format", "csv", "--out", s(&exported)]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("exported 12 runs of campaign analyst"), "{}", text(&o).0);
    assert_eq!(std::fs::read_to_string(&exported).unwrap(), csv);
}

#[test]
fn parquet_export_reads_back_as_the_journal() {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let dir = tmpdir("analyst-parquet");
    let out = campaign(&dir);
    let lines = journal(&out);
    let o = tcs(&["campaign", "export", s(&out), "--format", "parquet"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let file = std::fs::File::open(out.join("runs.parquet")).unwrap();
    let reader = SerializedFileReader::new(file).unwrap();
    assert_eq!(reader.metadata().file_metadata().num_rows(), 12);
    let rows: Vec<_> = reader.get_row_iter(None).unwrap().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 12);
    let (mut nulls, mut numbers) = (0, 0);
    for (row, rec) in rows.iter().zip(&lines) {
        let cols: Vec<(&String, &Field)> = row.get_column_iter().collect();
        assert_eq!(cols.len(), 43);
        for (name, field) in cols {
            let name = name.as_str();
            if TEXT_COLUMNS.contains(&name) {
                match field {
                    Field::Str(t) => assert_eq!(Some(t.as_str()), rec[name].as_str(), "{name}"),
                    Field::Null => assert!(rec[name].is_null(), "{name}"),
                    f => panic!("{name}: {f:?}"),
                }
                continue;
            }
            let want = journal_number(name, rec);
            match (field, want) {
                (Field::Double(x), Some(w)) => assert_eq!(x.to_bits(), w.to_bits(), "{name}"),
                (Field::Long(x), Some(w)) => assert_eq!(*x as f64, w, "{name}"),
                (Field::Null, None) => nulls += 1,
                (f, w) => panic!("{name}: parquet {f:?}, journal {w:?}"),
            }
            numbers += 1;
        }
    }
    assert!(nulls > 0 && numbers == 12 * 39, "{nulls} nulls, {numbers} numbers");
    // Integers are INT64, numbers DOUBLE.
    assert!(matches!(rows[0].get_column_iter().next().unwrap().1, Field::Long(0)));
    // Refused: no campaign folder; an output onto the journal.
    let o = tcs(&["campaign", "export", s(&dir), "--format", "parquet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("campaign.json: missing"), "{}", text(&o).1);
    // An output that is a link: refused, its target untouched.
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "keep").unwrap();
    std::os::unix::fs::symlink(&victim, dir.join("linked.parquet")).unwrap();
    let o = tcs(&["campaign", "export", s(&out), "--format", "parquet", "--out", s(&dir.join("linked.parquet"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("linked.parquet: is a symbolic link"), "{}", text(&o).1);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    let o = tcs(&["campaign", "export", s(&out), "--format", "csv", "--out", s(&out.join("runs.jsonl"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("would overwrite the folder's runs.jsonl"), "{}", text(&o).1);
}
