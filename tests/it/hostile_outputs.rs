//! Hostile and damaged output folders, planted links, locks and failing
//! runs: the readers (`report`, `regress`, `merge`, `--resume`) and the
//! writers must give exit 2 (or the documented code) with the file and the
//! field, a correct result, never a panic or a hang, and never write through
//! a link. Each case counts in the corpus figure of the issue's closing note.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

fn run(args: &[&str], cwd: &Path) -> (Option<i32>, String) {
    let args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
    let (code, text, _) = hostile_run(&args, cwd);
    assert!(!text.contains("panicked"), "{args:?}: {text}");
    (code, text)
}

fn hostile_run(args: &[String], cwd: &Path) -> (Option<i32>, String, f64) {
    let (status, out, err, secs) = common::tcs_limited(args, Some(cwd), std::time::Duration::from_secs(30));
    (status.and_then(|s| s.code()), out + &err, secs)
}

fn expect(args: &[&str], cwd: &Path, code: i32, fragment: &str) -> String {
    let (c, text) = run(args, cwd);
    assert_eq!(c, Some(code), "{args:?}: {text}");
    assert!(text.contains(fragment), "{args:?}: expected {fragment:?} in: {text}");
    text
}

const CAMPAIGN: &str = r#"{"name": "hz", "seed": 5, "samples": 6, "thrust_n": [0.5, 2],
  "base": {"duration_s": 20},
  "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]},
                  "deviation.rel_velocity_m_s.y": {"uniform": [-0.5, 0.2]}},
  "risk_map": [{"field": "deviation.target_rate_deg_s.z", "bins": 2}]}"#;

/// A finished campaign folder and its campaign file, made once.
fn fixture() -> &'static (PathBuf, PathBuf) {
    static F: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    F.get_or_init(|| {
        let d = common::tmpdir("hostile-out-fixture");
        let file = d.join("c.json");
        std::fs::write(&file, CAMPAIGN).unwrap();
        let out = d.join("base");
        let (c, t) = run(&["campaign", "run", &s(&file), "--out", &s(&out), "--quiet"], &d);
        assert_eq!(c, Some(0), "{t}");
        (file, out)
    })
}

/// A copy of the fixture's output folder.
fn copy(name: &str) -> (PathBuf, PathBuf) {
    let (file, base) = fixture();
    let d = common::tmpdir(name);
    let out = d.join("o");
    std::fs::create_dir_all(&out).unwrap();
    for e in std::fs::read_dir(base).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() && e.file_name() != ".tcs.lock" {
            std::fs::copy(e.path(), out.join(e.file_name())).unwrap();
        }
    }
    let f = d.join("c.json");
    std::fs::copy(file, &f).unwrap();
    (f, out)
}

fn edit(p: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// A named damage to an output folder, and the message fragment it must give.
type Case = (&'static str, Box<dyn Fn(&Path)>, &'static str);

fn regress(cur: &Path) -> Vec<String> {
    vec!["regress".into(), "--baseline".into(), s(&fixture().1), "--current".into(), s(cur)]
}

fn expect_regress(name: &str, mutate: impl FnOnce(&Path), code: i32, fragment: &str) {
    let (_, out) = copy(name);
    mutate(&out);
    let a = regress(&out);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect(&a, out.parent().unwrap(), code, fragment);
}

#[test]
#[expect(clippy::too_many_lines, reason = "one damaged output after another, each with its expected message")]
fn regress_refuses_damaged_or_incomparable_outputs() {
    let rm = |o: &Path| o.join("risk_map.json");
    let sm = |o: &Path| o.join("summary.json");
    expect_regress("r-same", |_| {}, 0, "no significant change");
    expect_regress(
        "r-count",
        |o| edit(&rm(o), |v| v["thrust_levels"][0]["risks"]["collision"]["count"] = 999.into()),
        2,
        "thrust_levels[0].risks.collision.count`: 999 > n",
    );
    expect_regress(
        "r-cell-count",
        |o| edit(&rm(o), |v| v["thrust_levels"][1]["cells"][0]["risks"]["any"]["count"] = 100.into()),
        2,
        "cells[0].risks.any.count",
    );
    expect_regress(
        "r-cell-deleted",
        |o| edit(&rm(o), |v| v["thrust_levels"][0]["cells"].as_array_mut().unwrap().truncate(1)),
        2,
        "risk_map.json thrust_levels[0].cells`: 1 cells, the axes give 2",
    );
    expect_regress(
        "r-margin-deleted",
        |o| {
            edit(&sm(o), |v| {
                v["thrust_levels"][0]["margins"].as_object_mut().unwrap().remove("distance_min_m");
            })
        },
        2,
        "thrust_levels[0].margins`: the two sides hold different margins",
    );
    expect_regress(
        "r-utf8-hash",
        |o| {
            for f in [rm(o), sm(o)] {
                edit(&f, |v| v["campaign"]["hash"] = "xéééééééééééééééééééé".into());
            }
        },
        2,
        "(hash xééééééééééé)",
    );
    expect_regress(
        "r-n-over-runs",
        |o| edit(&rm(o), |v| v["thrust_levels"][0]["n"] = 1000.into()),
        2,
        "thrust_levels[0].n`",
    );
    expect_regress(
        "r-huge-counts",
        |o| {
            edit(&rm(o), |v| {
                let l = &mut v["thrust_levels"][0];
                l["runs"] = 10_000_000_000_000_000_000u64.into();
                l["n"] = 10_000_000_000_000_000_000u64.into();
                l["risks"]["any"]["count"] = 9_000_000_000_000_000_000u64.into();
            })
        },
        2,
        "≤ 10000000",
    );
    expect_regress(
        "r-trailing",
        |o| std::fs::write(rm(o), std::fs::read_to_string(rm(o)).unwrap() + "\n{}").unwrap(),
        2,
        "trailing content",
    );
    expect_regress(
        "r-symlink",
        |o| {
            std::fs::rename(rm(o), o.join("real.json")).unwrap();
            std::os::unix::fs::symlink(o.join("real.json"), rm(o)).unwrap();
        },
        2,
        "not a regular file",
    );
    expect_regress("r-missing-summary", |o| std::fs::remove_file(sm(o)).unwrap(), 2, "summary.json: missing");
    expect_regress(
        "r-edges-reversed",
        |o| edit(&rm(o), |v| v["axes"][0]["edges"] = serde_json::json!([1.0, 0.5, 0.0])),
        2,
        "axes[0].edges",
    );
    expect_regress(
        "r-schema",
        |o| {
            for f in [rm(o), sm(o)] {
                edit(&f, |v| v["schema_version"] = 99.into());
            }
        },
        2,
        "schema versions differ",
    );
    expect_regress(
        "r-summary-level-deleted",
        |o| edit(&sm(o), |v| v["thrust_levels"].as_array_mut().unwrap().truncate(1)),
        2,
        "summary.json thrust_levels",
    );
    expect_regress(
        "r-margin-inf-text",
        |o| {
            let t = std::fs::read_to_string(sm(o)).unwrap();
            let t = t.replacen("\"p50\": ", "\"p50\": 1e999, \"x\": ", 1);
            std::fs::write(sm(o), t).unwrap();
        },
        2,
        "number out of range",
    );
    expect_regress("r-array", |o| std::fs::write(rm(o), "[]").unwrap(), 2, "risk_map.json:");
}

#[test]
fn regress_json_io_error_is_exit_4_and_closed_stdout_keeps_the_file() {
    let (_, out) = copy("r-json");
    let mut a = regress(&out);
    a.extend(["--json".into(), "/nonexistent/x.json".into()]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let t = expect(&a, &out, 4, "/nonexistent");
    assert!(!t.contains("no significant change"), "{t}");
    // stdout closed at once: the JSON is still written, and no panic.
    let json = out.join("r.json");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_tcs"));
    cmd.args(regress(&out)).arg("--json").arg(&json).stdout(std::process::Stdio::piped());
    let mut child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
    let v: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["campaign"], "hz");
}

#[test]
fn report_refuses_damaged_maps_and_timeseries() {
    let rm = |o: &Path| o.join("risk_map.json");
    let cases: Vec<Case> = vec![
        (
            "p-cell-index",
            Box::new(move |o: &Path| {
                edit(&rm(o), |v| v["thrust_levels"][0]["cells"][1]["index"] = serde_json::json!([7]))
            }),
            "cells[1].index`: [7] is not a cell",
        ),
        (
            "p-edges-one",
            Box::new(move |o: &Path| edit(&rm(o), |v| v["axes"][0]["edges"] = serde_json::json!([0.0]))),
            "axes[0].edges",
        ),
        (
            "p-edges-span",
            Box::new(move |o: &Path| edit(&rm(o), |v| v["axes"][0]["edges"] = serde_json::json!([-1e308, 0.0, 1e308]))),
            "finite span",
        ),
        ("p-array", Box::new(move |o: &Path| std::fs::write(rm(o), "[]").unwrap()), "not a JSON object"),
        // Read with the writer's types: a field missing or of the wrong type
        // is named (it was drawn as a zero when the report read untyped JSON).
        (
            "p-missing-field",
            Box::new(move |o: &Path| {
                edit(&rm(o), |v| {
                    v["thrust_levels"][0].as_object_mut().unwrap().remove("n");
                })
            }),
            "field `thrust_levels[0]`: missing field `n`",
        ),
        (
            "p-mistyped-summary",
            Box::new(move |o: &Path| edit(&o.join("summary.json"), |v| v["campaign"]["seed"] = serde_json::json!("7"))),
            "summary.json:",
        ),
        (
            "p-mistyped-record",
            Box::new(move |o: &Path| {
                let j = o.join("runs.jsonl");
                let text = std::fs::read_to_string(&j).unwrap();
                let mut lines: Vec<String> = text.lines().map(String::from).collect();
                let mut r: Value = serde_json::from_str(&lines[0]).unwrap();
                r["thrust_n"] = serde_json::json!("strong");
                lines[0] = r.to_string();
                std::fs::write(&j, lines.join("\n") + "\n").unwrap();
            }),
            "runs.jsonl:1: not a run record (field `thrust_n`)",
        ),
        ("p-garbage", Box::new(move |o: &Path| std::fs::write(rm(o), "{\"x\": ").unwrap()), "risk_map.json:1:"),
        (
            "p-three-axes",
            Box::new(move |o: &Path| {
                edit(&rm(o), |v| {
                    let a = v["axes"][0].clone();
                    v["axes"] = serde_json::json!([a.clone(), a.clone(), a]);
                })
            }),
            "at most two axes",
        ),
        (
            "p-report-link",
            Box::new(|o: &Path| {
                std::fs::write(o.join("victim.txt"), "keep").unwrap();
                std::os::unix::fs::symlink(o.join("victim.txt"), o.join("report.html")).unwrap();
            }),
            "report.html: is a symbolic link",
        ),
        (
            "p-figures-link",
            Box::new(|o: &Path| {
                std::fs::create_dir_all(o.join("elsewhere")).unwrap();
                std::os::unix::fs::symlink(o.join("elsewhere"), o.join("figures")).unwrap();
            }),
            "figures: is a symbolic link",
        ),
    ];
    for (name, mutate, fragment) in cases {
        let (_, out) = copy(name);
        mutate(&out);
        expect(&["report", &s(&out)], &out, 2, fragment);
        if name == "p-report-link" {
            assert_eq!(std::fs::read_to_string(out.join("victim.txt")).unwrap(), "keep");
        }
        if name == "p-figures-link" {
            assert_eq!(std::fs::read_dir(out.join("elsewhere")).unwrap().count(), 0);
        }
    }
}

/// Margins spanning more than f64::MAX: drawn (huge values left out of the
/// axis), no hang, exit 0. Without its campaign.json (the thresholds that
/// tie each margin to its performance value are then unknown, and no
/// overlay is rerun), so that the drawing code meets them: with it, such a
/// journal is refused as edited.
#[test]
fn report_on_margins_beyond_f64_max_span_ends() {
    let (_, out) = copy("p-huge-margins");
    std::fs::remove_file(out.join("campaign.json")).unwrap();
    let t = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let mut lines: Vec<String> = t.lines().map(String::from).collect();
    for (i, l) in lines.iter_mut().enumerate() {
        let mut v: Value = serde_json::from_str(l).unwrap();
        if !v["margins"].is_null() {
            // (The slack depth may be negative, "never short"; a distance
            // may not, and is refused as edited.)
            v["margins"]["tether_slack_depth_max_m"] = if i % 2 == 0 { 1.7e308 } else { -1.7e308 }.into();
        }
        *l = common::reseal(&v);
    }
    std::fs::write(out.join("runs.jsonl"), lines.join("\n") + "\n").unwrap();
    expect(&["report", &s(&out)], &out, 0, "report.html");
}

/// A risk map's values reach the figures' file names (thrust levels,
/// risk names): a thrust of 1e308 printed in full was a 300-byte name the
/// file system refused (exit 4, found by `hostile_props`), and a risk
/// named with a path must not leave `figures/`. The report completes, and
/// every file it writes lies in `figures/` with a name under 100 bytes.
#[test]
fn report_file_names_from_hostile_values_stay_short_and_inside() {
    let (_, out) = copy("p-hostile-names");
    edit(&out.join("risk_map.json"), |v| {
        v["thrust_levels"][0]["thrust_n"] = 1e308.into();
        v["thrust_levels"][1]["thrust_n"] = 1e-300.into();
        v["risk_names"][0] = "../../escaped/x".into();
    });
    let (code, text) = run(&["report", &s(&out)], &out);
    assert!(code == Some(0) || code == Some(2), "{code:?}: {text}");
    assert!(!text.contains("too long"), "{text}");
    assert!(!out.parent().unwrap().join("escaped").exists() && !out.join("escaped").exists());
    if let Ok(rd) = std::fs::read_dir(out.join("figures")) {
        for e in rd {
            let n = e.unwrap().file_name();
            assert!(n.len() < 100, "{n:?}");
        }
    }
}

fn simulate_fixture(name: &str) -> PathBuf {
    let d = common::tmpdir(name);
    std::fs::write(d.join("s.json"), r#"{"duration_s": 20}"#).unwrap();
    let out = d.join("o");
    let (c, t) = run(&["simulate", &s(&d.join("s.json")), "--out", &s(&out), "--sample-every", "1"], &d);
    assert_eq!(c, Some(0), "{t}");
    out
}

#[test]
fn report_refuses_partial_simulation_outputs() {
    let ts = |o: &Path| o.join("timeseries.csv");
    let cases: Vec<Case> = vec![
        (
            "t-truncated",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                std::fs::write(ts(o), &t[..t.len() - 25]).unwrap();
            }),
            "the last line is cut",
        ),
        // Cut at a line end, the header alone, a row out of time order: drawn
        // as if the run ended there (found by the second hunt).
        (
            "t-cut-at-a-line-end",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                let keep: Vec<&str> = t.lines().take(11).collect();
                std::fs::write(ts(o), keep.join("\n") + "\n").unwrap();
            }),
            "it ends at 9 s, the run at 20 s (metrics.json): cut short",
        ),
        (
            "t-header-alone",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                std::fs::write(ts(o), t.lines().next().unwrap().to_string() + "\n").unwrap();
            }),
            "timeseries.csv: no rows",
        ),
        (
            "t-out-of-order",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                std::fs::write(ts(o), t.replacen("\n5,", "\n1e308,", 1)).unwrap();
            }),
            "line 8: t_s = 6 does not follow the row before",
        ),
        (
            "t-short-row",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                std::fs::write(ts(o), t + "1,2,3\n").unwrap();
            }),
            "timeseries.csv:23: 3 values, the header has 26",
        ),
        (
            "t-bad-number",
            Box::new(move |o: &Path| {
                let t = std::fs::read_to_string(ts(o)).unwrap();
                std::fs::write(ts(o), t.replacen("\n0,", "\nzero,", 1)).unwrap();
            }),
            "column t_s: `zero` is not a number",
        ),
        (
            "t-header",
            Box::new(move |o: &Path| std::fs::write(ts(o), "a,b\n1,2\n").unwrap()),
            "not the header tcs writes",
        ),
        (
            "t-no-metrics",
            Box::new(|o: &Path| std::fs::remove_file(o.join("metrics.json")).unwrap()),
            "metrics.json: missing",
        ),
    ];
    for (name, mutate, fragment) in cases {
        let out = simulate_fixture(name);
        mutate(&out);
        expect(&["report", &s(&out)], &out, 2, fragment);
    }
}

#[test]
fn simulate_never_writes_through_a_link() {
    let d = common::tmpdir("sim-link");
    std::fs::write(d.join("s.json"), r#"{"duration_s": 5}"#).unwrap();
    std::fs::write(d.join("victim.txt"), "keep").unwrap();
    for name in ["metrics.json", "timeseries.csv", "scenario.json"] {
        let out = d.join(format!("o-{name}"));
        std::fs::create_dir_all(&out).unwrap();
        std::os::unix::fs::symlink(d.join("victim.txt"), out.join(name)).unwrap();
        expect(&["simulate", &s(&d.join("s.json")), "--out", &s(&out)], &d, 2, &format!("{name}: is a symbolic link"));
        assert_eq!(std::fs::read_to_string(d.join("victim.txt")).unwrap(), "keep");
    }
}

fn run_args(f: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> =
        ["campaign", "run", &s(f), "--out", &s(out), "--quiet"].iter().map(|x| x.to_string()).collect();
    a.extend(extra.iter().map(|x| x.to_string()));
    a
}

fn expect_run(f: &Path, out: &Path, extra: &[&str], code: i32, fragment: &str) -> String {
    let a = run_args(f, out, extra);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect(&a, out.parent().unwrap(), code, fragment)
}

#[test]
fn campaign_run_refuses_planted_links_and_foreign_journals() {
    // A link at a fixed temporary name of old versions: never touched.
    let (f, out) = copy("l-tmp");
    std::fs::write(out.parent().unwrap().join("victim.txt"), "keep").unwrap();
    for n in ["manifest.tmp", "runs.jsonl.tmp", "risk_map.tmp", "summary.tmp"] {
        std::os::unix::fs::symlink(out.parent().unwrap().join("victim.txt"), out.join(n)).unwrap();
    }
    expect_run(&f, &out, &[], 0, "");
    assert_eq!(std::fs::read_to_string(out.parent().unwrap().join("victim.txt")).unwrap(), "keep");

    for (i, name) in
        ["manifest.json", "risk_map.json", "summary.json", "campaign.json", "samples.jsonl"].iter().enumerate()
    {
        let (f, out) = copy(&format!("l-final-{i}"));
        let victim = out.parent().unwrap().join("victim.txt");
        std::fs::write(&victim, "keep").unwrap();
        let _ = std::fs::remove_file(out.join(name));
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
        expect_run(&f, &out, &[], 2, &format!("{name}: is a symbolic link"));
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    }

    // A dangling runs.jsonl: the journal is not put where it points.
    let d = common::tmpdir("l-dangling");
    let f = d.join("c.json");
    std::fs::write(&f, CAMPAIGN).unwrap();
    let out = d.join("o");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink(d.join("elsewhere.jsonl"), out.join("runs.jsonl")).unwrap();
    expect_run(&f, &out, &[], 2, "runs.jsonl: is a symbolic link");
    assert!(!d.join("elsewhere.jsonl").exists());

    // A journal of another seed under this campaign's manifest.
    let (f, out) = copy("l-foreign");
    let other = out.parent().unwrap().join("other");
    let f2 = out.parent().unwrap().join("c2.json");
    std::fs::write(&f2, CAMPAIGN.replace("\"seed\": 5", "\"seed\": 6")).unwrap();
    expect_run(&f2, &other, &[], 0, "");
    std::fs::copy(other.join("runs.jsonl"), out.join("runs.jsonl")).unwrap();
    edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
    expect_run(&f, &out, &["--resume"], 2, "field `campaign_hash` of run 0 is not what campaign `hz`");
    // With the hash rewritten to this campaign's, the draws still give it away.
    let hash = serde_json::from_str::<Value>(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap()
        ["campaign_hash"]
        .as_str()
        .unwrap()
        .to_string();
    let forged: String = std::fs::read_to_string(out.join("runs.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            v["campaign_hash"] = hash.clone().into();
            common::reseal(&v) + "\n"
        })
        .collect();
    std::fs::write(out.join("runs.jsonl"), forged).unwrap();
    expect_run(&f, &out, &["--resume"], 2, "field `values` of run 0 is not what campaign `hz`");
    // Complete, not resumed: reported again only after the same check.
    edit(&out.join("manifest.json"), |v| v["complete"] = true.into());
    expect_run(&f, &out, &[], 2, "another campaign or seed");

    // Index outside the campaign.
    let (f, out) = copy("l-index");
    let mut t = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let mut v: Value = serde_json::from_str(t.lines().next().unwrap()).unwrap();
    v["index"] = 99.into();
    t.push_str(&(common::reseal(&v) + "\n"));
    std::fs::write(out.join("runs.jsonl"), t).unwrap();
    edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
    expect_run(&f, &out, &["--resume"], 2, "run index 99 is outside this campaign's 0..12");

    // A damaged manifest.
    let (f, out) = copy("l-manifest");
    std::fs::write(out.join("manifest.json"), "{\"schema_version\": ").unwrap();
    expect_run(&f, &out, &[], 2, "not a tcs manifest");

    // The progress count comes from the journal: 3 of 12 are there.
    let (f, out) = copy("l-count");
    let t = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let three: String = t.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(out.join("runs.jsonl"), three).unwrap();
    edit(&out.join("manifest.json"), |v| {
        v["complete"] = false.into();
        v["runs_done"] = 0.into();
    });
    expect_run(&f, &out, &[], 2, "already holds 3 of 12 runs");
    // and --resume finishes it to the same bytes as the fixture.
    expect_run(&f, &out, &["--resume"], 0, "");
    assert_eq!(std::fs::read(out.join("runs.jsonl")).unwrap(), std::fs::read(fixture().1.join("runs.jsonl")).unwrap());
}

#[test]
fn a_locked_folder_names_the_holder() {
    let (f, out) = copy("lock");
    let _held = tcs_io::fsio::DirLock::acquire(&out).unwrap();
    let t = expect_run(&f, &out, &[], 4, &format!("in use by another tcs process (pid {})", std::process::id()));
    assert!(t.contains(".tcs.lock"), "{t}");
    let (c, _) = run(&["campaign", "merge", &s(&out), "--out", &s(&out)], &out);
    assert_eq!(c, Some(4));
}

#[test]
fn merge_refuses_foreign_and_damaged_shards_and_never_leaves_a_complete_manifest() {
    let d = common::tmpdir("m-shards");
    let f = d.join("c.json");
    std::fs::write(&f, CAMPAIGN).unwrap();
    let sh = d.join("sh");
    for k in 1..=2 {
        let a = run_args(&f, &sh, &["--shard", &format!("{k}/2")]);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        expect(&a, &d, 0, "");
    }
    // Into one of its own shards: refused, the shard left as it was (it had
    // become the whole campaign, no longer mergeable or resumable; found by
    // the second hostile-input hunt).
    let shard1 = sh.join("shard-1-of-2");
    let before = std::fs::read(shard1.join("runs.jsonl")).unwrap();
    expect(&["campaign", "merge", &s(&sh), "--out", &s(&shard1)], &d, 2, "is the shard folder");
    assert_eq!(std::fs::read(shard1.join("runs.jsonl")).unwrap(), before);
    let merged = d.join("merged");
    expect(&["campaign", "merge", &s(&sh), "--out", &s(&merged)], &d, 0, "every index once");
    assert_eq!(
        std::fs::read(merged.join("runs.jsonl")).unwrap(),
        std::fs::read(fixture().1.join("runs.jsonl")).unwrap()
    );

    // A damaged line in a shard.
    let bad = d.join("bad");
    std::fs::create_dir_all(bad.join("shard-1-of-2")).unwrap();
    for k in 1..=2 {
        let from = sh.join(format!("shard-{k}-of-2"));
        let to = bad.join(format!("shard-{k}-of-2"));
        std::fs::create_dir_all(&to).unwrap();
        for n in ["manifest.json", "campaign.json", "runs.jsonl"] {
            std::fs::copy(from.join(n), to.join(n)).unwrap();
        }
    }
    let j = bad.join("shard-2-of-2/runs.jsonl");
    let good = std::fs::read_to_string(&j).unwrap();
    // A complete manifest always comes with its risk map: a failing merge
    // leaves the previous complete output as it was, or no manifest.
    let consistent = |dir: &Path| {
        if let Ok(t) = std::fs::read_to_string(dir.join("manifest.json")) {
            assert!(!t.contains("\"complete\": true") || dir.join("risk_map.json").is_file(), "{t}");
        }
    };
    for line in ["{\"index\": \"x\"}", "{}", "{\"index\": 3}", "{\"index\": 3, \"garbage\": 1}"] {
        std::fs::write(&j, format!("{good}{line}\n")).unwrap();
        expect(&["campaign", "merge", &s(&bad), "--out", &s(&d.join("m-bad"))], &d, 2, "not a run record");
        consistent(&d.join("m-bad"));
        expect(&["campaign", "merge", &s(&bad), "--out", &s(&merged)], &d, 2, "not a run record");
        consistent(&merged);
    }

    // Missing indices after a complete merge: the manifest goes.
    expect(&["campaign", "merge", &s(&sh), "--out", &s(&merged)], &d, 0, "every index once");
    expect(&["campaign", "merge", &s(&sh.join("shard-1-of-2")), "--out", &s(&merged)], &d, 2, "missing run indices");

    // A shard of another seed (its manifest says so).
    let f2 = d.join("c2.json");
    std::fs::write(&f2, CAMPAIGN.replace("\"seed\": 5", "\"seed\": 6")).unwrap();
    let other = d.join("other");
    let a = run_args(&f2, &other, &["--shard", "2/2"]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect(&a, &d, 0, "");
    expect(
        &["campaign", "merge", &s(&sh.join("shard-1-of-2")), &s(&other), "--out", &s(&d.join("m2"))],
        &d,
        2,
        "belongs to campaign `hz`",
    );
    // Another seed's journal under this campaign's manifest.
    let mixed = d.join("mixed");
    for k in 1..=2 {
        let to = mixed.join(format!("shard-{k}-of-2"));
        std::fs::create_dir_all(&to).unwrap();
        for n in ["manifest.json", "campaign.json", "runs.jsonl"] {
            std::fs::copy(sh.join(format!("shard-{k}-of-2")).join(n), to.join(n)).unwrap();
        }
    }
    std::fs::copy(other.join("shard-2-of-2/runs.jsonl"), mixed.join("shard-2-of-2/runs.jsonl")).unwrap();
    expect(&["campaign", "merge", &s(&mixed), "--out", &s(&d.join("m3"))], &d, 2, "another campaign or seed");
    // A merge output whose journal is a link.
    let m4 = d.join("m4");
    std::fs::create_dir_all(&m4).unwrap();
    std::os::unix::fs::symlink(d.join("victim"), m4.join("runs.jsonl")).unwrap();
    expect(&["campaign", "merge", &s(&sh), "--out", &s(&m4)], &d, 2, "runs.jsonl: is a symbolic link");
    assert!(!d.join("victim").exists());
}

#[test]
fn failures_are_never_silent() {
    let d = common::tmpdir("fail");
    let f = d.join("c.json");
    std::fs::write(
        &f,
        r#"{"name": "allfail", "seed": 1, "samples": 3, "thrust_n": [0.5],
            "base": {"duration_s": 100, "tolerance": {"max_steps": 10}},
            "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}}}"#,
    )
    .unwrap();
    let out = d.join("o");
    let t = expect_run(&f, &out, &[], 5, "error: 3 of 3 runs failed (first indices: 0, 1, 2)");
    assert!(t.contains("--allow-failures"), "{t}");
    let t = expect_run(&f, &out, &["--allow-failures"], 0, "warning: 3 of 3 runs failed");
    assert!(!t.contains("exit 5"), "{t}");
    // Without --quiet the table is printed, and the failure said after it.
    let a = ["campaign", "run", &s(&f), "--out", &s(&out)];
    let (c, t) = run(&a, &d);
    assert_eq!(c, Some(5), "{t}");
    assert!(t.contains("3 of 3 runs failed"), "{t}");

    let e = d.join("e.json");
    std::fs::write(
        &e,
        r#"{"name": "efail", "thrust_n": [0.5], "base": {"duration_s": 100, "tolerance": {"max_steps": 10}},
            "axes": [{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1],
                      "scan_points": 2, "tolerance": 0.5}]}"#,
    )
    .unwrap();
    let a = ["envelope", &s(&e), "--out", &s(&d.join("eo")), "--quiet"];
    expect(&a, &d, 5, "2 scan points or rays failed (numerically");
    let a = ["envelope", &s(&e), "--out", &s(&d.join("eo")), "--quiet", "--allow-failures"];
    expect(&a, &d, 0, "warning: 2 scan points");
}

#[test]
fn inputs_must_be_small_regular_files() {
    let d = common::tmpdir("inputs");
    let big = d.join("big.json");
    let mut text = String::from("{\"name\": \"");
    text.push_str(&"x".repeat(17 * 1024 * 1024));
    text.push_str("\"}");
    std::fs::write(&big, text).unwrap();
    expect(&["simulate", &s(&big)], &d, 2, "larger than the limit of 16777216 bytes");
    expect(&["simulate", &s(&d)], &d, 2, "not a regular file");
    expect(&["simulate", "/dev/zero"], &d, 2, "/dev/zero: not a regular file");
    expect(&["campaign", "run", "/dev/zero", "--out", &s(&d.join("o"))], &d, 2, "/dev/zero: not a regular file");
    expect(&["envelope", "/dev/urandom", "--out", &s(&d.join("o"))], &d, 2, "not a regular file");
    expect(&["simulate", &s(&d.join("missing.json"))], &d, 2, "cannot read");
    let fifo = d.join("fifo.json");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    expect(&["simulate", &s(&fifo)], &d, 2, "fifo.json: not a regular file");
    let bin = d.join("bin.json");
    std::fs::write(&bin, [0xff, 0xfe, 0x7b, 0x7d]).unwrap();
    expect(&["simulate", &s(&bin)], &d, 2, "not UTF-8");
}

#[test]
fn slurm_script_quotes_paths_and_refuses_line_breaks() {
    let d = common::tmpdir("slurm q");
    let f = d.join("c.json");
    std::fs::write(&f, CAMPAIGN).unwrap();
    let out = d.join("out dir 'x'");
    expect(&["campaign", "slurm", &s(&f), "--shards", "2", "--out", &s(&out)], &d, 0, "hz.sbatch");
    let script = std::fs::read_to_string(out.join("hz.sbatch")).unwrap();
    let canon = s(&out.canonicalize().unwrap());
    let quoted = format!("'{}'", canon.replace('\'', "'\\''"));
    assert!(script.contains(&format!("--out {quoted} --threads")), "{script}");
    assert!(script.contains(&format!("#SBATCH --output=\"{canon}/slurm-%A_%a.log\"")), "{script}");
    assert_eq!(script.lines().filter(|l| !l.starts_with('#')).count(), 2, "{script}");
    let bad = d.join("a\nb");
    expect(&["campaign", "slurm", &s(&f), "--shards", "2", "--out", &s(&bad)], &d, 2, "line break");
}

/// `tcs bench` used to exit 0 after printing an accuracy FAIL.
#[test]
fn bench_accuracy_fail_is_exit_5() {
    let d = common::tmpdir("bench-fail");
    // S1 with RODAS5P at rtol 1e-3 completes and breaks the accuracy
    // contract: a tether slack risk at 562.9 s that the tight run does not
    // have. (S2 at 1e-4, 374 bridle slack episodes too many, said the
    // same in twice the time.)
    let t = expect(&["bench", "--scenario", "s1", "--method", "rodas5p", "--rtol", "1e-3"], &d, 5, "accuracy FAIL");
    assert!(t.contains("error: accuracy contract FAILED for 1: S1"), "{t}");
    assert!(t.contains("FAIL risks.tether_slack: Some("), "{t}");
}

/// `tcs bench --verdicts`: a campaign beyond the verdict check's limit, or
/// a bad file, is exit 2 before any scenario is timed; a small campaign is
/// checked run by run (12 runs of 20 s, each at the default and tight).
#[test]
fn bench_verdicts_checks_a_campaign_and_refuses_a_huge_one() {
    let d = common::tmpdir("bench-verdicts");
    let big = d.join("big.json");
    std::fs::write(&big, CAMPAIGN.replace(r#""samples": 6"#, r#""samples": 100000"#)).unwrap();
    let t = expect(&["bench", "--quick", "--scenario", "s1", "--verdicts", &s(&big)], &d, 2, "at most 100000");
    assert!(!t.contains("S1 Case 1"), "refused before timing: {t}");
    let t = expect(&["bench", "--quick", "--scenario", "s1", "--verdicts", &s(&d)], &d, 2, "not a regular file");
    assert!(!t.contains("S1 Case 1"), "{t}");
    let small = d.join("small.json");
    std::fs::write(&small, CAMPAIGN).unwrap();
    let t = expect(
        &["bench", "--quick", "--scenario", "s1", "--method", "rodas5p", "--verdicts", &s(&small)],
        &d,
        0,
        "verdicts of",
    );
    assert!(t.contains(": 12 runs,") && t.contains("0 violations"), "{t}");
}

/// `tcs ... | head -1`: a closed standard output ends the program quietly
/// (by SIGPIPE, as any Unix filter), never with a panic message.
#[test]
fn closed_stdout_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let (file, _) = fixture();
    let d = common::tmpdir("pipe");
    std::fs::write(d.join("s.json"), r#"{"duration_s": 5}"#).unwrap();
    let runs: [Vec<String>; 3] = [
        vec!["simulate".into(), s(&d.join("s.json")), "--json".into()],
        vec!["campaign".into(), "run".into(), s(file), "--out".into(), s(&d.join("o"))],
        vec!["--help".into()],
    ];
    for args in runs {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tcs"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!e.contains("panicked") && !e.contains("Broken pipe"), "{args:?}: {e}");
        assert!(o.status.success() || o.status.signal() == Some(13), "{args:?}: {:?} {e}", o.status);
    }
}

/// A hand-edited hash with multi-byte characters used to be sliced by
/// bytes (a panic in regress, --resume and merge).
#[test]
fn multibyte_hashes_are_named_not_sliced() {
    let (f, out) = copy("utf8-resume");
    edit(&out.join("manifest.json"), |v| v["campaign_hash"] = "xéééééééééééééééééééé".into());
    expect_run(&f, &out, &["--resume"], 2, "(hash xééééééééééé, seed 5, all its runs), not `hz`");
    let m = out.parent().unwrap().join("m");
    // One folder whose manifest disagrees with its own campaign.json is
    // named once, as damaged (it was "O belongs to campaign … of O").
    let e = expect(
        &["campaign", "merge", &s(&out), "--out", &s(&m)],
        &out,
        2,
        "manifest.json names campaign `hz` (hash xééééééééééé, seed 5) but its campaign.json is `hz`",
    );
    assert_eq!(e.matches(&s(&out)).count(), 1, "{e}");
}

/// Found by a hostile-input hunt after the corpus: a full device on stdout
/// (`> /dev/full`) is an I/O error, exit 4, not a panic; `regress --json`
/// onto a file of a compared folder is refused (it would destroy the
/// baseline); `report` refuses a folder whose files belong to two
/// campaigns; an envelope with only a probabilistic part reports, and one
/// with nothing to compute is refused; an orbit inside the Earth is bad
/// input.
#[test]
fn found_by_the_hunt() {
    let (file, out) = fixture();
    let d = common::tmpdir("hunt");
    // /dev/full.
    std::fs::write(d.join("s.json"), r#"{"duration_s": 5}"#).unwrap();
    let full = std::fs::File::create("/dev/full").unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["simulate", &s(&d.join("s.json"))])
        .stdout(full)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{e}");
    assert!(e.contains("No space left on device") && !e.contains("panicked"), "{e}");
    // regress --json onto its own baseline.
    let rm = out.join("risk_map.json");
    let before = std::fs::read(&rm).unwrap();
    expect(
        &["regress", "--baseline", &s(out), "--current", &s(out), "--json", &s(&rm)],
        &d,
        2,
        "an input of this comparison",
    );
    assert_eq!(std::fs::read(&rm).unwrap(), before);
    // A folder that mixes two campaigns.
    let other = d.join("other.json");
    std::fs::write(&other, std::fs::read_to_string(file).unwrap().replace("\"seed\": 5", "\"seed\": 6")).unwrap();
    let o2 = d.join("o2");
    expect(&["campaign", "run", &s(&other), "--out", &s(&o2), "--quiet"], &d, 0, "");
    let mixed = d.join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    for f in ["summary.json", "manifest.json", "runs.jsonl", "campaign.json"] {
        std::fs::copy(out.join(f), mixed.join(f)).unwrap();
    }
    std::fs::copy(o2.join("risk_map.json"), mixed.join("risk_map.json")).unwrap();
    expect(&["report", &s(&mixed)], &d, 2, "not one tcs output folder");
    // Envelopes: probabilistic only, and nothing at all.
    let prob = d.join("prob.json");
    std::fs::write(
        &prob,
        r#"{"name": "p", "thrust_n": [0.5], "base": {"duration_s": 5}, "probabilistic": {"campaign": {"name": "pp", "seed": 1,
            "samples": 3, "thrust_n": [0.5], "base": {"duration_s": 5}, "dispersions": {"deviation.rel_velocity_m_s.y": {"fixed": 0.1}}},
            "scales": [0, 1], "target": 0.5}}"#,
    )
    .unwrap();
    expect(&["envelope", &s(&prob), "--out", &s(&d.join("eo")), "--quiet"], &d, 0, "");
    expect(&["report", &s(&d.join("eo"))], &d, 0, "report.html");
    let empty = d.join("empty.json");
    std::fs::write(&empty, r#"{"name": "e", "thrust_n": [0.5], "axes": []}"#).unwrap();
    expect(&["envelope", &s(&empty), "--out", &s(&d.join("ee")), "--quiet"], &d, 2, "nothing to compute");
    // An orbit inside the Earth is bad input, not a numerical failure.
    std::fs::write(d.join("a0.json"), r#"{"duration_s": 10, "params": {"a0_m": 1}}"#).unwrap();
    expect(&["simulate", &s(&d.join("a0.json"))], &d, 2, "params.a0_m");
}

/// `campaign rank --out` naming one of the folder's own files (found by the
/// hostile-input hunt of 2026-12-18: it replaced runs.jsonl with rank.json,
/// after which every reader failed on line 1) is refused, the file untouched.
#[test]
fn rank_never_writes_over_the_folders_own_files() {
    let (_, out) = copy("hostile-rank-out");
    let d = out.parent().unwrap();
    for name in ["runs.jsonl", "manifest.json", "campaign.json", "risk_map.json", "summary.json"] {
        let target = out.join(name);
        let before = std::fs::read(&target).unwrap();
        expect(&["campaign", "rank", &s(&out), "--out", &s(&target)], d, 2, "would overwrite the folder's");
        assert_eq!(std::fs::read(&target).unwrap(), before, "{name} changed");
    }
    expect(&["campaign", "rank", &s(&out)], d, 0, "Spearman");
    assert!(out.join("rank.json").is_file());
}

/// `simulate F --plot` without `--out` writes into reports/<stem>: a file
/// named `...json` has the stem `..`, which wrote the outputs next to
/// reports/ (found by the hunt); such a stem becomes reports/simulation.
#[test]
fn simulate_plot_folder_stays_inside_reports() {
    let d = common::tmpdir("hostile-plot-stem");
    std::fs::write(d.join("...json"), r#"{"duration_s": 3}"#).unwrap();
    expect(&["simulate", "...json", "--plot"], &d, 0, "reports/simulation/report.html");
    assert!(d.join("reports/simulation/metrics.json").is_file());
    for name in ["metrics.json", "timeseries.csv", "scenario.json", "report.html", "figures"] {
        assert!(!d.join(name).exists(), "{name} written outside reports/");
    }
}

/// A normal truncated to [38.4σ, 39σ] (std 0.001 m on [0.0384, 0.039] m):
/// every draw was NaN beyond 37.7σ, written as null, and the campaign could
/// then not read its own journal (found by the hunt). Now each draw lies
/// inside the interval, the runs complete, and the folder reads back.
#[test]
fn a_tail_beyond_37_sigma_is_sampled_and_its_journal_reads_back() {
    let d = common::tmpdir("hostile-far-tail");
    let f = d.join("tn.json");
    std::fs::write(
        &f,
        r#"{"name": "tn", "seed": 1, "samples": 12, "thrust_n": [0.5], "base": {"duration_s": 1},
  "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]},
    "deviation.tether_elongation_m": {"normal": {"mean": 0, "std": 0.001, "truncate": [0.0384, 0.039]}}}}"#,
    )
    .unwrap();
    let out = d.join("o");
    expect(&["campaign", "run", &s(&f), "--out", &s(&out), "--quiet"], &d, 0, "");
    let text = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let mut xs = Vec::new();
    for l in text.lines() {
        let r: Value = serde_json::from_str(l).unwrap();
        assert_eq!(r["status"], "ok", "{l}");
        let x = r["values"]["deviation.tether_elongation_m"].as_f64().unwrap_or(f64::NAN);
        assert!((0.0384..=0.039).contains(&x), "{l}");
        xs.push(x);
    }
    assert_eq!(xs.len(), 12);
    // Sampled in the tail, not collapsed onto a bound: the tail falls at
    // rate ≈ a/σ = 38 400 1/m, so the draws spread over ~1e-4 m above 0.0384.
    assert!(xs.iter().all(|x| *x < 0.0386), "{xs:?}");
    assert!(xs.iter().any(|x| *x > 0.038401), "{xs:?}");
    expect(&["campaign", "run", &s(&f), "--out", &s(&out), "--quiet", "--resume"], &d, 0, "");
    expect(&["campaign", "export", &s(&out), "--format", "csv"], &d, 0, "exported 12 runs");
}

/// A subset-simulation study of `risk` at 2 N over two inputs, runs of
/// 0.01 s (fast; tether slack is found there, collision never), in `d`.
fn tiny_rare_study(d: &Path, risk: &str) -> PathBuf {
    let f = d.join(format!("rare-{risk}.json"));
    let text = r#"{"name": "rs", "seed": 1, "thrust_n": [2], "base": {"duration_s": 0.01},
  "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0, "std": 0.2}},
                  "deviation.rel_velocity_m_s.x": {"uniform": [0, 0.1]}},
  "rare": {"risk": "RISK", "subset": {"samples_per_level": 20, "max_levels": 3}}}"#;
    std::fs::write(&f, text.replace("RISK", risk)).unwrap();
    f
}

/// A study journal whose `ok` record lacks its performance values (or
/// margins) made `rare --resume` panic (found by the hunt): it is a damaged
/// line, exit 2 naming the file and line.
#[test]
fn study_resume_refuses_an_ok_record_without_its_values() {
    let d = common::tmpdir("hostile-study-null");
    let f = tiny_rare_study(&d, "tether_slack");
    for (field, what) in [("performance", "an ok run without performance"), ("margins", "an ok run without margins")] {
        let out = d.join(format!("o-{field}"));
        expect(&["rare", &s(&f), "--out", &s(&out)], &d, 0, "");
        edit(&out.join("study.json"), |v| v["complete"] = Value::Bool(false));
        let journal = out.join("evaluations.jsonl");
        let text = std::fs::read_to_string(&journal).unwrap();
        let mut lines: Vec<String> = text.lines().take(20).map(String::from).collect();
        let k = lines.iter().position(|l| l.contains(r#""status":"ok""#)).expect("an ok run");
        let mut e: Value = serde_json::from_str(&lines[k]).unwrap();
        e["record"][field] = Value::Null;
        let study: Value = serde_json::from_slice(&common::read(&out.join("study.json"))).unwrap();
        lines[k] = common::reseal_with(study["study_hash"].as_str().unwrap(), &e);
        std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
        let fragment = format!("evaluations.jsonl:{}: not a study evaluation: {what}", k + 1);
        expect(&["rare", &s(&f), "--out", &s(&out), "--resume"], &d, 2, &fragment);
    }
}

/// A rare study in which no sample fails (P = 0, its CoV null, as the
/// README says) is a valid output: `tcs report` refused it ("invalid type:
/// null, expected f64", found by the hunt) and would have drawn its failure
/// level at a floor of 1e-300.
#[test]
fn report_draws_a_rare_study_that_found_no_failure() {
    let d = common::tmpdir("hostile-rare-zero");
    let f = tiny_rare_study(&d, "collision");
    let out = d.join("o");
    expect(&["rare", &s(&f), "--out", &s(&out)], &d, 0, "");
    let r: Value = serde_json::from_slice(&std::fs::read(out.join("rare.json")).unwrap()).unwrap();
    assert_eq!(r["results"][0]["probability"], 0.0, "{r}");
    assert!(r["results"][0]["cov"].is_null(), "{r}");
    expect(&["report", &s(&out)], &d, 0, "report.html");
    let svg = std::fs::read_to_string(out.join("figures/rare_levels.svg")).unwrap();
    assert!(!svg.contains("-300"), "the failure level drawn at 1e-300");
}

/// Solver counts beyond a signed 64-bit integer (what Parquet stores) are a
/// damaged record: `export --format parquet` gave exit 4 (an I/O error),
/// now exit 2 naming the journal line.
#[test]
fn export_refuses_counts_beyond_i64() {
    let (_, out) = copy("hostile-export-i64");
    let journal = out.join("runs.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut r: Value = serde_json::from_str(&lines[2]).unwrap();
    r["solver"]["steps"] = Value::from(u64::MAX);
    lines[2] = common::reseal(&r);
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    for format in ["parquet", "csv"] {
        let o = out.parent().unwrap().join(format!("t.{format}"));
        expect(
            &["campaign", "export", &s(&out), "--format", format, "--out", &s(&o)],
            out.parent().unwrap(),
            2,
            "runs.jsonl:3: not a run record: solver.steps = 18446744073709551615 is beyond any run",
        );
    }
}

/// An output folder that is itself a symbolic link is refused by every
/// writer (`simulate --out`, `campaign run`, `report`): `simulate` and
/// `campaign run` wrote through it (found by the hunt), while `rerun`
/// refused a link at its default folder. A link above the folder is
/// followed (the user's own path).
#[test]
fn an_output_folder_that_is_a_link_is_refused() {
    let d = common::tmpdir("hostile-out-link");
    std::fs::create_dir_all(d.join("real")).unwrap();
    std::os::unix::fs::symlink(d.join("real"), d.join("lnk")).unwrap();
    std::fs::write(d.join("s.json"), r#"{"duration_s": 3}"#).unwrap();
    let (f, _) = copy("hostile-out-link-c");
    let link = s(&d.join("lnk"));
    expect(&["simulate", "s.json", "--out", &link], &d, 2, "lnk: is a symbolic link");
    expect(&["campaign", "run", &s(&f), "--out", &link, "--quiet"], &d, 2, "lnk: is a symbolic link");
    assert_eq!(std::fs::read_dir(d.join("real")).unwrap().count(), 0, "written through the link");
    expect(&["simulate", "s.json", "--out", &format!("{link}/sub")], &d, 0, "");
    assert!(d.join("real/sub/metrics.json").is_file());
    std::os::unix::fs::symlink(d.join("real/sub"), d.join("lnk2")).unwrap();
    expect(&["report", &s(&d.join("lnk2"))], &d, 2, "lnk2: is a symbolic link");
    assert!(!d.join("real/sub/report.html").exists());
}

/// An envelope journals its probes (`probes.jsonl`): one stopped part way
/// (here: its journal cut to 5 lines and a torn sixth, as a kill leaves
/// it) loses nothing; run again into the folder, it replays those probes
/// and writes the same envelope.json byte for byte. Before, a killed
/// envelope left nothing but its lock (found by the hunt). A journal of
/// another envelope file, or damaged before its last line, is refused.
#[test]
fn a_stopped_envelope_resumes_from_its_probe_journal() {
    let d = common::tmpdir("hostile-env-journal");
    let f = d.join("e.json");
    let text = r#"{"name": "ej", "thrust_n": [0.5, 2], "base": {"duration_s": 30},
  "axes": [{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1],
            "scan_points": 5, "tolerance": 0.05}]}"#;
    std::fs::write(&f, text).unwrap();
    let (full, part) = (d.join("full"), d.join("part"));
    expect(&["envelope", &s(&f), "--out", &s(&full), "--quiet"], &d, 0, "");
    let journal = std::fs::read_to_string(full.join("probes.jsonl")).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    assert!(lines.len() >= 10, "{} probes", lines.len());
    std::fs::create_dir_all(&part).unwrap();
    let cut = lines[..5].join("\n") + "\n" + &lines[5][..20];
    std::fs::write(part.join("probes.jsonl"), cut).unwrap();
    expect(&["envelope", &s(&f), "--out", &s(&part)], &d, 0, "(5 of them replayed from");
    assert_eq!(common::read(&full.join("envelope.json")), common::read(&part.join("envelope.json")));
    let again = std::fs::read_to_string(part.join("probes.jsonl")).unwrap();
    assert_eq!(again.lines().count(), lines.len(), "the torn line dropped, every probe journaled once");

    // The probabilistic part's runs are journaled too (a killed envelope
    // had lost them all): cut to 7 runs and a torn eighth, it replays them.
    let pf = d.join("p.json");
    std::fs::write(
        &pf,
        r#"{"name": "ep", "thrust_n": [0.5], "base": {"duration_s": 30}, "axes": [],
  "probabilistic": {"campaign": {"name": "epc", "seed": 3, "samples": 6, "thrust_n": [0.5, 2], "base": {"duration_s": 30},
     "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0.0, "std": 0.5}}}},
   "scales": [0.5, 1.0], "target": 0.5}}"#,
    )
    .unwrap();
    let (pfull, ppart) = (d.join("pfull"), d.join("ppart"));
    expect(&["envelope", &s(&pf), "--out", &s(&pfull), "--quiet"], &d, 0, "");
    let pj = std::fs::read_to_string(pfull.join("probes.jsonl")).unwrap();
    let plines: Vec<&str> = pj.lines().collect();
    assert_eq!(plines.len(), 24, "2 scales × 2 thrust levels × 6 samples, one line each");
    assert!(plines.iter().all(|l| l.contains(r#""run":{"scale":"#)), "{}", plines[0]);
    std::fs::create_dir_all(&ppart).unwrap();
    std::fs::write(ppart.join("probes.jsonl"), plines[..7].join("\n") + "\n" + &plines[7][..20]).unwrap();
    expect(&["envelope", &s(&pf), "--out", &s(&ppart)], &d, 0, "(7 of them replayed from");
    assert_eq!(common::read(&pfull.join("envelope.json")), common::read(&ppart.join("envelope.json")));
    assert_eq!(std::fs::read_to_string(ppart.join("probes.jsonl")).unwrap().lines().count(), 24);

    // Another file's journal, and a damaged middle line.
    let other = d.join("other.json");
    std::fs::write(&other, text.replace("\"scan_points\": 5", "\"scan_points\": 6")).unwrap();
    let o = d.join("o");
    std::fs::create_dir_all(&o).unwrap();
    std::fs::copy(full.join("probes.jsonl"), o.join("probes.jsonl")).unwrap();
    expect(
        &["envelope", &s(&other), "--out", &s(&o), "--quiet"],
        &d,
        2,
        "probes.jsonl:1: a probe of another envelope file",
    );
    let m = d.join("m");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(m.join("probes.jsonl"), format!("{}\nnot json\n{}\n", lines[0], lines[1])).unwrap();
    expect(&["envelope", &s(&f), "--out", &s(&m), "--quiet"], &d, 2, "probes.jsonl:2: not an envelope probe");
    // A second line for one probe with another outcome (it replaced the
    // first and moved a boundary, #29 item 3); the same line twice is one.
    let mut other: Value = serde_json::from_str(lines[0]).unwrap();
    other["risks"] = Value::Null;
    other["failure"] = "planted".into();
    std::fs::write(m.join("probes.jsonl"), format!("{}\n{}\n{}\n", lines[0], lines[1], common::reseal(&other)))
        .unwrap();
    expect(
        &["envelope", &s(&f), "--out", &s(&m), "--quiet"],
        &d,
        2,
        "probes.jsonl:3: this probe is also an earlier line",
    );
    std::fs::write(m.join("probes.jsonl"), format!("{}\n{}\n{}\n", lines[0], lines[1], lines[0])).unwrap();
    expect(&["envelope", &s(&f), "--out", &s(&m), "--quiet"], &d, 0, "");
    // A probe's verdict edited by hand (and nothing else): its seal gives
    // it away, as the last line too (not dropped as a torn write).
    let mut flipped: Value = serde_json::from_str(lines[1]).unwrap();
    flipped.as_object_mut().unwrap().remove("check");
    flipped["risks"]["collision"] = if flipped["risks"]["collision"].is_null() { 1.0.into() } else { Value::Null };
    std::fs::write(m.join("probes.jsonl"), format!("{}\n{flipped}\n", lines[0])).unwrap();
    expect(
        &["envelope", &s(&f), "--out", &s(&m), "--quiet"],
        &d,
        2,
        "probes.jsonl:2: not an envelope probe: the line has no `check`",
    );
    // One endless line is refused without reading it all into memory.
    // (64 MiB + 1 of zeros: a sparse file, no newline.)
    std::fs::File::create(m.join("probes.jsonl")).unwrap().set_len((64 << 20) + 1).unwrap();
    expect(
        &["envelope", &s(&f), "--out", &s(&m), "--quiet"],
        &d,
        2,
        "probes.jsonl:1: a line longer than 67108864 bytes: not a tcs journal",
    );
}

/// One endless line planted at the end of runs.jsonl (64 MiB + 1 of zeros,
/// no newline) is refused by every reader of the journal, naming the line,
/// after reading at most 64 MiB: the campaign journal had been read line
/// by line without a bound, so such a file was read whole into memory
/// (found on review: the study's and the envelope's journals were bounded,
/// the campaign's was not). Every reader now goes through one bounded
/// reader (`fsio::JournalLines`).
#[test]
fn an_endless_journal_line_is_refused_by_every_reader() {
    let (f, out) = copy("hostile-endless-line");
    let journal = out.join("runs.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let n = text.lines().count() as u64;
    let len = std::fs::metadata(&journal).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&journal).unwrap().set_len(len + (64 << 20) + 1).unwrap();
    let d = out.parent().unwrap();
    let what = format!("runs.jsonl:{}: a line longer than 67108864 bytes: not a tcs journal", n + 1);
    expect(&["campaign", "run", &s(&f), "--out", &s(&out), "--resume", "--quiet"], d, 2, &what);
    expect(&["campaign", "export", &s(&out), "--format", "csv", "--out", &s(&d.join("t.csv"))], d, 2, &what);
    expect(&["campaign", "rank", &s(&out)], d, 2, &what);
    expect(&["report", &s(&out)], d, 2, &what);
    // Nothing computed is lost: the journal is as it was.
    assert_eq!(std::fs::metadata(&journal).unwrap().len(), len + (64 << 20) + 1);
    assert!(std::fs::read(&journal).unwrap().starts_with(text.as_bytes()));
}

/// `--out` at a folder of the user's (`cd proj && tcs campaign run x.json
/// --out .`) replaced their own summary.json or runs.csv, exit 0 (issue
/// "Reliability III", item 1): every writer refuses a non-empty folder that
/// is not its kind of tcs folder, exit 2, and leaves the user's file as it
/// was; a new or empty folder, or the writer's own, is used as before.
#[test]
fn no_writer_replaces_the_users_files() {
    let (file, _) = fixture();
    let d = common::tmpdir("hostile-user-folder");
    let user = |name: &str, file: &str| {
        let p = d.join(name);
        std::fs::create_dir_all(&p).unwrap();
        std::fs::write(p.join(file), "the user's own\n").unwrap();
        p
    };
    let kept = |p: &Path, file: &str| assert_eq!(std::fs::read_to_string(p.join(file)).unwrap(), "the user's own\n");
    // campaign run, a dry run, a merge: the user's summary.json / runs.csv stay.
    let p = user("proj", "summary.json");
    expect(&["campaign", "run", &s(file), "--out", &s(&p), "--quiet"], &d, 2, "not a tcs campaign folder");
    expect(&["campaign", "run", &s(file), "--out", &s(&p), "--dry-run"], &d, 2, "it holds `summary.json`");
    kept(&p, "summary.json");
    let q = user("proj-csv", "runs.csv");
    let shard = q.join("shard-1-of-1");
    expect(&["campaign", "run", &s(file), "--out", &s(&q), "--shard", "1/1", "--quiet"], &d, 0, "");
    assert!(shard.join("manifest.json").is_file());
    expect(&["campaign", "merge", &s(&q), "--out", &s(&q)], &d, 2, "it holds `runs.csv`");
    kept(&q, "runs.csv");
    // A folder holding only what a cluster run leaves (shard folders, the
    // job script, Slurm's logs) is merged into.
    std::fs::remove_file(q.join("runs.csv")).unwrap();
    std::fs::write(q.join("hz.sbatch"), "#!/bin/bash\n").unwrap();
    std::fs::write(q.join("slurm-17_0.log"), "").unwrap();
    expect(&["campaign", "merge", &s(&q), "--out", &s(&q)], &d, 0, "merged 1 shard folders");
    // The current folder, as `--out .`.
    let cwd = user("cwd", "risk_map.json");
    expect(&["campaign", "run", &s(file), "--out", ".", "--quiet"], &cwd, 2, "not a tcs campaign folder");
    kept(&cwd, "risk_map.json");
    // An envelope and a study.
    let env = d.join("e.json");
    std::fs::write(
        &env,
        r#"{"name": "e", "thrust_n": [2], "base": {"duration_s": 20},
            "axes": [{"name": "away", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "direction": -1,
                      "range": [0, 1], "scan_points": 2, "tolerance": 0.5}]}"#,
    )
    .unwrap();
    let e = user("env", "envelope.md");
    expect(&["envelope", &s(&env), "--out", &s(&e), "--quiet"], &d, 2, "not a tcs envelope folder");
    kept(&e, "envelope.md");
    let st = user("study", "rare.json");
    let f = tiny_rare_study(&d, "collision");
    expect(&["rare", &s(&f), "--out", &s(&st), "--quiet"], &d, 2, "not a tcs rare study folder");
    kept(&st, "rare.json");
    // An empty folder is used.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    expect(&["campaign", "run", &s(file), "--out", &s(&empty), "--quiet"], &d, 0, "");
}

/// A journal line must agree with itself and with its margins (#29 item
/// 3): `--resume` and `merge` refuse, exit 2 naming file:line, a line whose
/// risk time has no performance value past its threshold (a collision
/// added to a run that never came near), a consistent-looking edit of the
/// verdict that its margins do not give, status ok with a numerical
/// failure's end reason, a `first_risk` that is not the earliest, and a
/// second line for a run with other content. Before, the first was
/// counted on resume (P(collision) 0/4 → 1/4, exit 0).
#[test]
fn self_contradicting_records_are_damaged_lines() {
    let (_, base) = fixture();
    let text = std::fs::read_to_string(base.join("runs.jsonl")).unwrap();
    let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let k = lines.iter().position(|v| v["status"] == "ok" && v["risks"]["collision"].is_null()).unwrap();
    fn earliest(v: &Value) -> Value {
        let risks = v["risks"].as_object().unwrap();
        let first =
            risks.iter().filter_map(|(n, t)| t.as_f64().map(|t| (t, n.clone()))).min_by(|a, b| a.0.total_cmp(&b.0));
        first.map_or(Value::Null, |(_, n)| n.into())
    }
    let collision = |v: &mut Value| {
        v["risks"]["collision"] = 5.0.into();
        v["first_risk"] = earliest(v);
    };
    type Edit<'a> = Box<dyn Fn(&mut Value) + 'a>;
    let cases: Vec<(&str, Edit<'_>, &str)> = vec![
        ("rc-time", Box::new(collision), "risks.collision is a time but performance.collision"),
        (
            "rc-verdict",
            Box::new(move |v: &mut Value| {
                collision(v);
                v["performance"]["collision"] = 0.5.into();
            }),
            "performance.collision is not what its margins give",
        ),
        (
            "rc-status",
            Box::new(|v: &mut Value| v["end_reason"] = "numerical_failure".into()),
            "status ok with end_reason numerical_failure",
        ),
        (
            "rc-first",
            Box::new(|v: &mut Value| v["first_risk"] = "collision".into()),
            "first_risk is `collision` but the earliest risk time is",
        ),
    ];
    for (name, f, fragment) in cases {
        let (file, out) = copy(name);
        let mut edited = lines.clone();
        f(&mut edited[k]);
        // Sealed again: a deliberate edit, caught by the line's own logic.
        let body: String = edited.iter().map(|v| common::reseal(v) + "\n").collect();
        std::fs::write(out.join("runs.jsonl"), body).unwrap();
        edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
        let e = expect_run(&file, &out, &["--resume"], 2, fragment);
        assert!(e.contains(&format!("runs.jsonl:{}: ", k + 1)), "{name}: names the line: {e}");
        let merged = out.parent().unwrap().join("merged");
        expect(&["campaign", "merge", &s(&out), "--out", &s(&merged)], &out, 2, fragment);
        assert!(!merged.join("risk_map.json").exists(), "{name}: nothing merged");
    }
    // One margin no other field depends on, edited by hand and not sealed
    // again: every field agrees with every other, the seal does not
    // (#29 item 3's checksum), on resume, merge, export and report.
    let (file, out) = copy("rc-unsealed");
    let edited: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i != k {
                return l.to_string();
            }
            let t = lines[k]["margins"]["tether_slack_time_s"].as_f64().unwrap();
            let want = format!("\"tether_slack_time_s\":{}", serde_json::to_string(&t).unwrap());
            assert!(l.contains(&want), "{l}");
            l.replace(&want, &format!("\"tether_slack_time_s\":{}", t + 1.0))
        })
        .collect();
    std::fs::write(out.join("runs.jsonl"), edited.join("\n") + "\n").unwrap();
    let fragment = format!("runs.jsonl:{}: not a run record: the line's `check` does not match its content", k + 1);
    expect(&["campaign", "export", &s(&out), "--format", "csv", "--out", &s(&out.join("t.csv"))], &out, 2, &fragment);
    expect(&["report", &s(&out)], &out, 2, &format!("runs.jsonl:{}", k + 1));
    edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
    let e = expect_run(&file, &out, &["--resume"], 2, "edited after tcs wrote it");
    assert!(e.contains(&format!("runs.jsonl:{}: ", k + 1)), "names the line: {e}");
    let merged = out.parent().unwrap().join("merged");
    expect(&["campaign", "merge", &s(&out), "--out", &s(&merged)], &out, 2, "edited after tcs wrote it");
    // One run, two results.
    let (file, out) = copy("rc-twice");
    let mut again = lines[k].clone();
    again["solver"]["steps"] = (again["solver"]["steps"].as_u64().unwrap() + 1).into();
    std::fs::write(out.join("runs.jsonl"), format!("{text}{}\n", common::reseal(&again))).unwrap();
    edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
    let e = expect_run(&file, &out, &["--resume"], 2, "with other content: one run, two results");
    assert!(e.contains(&format!("runs.jsonl:{}: run {k} is also line {}", lines.len() + 1, k + 1)), "{e}");
    // The same line twice is one result (a journal may repeat a run).
    let (file, out) = copy("rc-repeat");
    std::fs::write(out.join("runs.jsonl"), format!("{text}{}\n", text.lines().nth(k).unwrap())).unwrap();
    edit(&out.join("manifest.json"), |v| v["complete"] = false.into());
    expect_run(&file, &out, &["--resume"], 0, "");
}

/// What the second hostile pass found (#29): every reader of a journal
/// now makes the checks resume and merge make, a journal's name in a
/// user's folder is not truncated as a torn write, `--dry-run` does not
/// replace a user's `samples.jsonl`, `regress --threads` is checked, and
/// a threshold set in the file and dispersed too is refused.
#[test]
fn found_by_the_second_hunt() {
    let (file, base) = fixture().clone();
    let text = std::fs::read_to_string(base.join("runs.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let parsed: Vec<Value> = lines.iter().map(|l| serde_json::from_str(l).unwrap()).collect();
    let readers = |out: &Path, fragment: &str| {
        let d = out.parent().unwrap();
        expect(&["campaign", "export", &s(out), "--format", "csv", "--out", &s(&d.join("t.csv"))], d, 2, fragment);
        expect(&["report", &s(out)], d, 2, fragment);
        expect(&["regress", "--baseline", &s(&base), "--current", &s(out), "--quiet"], d, 2, fragment);
        expect(&["campaign", "rerun", &s(out), "--index", "0", "--out", &s(&d.join("r"))], d, 2, fragment);
    };
    // A line of another seed's campaign, with its own valid seal.
    let d = common::tmpdir("hunt2-other");
    let f2 = d.join("c2.json");
    std::fs::write(&f2, CAMPAIGN.replace("\"seed\": 5", "\"seed\": 6")).unwrap();
    expect(&["campaign", "run", &s(&f2), "--out", &s(&d.join("b")), "--quiet"], &d, 0, "");
    let other = std::fs::read_to_string(d.join("b/runs.jsonl")).unwrap();
    let (_, out) = copy("hunt2-splice");
    let spliced: Vec<&str> =
        lines.iter().enumerate().map(|(i, l)| if i == 1 { other.lines().nth(1).unwrap() } else { l }).collect();
    std::fs::write(out.join("runs.jsonl"), spliced.join("\n") + "\n").unwrap();
    readers(&out, "runs.jsonl:2: field `campaign_hash` of run 1 is not what campaign `hz`");
    // Two results for one run (sealed again), and a tension past the
    // rupture load without the rupture (sealed again).
    let (_, out) = copy("hunt2-twice");
    let mut again = parsed[1].clone();
    again["margins"]["bridle_tension_max_n"] = 9.5.into();
    let body = format!("{}\n{}\n{}\n", lines[..2].join("\n"), common::reseal(&again), lines[2..].join("\n"));
    std::fs::write(out.join("runs.jsonl"), body).unwrap();
    readers(&out, "runs.jsonl:3: run 1 is also line 2, with other content");
    let (_, out) = copy("hunt2-tension");
    let mut torn = parsed[1].clone();
    torn["margins"]["tether_tension_max_n"] = 3000.0.into();
    let edited: Vec<String> =
        lines.iter().enumerate().map(|(i, l)| if i == 1 { common::reseal(&torn) } else { l.to_string() }).collect();
    std::fs::write(out.join("runs.jsonl"), edited.join("\n") + "\n").unwrap();
    readers(&out, "run 1: performance.rupture is not what its margins give");
    // The same line twice is one row, not two.
    let (_, out) = copy("hunt2-repeat");
    std::fs::write(out.join("runs.jsonl"), format!("{text}{}\n", lines[3])).unwrap();
    let csv = out.parent().unwrap().join("t.csv");
    expect(&["campaign", "export", &s(&out), "--format", "csv", "--out", &s(&csv)], &out, 0, "");
    assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 1 + lines.len(), "one row per run");
    // A user's samples.jsonl and probes.jsonl are theirs.
    let d = common::tmpdir("hunt2-user");
    std::fs::write(d.join("samples.jsonl"), "a\nb\n").unwrap();
    expect(
        &["campaign", "run", &s(&file), "--out", &s(&d), "--dry-run", "--quiet"],
        &d,
        2,
        "not the draws of a tcs --dry-run",
    );
    assert_eq!(std::fs::read_to_string(d.join("samples.jsonl")).unwrap(), "a\nb\n");
    let e = d.join("e.json");
    std::fs::write(&e, r#"{"name": "ej", "thrust_n": [2], "base": {"duration_s": 5},
      "axes": [{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1], "scan_points": 3, "tolerance": 0.2}]}"#).unwrap();
    let u = d.join("u");
    std::fs::create_dir_all(&u).unwrap();
    for mine in ["x\n", "x"] {
        std::fs::write(u.join("probes.jsonl"), mine).unwrap();
        expect(&["envelope", &s(&e), "--out", &s(&u), "--quiet"], &d, 2, "probes.jsonl:1: not an envelope probe");
        assert_eq!(std::fs::read_to_string(u.join("probes.jsonl")).unwrap(), mine);
    }
    // regress checks --threads like every command.
    expect(
        &["regress", "--baseline", &s(&base), "--current", &s(&base), "--threads", "0"],
        &d,
        2,
        "--threads: must be in 1..=4096",
    );
    // A threshold set and dispersed.
    let both = d.join("both.json");
    std::fs::write(
        &both,
        CAMPAIGN.replace("\"base\"", "\"thresholds\": {\"collision_distance_m\": 30},\n  \"base\"").replace(
            "\"deviation.rel_velocity_m_s.y\"",
            "\"thresholds.collision_distance_m\": {\"uniform\": [20, 40]}, \"deviation.rel_velocity_m_s.y\"",
        ),
    )
    .unwrap();
    expect(
        &["campaign", "run", &s(&both), "--out", &s(&d.join("o")), "--quiet"],
        &d,
        2,
        "thresholds.collision_distance_m: is also dispersed",
    );
}

/// simulate, rerun, report and export replace only what tcs wrote (the
/// second hostile pass, #29 item 1): a user's metrics.json, their scenario
/// file (simulate's input, even), report.html, a figure, any file named
/// as --out.
#[test]
fn writers_replace_only_their_own_files() {
    let (_, base) = fixture().clone();
    let d = common::tmpdir("hunt2-own");
    let sc = d.join("sc");
    std::fs::create_dir_all(sc.join("figures")).unwrap();
    std::fs::write(sc.join("scenario.json"), r#"{"duration_s": 5}"#).unwrap();
    expect(&["simulate", "scenario.json", "--out", "."], &sc, 2, "scenario.json: not a file tcs wrote");
    assert_eq!(std::fs::read_to_string(sc.join("scenario.json")).unwrap(), r#"{"duration_s": 5}"#);
    std::fs::write(sc.join("metrics.json"), "USER").unwrap();
    expect(
        &["campaign", "rerun", &s(&base), "--index", "1", "--out", &s(&sc)],
        &d,
        2,
        "metrics.json: not a file tcs wrote",
    );
    assert_eq!(std::fs::read_to_string(sc.join("metrics.json")).unwrap(), "USER");
    let own = d.join("own");
    expect(&["simulate", &s(&sc.join("scenario.json")), "--out", &s(&own), "--plot"], &d, 0, "");
    expect(&["simulate", &s(&sc.join("scenario.json")), "--out", &s(&own), "--plot"], &d, 0, "");
    std::fs::write(own.join("report.html"), "USER").unwrap();
    expect(&["report", &s(&own)], &d, 2, "report.html: not a report tcs wrote");
    std::fs::remove_file(own.join("report.html")).unwrap();
    let fig = std::fs::read_dir(own.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "svg"))
        .unwrap();
    std::fs::write(&fig, "USER").unwrap();
    expect(&["report", &s(&own)], &d, 2, "not a figure tcs drew");
    assert_eq!(std::fs::read_to_string(&fig).unwrap(), "USER");
    let mine = d.join("mine.csv");
    std::fs::write(&mine, "USER").unwrap();
    expect(
        &["campaign", "export", &s(&base), "--format", "csv", "--out", &s(&mine)],
        &d,
        2,
        "is not a table tcs exported",
    );
    assert_eq!(std::fs::read_to_string(&mine).unwrap(), "USER");
}

/// The third hostile pass (#29): more writers that replaced a user's file
/// (rank --out, regress --json, the calibration's chaos.json, envelope.md,
/// the batch script, a file that only begins like Parquet, a one-line
/// probes.jsonl beginning like a probe of another envelope), the
/// calibration believing any journal, a shard count beyond the runs, and
/// merge refusing a repeated line every other reader reads as one run.
#[test]
fn found_by_the_third_hunt() {
    let (file, base) = fixture().clone();
    let d = common::tmpdir("hunt3");
    let mine = |name: &str| {
        let p = d.join(name);
        std::fs::write(&p, "USER").unwrap();
        p
    };
    let unchanged = |p: &Path| assert_eq!(std::fs::read_to_string(p).unwrap(), "USER", "{}", p.display());
    let r = mine("r.json");
    expect(&["campaign", "rank", &s(&base), "--out", &s(&r)], &d, 2, "is not a rank.json tcs wrote");
    unchanged(&r);
    let j = mine("j.json");
    expect(
        &["regress", "--baseline", &s(&base), "--current", &s(&base), "--json", &s(&j)],
        &d,
        2,
        "is not a regress report",
    );
    unchanged(&j);
    let (_, k) = copy("hunt3-chaos");
    std::fs::write(k.join("chaos.json"), "USER").unwrap();
    expect(&["regress", "--calibrate", &s(&k), "--members", "1", "--quiet"], &d, 2, "is not a chaos.json tcs wrote");
    unchanged(&k.join("chaos.json"));
    let (_, g) = copy("hunt3-garbage");
    std::fs::write(g.join("runs.jsonl"), "garbage\nmore\n").unwrap();
    expect(&["regress", "--calibrate", &s(&g), "--members", "1", "--quiet"], &d, 2, "runs.jsonl:1: not a run record");
    assert!(!g.join("chaos.json").exists());
    let pq = d.join("u.parquet");
    std::fs::write(&pq, "PAR1 not really").unwrap();
    expect(
        &["campaign", "export", &s(&base), "--format", "parquet", "--out", &s(&pq)],
        &d,
        2,
        "is not a table tcs exported",
    );
    let sl = d.join("sl");
    std::fs::create_dir_all(&sl).unwrap();
    std::fs::write(sl.join("hz.sbatch"), "USER").unwrap();
    expect(
        &["campaign", "slurm", &s(&file), "--shards", "2", "--out", &s(&sl)],
        &d,
        2,
        "is not a batch script tcs wrote",
    );
    unchanged(&sl.join("hz.sbatch"));
    expect(
        &["campaign", "run", &s(&file), "--out", &s(&d.join("sh")), "--shard", "13/13", "--quiet"],
        &d,
        2,
        "the shard count must be in 1..=12",
    );
    let e = d.join("e.json");
    std::fs::write(&e, r#"{"name": "ej", "thrust_n": [2], "base": {"duration_s": 5},
      "axes": [{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1], "scan_points": 3, "tolerance": 0.2}]}"#).unwrap();
    let ev = d.join("ev");
    expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], &d, 0, "");
    std::fs::write(ev.join("envelope.md"), "USER").unwrap();
    expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], &d, 2, "is not an envelope.md tcs wrote");
    unchanged(&ev.join("envelope.md"));
    let pj = d.join("pj");
    std::fs::create_dir_all(&pj).unwrap();
    std::fs::write(pj.join("probes.jsonl"), r#"{"hash":"zzzz, my notes"#).unwrap();
    expect(&["envelope", &s(&e), "--out", &s(&pj), "--quiet"], &d, 2, "probes.jsonl:1: not an envelope probe");
    assert_eq!(std::fs::read_to_string(pj.join("probes.jsonl")).unwrap(), r#"{"hash":"zzzz, my notes"#);
    // A repeated line is one run for merge too.
    let (_, m) = copy("hunt3-merge");
    let text = std::fs::read_to_string(m.join("runs.jsonl")).unwrap();
    std::fs::write(m.join("runs.jsonl"), format!("{text}{}\n", text.lines().nth(1).unwrap())).unwrap();
    expect(&["campaign", "merge", &s(&m), "--out", &s(&d.join("merged"))], &d, 0, "");
    assert_eq!(common::read(&d.join("merged/risk_map.json")), common::read(&base.join("risk_map.json")));
}

/// A 5-s envelope of one axis (3 scan points) named `name`, run into
/// `d/ev`: its file and folder.
fn tiny_envelope(d: &Path, name: &str) -> (PathBuf, PathBuf) {
    let e = d.join("e.json");
    std::fs::write(&e, format!(r#"{{"name": "{name}", "thrust_n": [2], "base": {{"duration_s": 5}},
      "axes": [{{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1], "scan_points": 3, "tolerance": 0.2}}]}}"#)).unwrap();
    let ev = d.join("ev");
    expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], d, 0, "");
    (e, ev)
}

/// An edit of one journal line (a test case).
type Edit = Box<dyn Fn(&mut Value)>;

/// What the third hunt left (N9-N11 of #29 item 3, lines edited and sealed again, so
/// that only the checks behind the seal can catch them): a risk time after
/// the run's end, or after the collision or rupture that ended it, in
/// runs.jsonl; a study evaluation whose record contradicts its margins,
/// its coordinates or its `g`; an envelope probe with a risk time outside
/// its run or with both risk times and a failure. Each is exit 2 naming
/// file:line; the line unedited is believed.
#[test]
fn left_by_the_third_hunt() {
    let d = common::tmpdir("hunt4");
    // runs.jsonl: run 0 (20 s, ended by its duration; bridle slack first at
    // 5.29 s, tether slack at 5.29 s) with its tether slack moved to 25 s.
    let (_, late) = copy("hunt4-late");
    let journal = late.join("runs.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let first: Value = serde_json::from_str(&lines[0]).unwrap();
    assert_eq!(first["first_risk"], "bridle_slack", "{first}");
    let mut v = first.clone();
    v["risks"]["tether_slack"] = 25.0.into();
    lines[0] = common::reseal(&v);
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    let csv = d.join("late.csv");
    expect(
        &["campaign", "export", &s(&late), "--format", "csv", "--out", &s(&csv)],
        &d,
        2,
        "runs.jsonl:1: run 0: risks.tether_slack = 25 s is after the run's end (its scenario runs at most 20 s)",
    );
    // The same run ended by a collision at 3 s, its slack times after it.
    let mut v = first.clone();
    v["end_reason"] = "collision".into();
    v["risks"]["collision"] = 3.0.into();
    v["first_risk"] = "collision".into();
    v["performance"]["collision"] = 0.5.into();
    lines[0] = common::reseal(&v);
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    expect(
        &["campaign", "export", &s(&late), "--format", "csv", "--out", &s(&csv)],
        &d,
        2,
        "runs.jsonl:1: not a run record: risks.tether_slack = 5.28",
    );
    expect(&["report", &s(&late)], &d, 2, "after the run's end at its collision (3 s)");
    lines[0] = common::reseal(&first);
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    expect(&["campaign", "export", &s(&late), "--format", "csv", "--out", &s(&csv)], &d, 0, "");

    // A rare study's evaluation, edited in its record or its g.
    let f = tiny_rare_study(&d, "tether_slack");
    let out = d.join("rare");
    expect(&["rare", &s(&f), "--out", &s(&out), "--quiet"], &d, 0, "");
    let study: Value = serde_json::from_slice(&common::read(&out.join("study.json"))).unwrap();
    let key = study["study_hash"].as_str().unwrap().to_string();
    let journal = out.join("evaluations.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<String> = text.lines().map(String::from).collect();
    let k = lines.iter().position(|l| l.contains(r#""status":"ok""#)).expect("an ok run");
    let original: Value = serde_json::from_str(&lines[k]).unwrap();
    let margin = original["record"]["performance"]["rupture"].as_f64().unwrap();
    assert!(margin < 0.0, "{original}");
    let cases: [(&str, Edit, &str); 4] = [
        (
            "performance",
            Box::new(move |e| e["record"]["performance"]["rupture"] = (margin * 0.5).into()),
            "holds a record that contradicts itself: performance.rupture is not what its margins give",
        ),
        ("sample", Box::new(|e| e["record"]["sample"] = 3.into()), "holds a record whose `sample` is not"),
        ("hash", Box::new(|e| e["record"]["campaign_hash"] = "0".repeat(64).into()), "whose `campaign_hash` is not"),
        (
            "g",
            Box::new(|e| e["g"] = (e["g"].as_f64().unwrap() + 1.0).into()),
            "has a `g` that is not what its record's margins give",
        ),
    ];
    for (name, change, fragment) in cases {
        let mut e = original.clone();
        change(&mut e);
        let mut edited = lines.clone();
        edited[k] = common::reseal_with(&key, &e);
        std::fs::write(&journal, edited.join("\n") + "\n").unwrap();
        edit(&out.join("study.json"), |v| v["complete"] = Value::Bool(false));
        let t = expect(&["rare", &s(&f), "--out", &s(&out), "--resume", "--quiet"], &d, 2, fragment);
        assert!(t.contains(&format!("evaluations.jsonl:{}: run [", k + 1)), "{name}: {t}");
    }
    std::fs::write(&journal, &text).unwrap();
    expect(&["rare", &s(&f), "--out", &s(&out), "--resume", "--quiet"], &d, 0, "");

    // An envelope probe with a risk time outside its run, or two outcomes.
    let (e, ev) = tiny_envelope(&d, "ej4");
    let text = std::fs::read_to_string(ev.join("probes.jsonl")).unwrap();
    let lines: Vec<String> = text.lines().map(String::from).collect();
    let k = lines.iter().position(|l| l.contains(r#""risks":{"#)).expect("a probe with risk times");
    let probe: Value = serde_json::from_str(&lines[k]).unwrap();
    let cases: [(Edit, &str); 3] = [
        (
            Box::new(|p| p["risks"]["collision"] = (-1.0).into()),
            "risks.collision = -1 s is not a time in the run (0 to 5 s)",
        ),
        (Box::new(|p| p["risks"]["spin"] = 1e9.into()), "risks.spin = 1e9 s is not a time in the run (0 to 5 s)"),
        (Box::new(|p| p["failure"] = "planted".into()), "a probe with both risk times and a failure"),
    ];
    for (change, fragment) in cases {
        let mut p = probe.clone();
        change(&mut p);
        let mut edited = lines.clone();
        edited[k] = common::reseal(&p);
        std::fs::write(ev.join("probes.jsonl"), edited.join("\n") + "\n").unwrap();
        let fragment = format!("probes.jsonl:{}: {fragment}", k + 1);
        expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], &d, 2, &fragment);
    }
    std::fs::write(ev.join("probes.jsonl"), &text).unwrap();
    expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], &d, 0, "");
}

/// A risk-map cell whose index is the largest 64-bit integer wrapped to 0
/// in the bounds check (`i + 1`) and made `tcs report` panic (found by
/// `hostile_props`): it is not a cell of the axes, exit 2 naming it.
#[test]
fn a_cell_index_at_the_integer_limit_is_refused() {
    let (_, out) = copy("hostile-cell-index");
    edit(&out.join("risk_map.json"), |v| v["thrust_levels"][0]["cells"][0]["index"] = serde_json::json!([u64::MAX]));
    let at = "thrust_levels[0].cells[0].index";
    let t = expect(&["report", &s(&out)], out.parent().unwrap(), 2, at);
    assert!(t.contains("is not a cell of the axes") && !t.contains("panicked"), "{t}");
    expect_regress(
        "hostile-cell-index-regress",
        |o| {
            edit(&o.join("risk_map.json"), |v| {
                v["thrust_levels"][0]["cells"][0]["index"] = serde_json::json!([u64::MAX])
            });
        },
        2,
        at,
    );
}

/// Set an edit's line `no` (1-based) of `path`, resealed.
fn reseal_line(path: &Path, no: usize, f: impl FnOnce(&mut Value)) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut v: Value = serde_json::from_str(&lines[no - 1]).unwrap();
    f(&mut v);
    lines[no - 1] = common::reseal(&v);
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// The fourth hostile pass (#29, a helper with the README and --help):
/// a campaign folder's reports, table and copy, an edited scenario.json
/// of a rerun, and figure files that only look like figures were
/// replaced; temporaries below the folder stayed; resealed records with
/// a negative absolute angle, slack time without an episode, a graveyard
/// end in a duration run, an unknown member or a key twice were
/// believed, as was an envelope probe with a risk after its collision,
/// a run index outside the campaign by `campaign rank`, and a study line
/// of a thrust level the study lacks; a 16 MiB file of empty arrays took
/// 1.4 GB. Each is now exit 2 naming the file (and line), or the file is
/// kept.
#[test]
#[expect(clippy::too_many_lines, reason = "one finding after another, each with its expected message")]
fn found_by_the_fourth_hostile_pass() {
    let d = common::tmpdir("hunt5");
    // Class 1: a run into a campaign folder keeps the user's files.
    for (name, what) in [
        ("summary.json", "is not a summary tcs wrote"),
        ("risk_map.json", "is not a risk map tcs wrote"),
        ("runs.csv", "is not a run table tcs wrote"),
        ("campaign.json", "is not the campaign's copy tcs wrote"),
    ] {
        let (f, o) = copy(&format!("hunt5-{name}"));
        std::fs::write(o.join(name), "MY NOTES").unwrap();
        expect(&["campaign", "run", &s(&f), "--out", &s(&o), "--resume", "--quiet"], &d, 2, what);
        assert_eq!(std::fs::read_to_string(o.join(name)).unwrap(), "MY NOTES", "{name}");
    }
    // A rerun keeps an edited scenario.json, and writes no run into a campaign folder.
    let (_, w) = copy("hunt5-rerun");
    expect(&["campaign", "rerun", &s(&w), "--index", "1"], &d, 0, "");
    let sc = w.join("runs/run-1/scenario.json");
    let edited = std::fs::read_to_string(&sc).unwrap().replace("\"duration_s\": 20.0", "\"duration_s\": 9.0");
    std::fs::write(&sc, &edited).unwrap();
    expect(&["campaign", "rerun", &s(&w), "--index", "1"], &d, 2, "is not run 1's scenario");
    assert_eq!(std::fs::read_to_string(&sc).unwrap(), edited);
    expect(
        &["campaign", "rerun", &s(&w), "--index", "1", "--out", &s(&w)],
        &d,
        2,
        "holds a campaign, study or envelope",
    );
    // Figure files that only look like figures are the user's.
    let (_, r) = copy("hunt5-figures");
    expect(&["report", &s(&r)], &d, 0, "report.html");
    let figs = r.join("figures");
    let json = std::fs::read_dir(&figs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap();
    std::fs::write(&json, r#"{"my":"data"}"#).unwrap();
    expect(&["report", &s(&r)], &d, 2, "not a figure tcs drew");
    assert_eq!(std::fs::read_to_string(&json).unwrap(), r#"{"my":"data"}"#);
    std::fs::remove_file(&json).unwrap();
    let png = json.with_extension("png");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\nmine").unwrap();
    expect(&["report", &s(&r)], &d, 2, "not a figure tcs drew");
    assert_eq!(std::fs::read(&png).unwrap(), b"\x89PNG\r\n\x1a\nmine");
    // Class 6: a stale temporary below the folder goes when its lock is taken.
    let (f, t) = copy("hunt5-temp");
    let stale = t.join("figures/.tcs-elsewhere-1-x.svg.AAAAAA.tmp.svg");
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, "half").unwrap();
    let two_hours_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(7200);
    std::fs::File::options().write(true).open(&stale).unwrap().set_modified(two_hours_ago).unwrap();
    expect(&["campaign", "run", &s(&f), "--out", &s(&t), "--resume", "--quiet"], &d, 0, "");
    assert!(!stale.exists(), "a stale temporary in figures/ stayed");
    // Class 3: resealed records that contradict what they measure.
    let cases: [(&str, Edit, &str); 7] = [
        (
            "phi",
            Box::new(|v| v["margins"]["phi_max_abs_deg"] = (-1.0).into()),
            "margins.phi_max_abs_deg = -1 is negative",
        ),
        (
            "episodes",
            Box::new(|v| v["margins"]["tether_slack_episodes"] = 0.into()),
            "margins.tether_slack_episodes is 0, yet its slack time is",
        ),
        (
            "graveyard",
            Box::new(|v| v["end_reason"] = "graveyard".into()),
            "end_reason graveyard in a run whose scenario ends at its duration",
        ),
        (
            "first",
            Box::new(|v| v["end_reason"] = "first_risk".into()),
            "end_reason first_risk in a run made without stop_at_first_risk",
        ),
        ("member", Box::new(|v| v["zzz"] = 1.into()), "unknown field `zzz`"),
        ("message", Box::new(|v| v["message"] = "hi".into()), "an ok run with a message"),
        ("steps", Box::new(|v| v["solver"]["steps"] = 0.into()), "solver: 0 steps"),
    ];
    for (name, change, fragment) in cases {
        let (_, o) = copy(&format!("hunt5-{name}"));
        reseal_line(&o.join("runs.jsonl"), 2, change);
        let t =
            expect(&["campaign", "export", &s(&o), "--format", "csv", "--out", &s(&d.join("x.csv"))], &d, 2, fragment);
        assert!(t.contains("runs.jsonl:2:"), "{name}: {t}");
    }
    // A key given twice in `values` (serde kept the last one).
    let (_, o) = copy("hunt5-twice");
    let text = std::fs::read_to_string(o.join("runs.jsonl")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let body = lines[1].replacen(r#""values":{"#, r#""values":{"deviation.rel_velocity_m_s.y":0.5,"#, 1);
    let body = &body[..body.rfind(",\"check\":").unwrap()];
    let key = serde_json::from_str::<Value>(&lines[1]).unwrap()["campaign_hash"].as_str().unwrap().to_string();
    lines[1] = tcs_io::seal::seal(&key, &(body.to_string() + "}"));
    std::fs::write(o.join("runs.jsonl"), lines.join("\n") + "\n").unwrap();
    expect(&["campaign", "export", &s(&o), "--format", "csv", "--out", &s(&d.join("y.csv"))], &d, 2, "given twice");
    // campaign rank reads the journal as every reader does.
    let (_, o) = copy("hunt5-rank");
    reseal_line(&o.join("runs.jsonl"), 2, |v| v["index"] = 99.into());
    expect(&["campaign", "rank", &s(&o), "--out", &s(&d.join("rank.json"))], &d, 2, "outside this campaign's 0..12");
    // An envelope probe with a risk after the collision that ended its run.
    let (e, ev) = tiny_envelope(&d, "ej5");
    let probes = std::fs::read_to_string(ev.join("probes.jsonl")).unwrap();
    let k = probes.lines().position(|l| l.contains(r#""tether_slack":"#) && !l.contains(r#""tether_slack":null"#));
    let k = k.expect("a probe with a slack time") + 1;
    let slack = serde_json::from_str::<Value>(probes.lines().nth(k - 1).unwrap()).unwrap()["risks"]["tether_slack"]
        .as_f64()
        .unwrap();
    reseal_line(&ev.join("probes.jsonl"), k, |p| p["risks"]["collision"] = (slack / 2.0).into());
    expect(&["envelope", &s(&e), "--out", &s(&ev), "--quiet"], &d, 2, "is after the run's end at its collision");
    // A study line of a thrust level the study does not have.
    let f = tiny_rare_study(&d, "tether_slack");
    let out = d.join("rare");
    expect(&["rare", &s(&f), "--out", &s(&out), "--quiet"], &d, 0, "");
    let key = serde_json::from_slice::<Value>(&common::read(&out.join("study.json"))).unwrap()["study_hash"]
        .as_str()
        .unwrap()
        .to_string();
    let journal = out.join("evaluations.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut v: Value = serde_json::from_str(&lines[0]).unwrap();
    v["thrust_index"] = 1.into();
    lines[0] = common::reseal_with(&key, &v);
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    edit(&out.join("study.json"), |v| v["complete"] = Value::Bool(false));
    expect(
        &["rare", &s(&f), "--out", &s(&out), "--resume", "--quiet"],
        &d,
        2,
        "evaluations.jsonl:1: thrust level 1 of a study with 1",
    );
    // Class 5: an input of millions of JSON values is refused while read.
    let big = d.join("big.json");
    let n = 1_100_000;
    std::fs::write(
        &big,
        format!(r#"{{"name": "b", "seed": 1, "samples": 1, "thrust_n": [{}]}}"#, vec!["[]"; n].join(",")),
    )
    .unwrap();
    expect(
        &["campaign", "run", &s(&big), "--out", &s(&d.join("ob")), "--dry-run", "--quiet"],
        &d,
        2,
        "more than 1000000 JSON values",
    );
    // Shard options that were ignored: --shard-count beside --shard, and
    // a Slurm task id without the array's task count.
    let (f, _) = copy("hunt5-shard");
    let out = d.join("os");
    expect(
        &["campaign", "run", &s(&f), "--out", &s(&out), "--shard", "1/2", "--shard-count", "3", "--quiet"],
        &d,
        2,
        "--shard-count goes with JOB_COMPLETION_INDEX",
    );
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["campaign", "run", &s(&f), "--out", &s(&out), "--quiet"])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env_remove("SLURM_ARRAY_TASK_COUNT")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not"), "{err}");
    assert!(!out.join("runs.jsonl").exists());
}
