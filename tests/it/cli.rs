//! End-to-end tests of the `tcs` binary: output files, key names, exit
//! codes and error messages for bad input.

use crate::common;

use crate::common::{tcs, tmpdir};

use std::path::{Path, PathBuf};
use std::process::Output;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The keys of metrics.json that users script against (the core issue's list).
const METRICS_KEYS: [&str; 18] = [
    "tether_tension_max_n",
    "tether_tension_min_n",
    "bridle_tension_max_n",
    "steady_tension_n",
    "steady_elongation_m",
    "distance_min_m",
    "psi1_max_deg",
    "psi2_max_deg",
    "tug_euler_max_abs_deg",
    "target_euler_max_abs_deg",
    "theta_min_deg",
    "theta_max_deg",
    "phi_min_deg",
    "phi_max_deg",
    "risks",
    "final",
    "solver",
    "steady_tension_n",
];

#[test]
fn simulate_writes_metrics_and_timeseries() {
    let dir = tmpdir("out");
    let scen = common::repo().join("campaigns/scenarios/case2_transversal.json");
    let mut s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&scen).unwrap()).unwrap();
    s["duration_s"] = 200.0.into();
    let path = write(&dir, "s.json", &s.to_string());
    let out = dir.join("res");
    let o = tcs(&["simulate", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--sample-every", "10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("risks:") && stdout.contains("final:"), "{stdout}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for k in METRICS_KEYS {
        assert!(m.get(k).is_some(), "metrics.json lacks {k}");
    }
    for k in ["tether_slack", "bridle_slack", "collision", "rupture", "intertwist", "attitude_loss", "spin"] {
        assert!(m["risks"].get(k).is_some(), "risks lacks {k}");
    }
    for k in ["t_s", "tug_mass_kg", "fuel_used_kg", "a_m", "e", "perigee_radius_m", "reached_graveyard"] {
        assert!(m["final"].get(k).is_some(), "final lacks {k}");
    }
    for k in ["steps", "rejected", "rhs_evaluations"] {
        assert!(m["solver"][k].as_u64().unwrap() > 0 || k == "rejected", "solver.{k}");
    }
    assert_eq!(m["bridle_tension_max_n"].as_array().unwrap().len(), 4);
    assert_eq!(m["final"]["t_s"].as_f64().unwrap(), 200.0);
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let lines: Vec<_> = ts.lines().collect();
    assert!(lines[0].starts_with("t_s,tether_tension_n,"), "{}", lines[0]);
    assert_eq!(lines.len(), 1 + 21, "0, 10, ..., 200 s");
    assert!(lines[21].starts_with("200,"), "{}", lines[21]);
}

fn bad(name: &str, text: &str, expect: &[&str]) {
    let dir = tmpdir(name);
    let p = write(&dir, "bad.json", text);
    let o = tcs(&["simulate", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("bad.json"), "{name}: message must name the file: {e}");
    for x in expect {
        assert!(e.contains(x), "{name}: message must contain {x:?}: {e}");
    }
}

#[test]
fn malformed_json_is_bad_input() {
    bad("malformed", "{\n  \"thrust_n\": 0.5,\n  \"deviation\": {\n}", &["bad.json:4:"]);
}

#[test]
fn nan_is_bad_input() {
    bad("nan", "{\"thrust_n\": NaN}", &["bad.json:1:"]);
}

#[test]
fn unknown_field_is_named() {
    bad(
        "unknown",
        "{\"deviation\": {\"target_rate\": [0, 0, 1]}}",
        &["deviation", "unknown field `target_rate`", "(did you mean `target_rate_deg_s`?)"],
    );
    bad("unknown_top", "{\"thrust\": 1}", &["unknown field `thrust`", "(did you mean `thrust_n`?)"]);
}

#[test]
fn wrong_type_is_named() {
    bad(
        "type",
        "{\"params\": {\"node_mass_kg\": \"one\"}}",
        &["params.node_mass_kg", "invalid type", "expected a number"],
    );
    bad("arity", "{\"deviation\": {\"swing_deg\": [1, 2, 3]}}", &["deviation.swing_deg"]);
}

/// A file given to the command of another kind of file says what it is
/// and which command runs it; a mistyped dispersion path gets the nearest
/// valid one and the paths of its section only (not all ~60).
#[test]
fn files_given_to_the_wrong_command_say_which_command() {
    let d = tmpdir("wrong-kind");
    let campaign = write(
        &d,
        "c.json",
        r#"{"name": "wk", "seed": 1, "samples": 2, "thrust_n": [1], "base": {"duration_s": 5},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"uniform": [0, 0.1]}}}"#,
    );
    let scenario = write(&d, "s.json", r#"{"thrust_n": 1, "duration_s": 5}"#);
    let envelope = write(
        &d,
        "e.json",
        r#"{"name": "we", "thrust_n": [1], "axes": [{"name": "v", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "range": [0, 1]}]}"#,
    );
    let cases: [(&[&str], &str); 5] = [
        (&["simulate"], "this is a campaign file, not a scenario file: run it with `tcs campaign run "),
        (&["rare"], "this is a campaign file, not a rare-event study file: run it with `tcs campaign run "),
        (&["envelope"], "this is a campaign file, not an envelope file: run it with `tcs campaign run "),
        (&["campaign", "run"], "this is a scenario file, not a campaign file: run it with `tcs simulate "),
        (&["campaign", "run"], "this is an envelope file, not a campaign file: run it with `tcs envelope "),
    ];
    for (k, (cmd, fragment)) in cases.iter().enumerate() {
        let file = [&campaign, &campaign, &campaign, &scenario, &envelope][k];
        let mut args: Vec<&str> = cmd.to_vec();
        args.push(file.to_str().unwrap());
        let out = d.join(format!("o{k}"));
        args.extend(["--out", out.to_str().unwrap()]);
        let o = tcs(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(fragment), "{args:?}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?} made its folder");
    }
    let typo = write(
        &d,
        "t.json",
        r#"{"name": "wt", "seed": 1, "samples": 2, "thrust_n": [1], "base": {"duration_s": 5},
            "dispersions": {"deviation.rel_velocity_m_s.w": {"uniform": [0, 0.1]}}}"#,
    );
    let o = tcs(&["campaign", "run", typo.to_str().unwrap(), "--out", d.join("ot").to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("unknown field path `deviation.rel_velocity_m_s.w`; did you mean `deviation.rel_velocity_m_s.x`?"),
        "{e}"
    );
    assert!(e.contains("valid paths under `deviation.`") && !e.contains("params.node_mass_kg"), "{e}");
}

#[test]
fn non_physical_values_are_named() {
    bad("neg_mass", "{\"params\": {\"target_mass_kg\": -2500}}", &["params.target_mass_kg", "positive"]);
    bad("neg_len", "{\"params\": {\"tether_length_m\": -100}}", &["params.tether_length_m"]);
    bad("zero_k", "{\"params\": {\"bridle_stiffness_n_m\": 0}}", &["params.bridle_stiffness_n_m"]);
    bad("neg_thrust", "{\"thrust_n\": -1}", &["thrust_n"]);
    bad("neg_node", "{\"params\": {\"node_mass_kg\": 0}}", &["params.node_mass_kg"]);
    bad("elong", "{\"deviation\": {\"tether_elongation_m\": -150}}", &["deviation.tether_elongation_m"]);
}

#[test]
fn missing_file_is_bad_input() {
    let o = tcs(&["simulate", "/nonexistent/scenario.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scenario.json"));
}

/// A run that cannot be completed numerically reports the time and the
/// state and exits 3; it never panics. Here a tether 1e9 times stiffer than
/// Table 1 forces the explicit method's step below what `max_steps` allows
/// (the rupture load is lifted: the stiff tether would otherwise end the run
/// by rupture at once).
#[test]
fn numerical_failure_reports_time_and_state() {
    let dir = tmpdir("numfail");
    let p = write(
        &dir,
        "stiff.json",
        r#"{"params": {"tether_stiffness_n_m": 5.9e11}, "thresholds": {"rupture_load_n": 1e30}, "tolerance": {"max_steps": 20000}, "deviation": {"rel_velocity_m_s": [0, -0.1, 0]}}"#,
    );
    let o = tcs(&["simulate", p.to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(e.contains("numerical failure at t =") && e.contains("state: r=["), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

/// `tcs bench` with a scenario and a method selected: one row with the
/// machine-independent counts; S2 (Case 2, 7000 s) stays within 60 000
/// right-hand-side evaluations with the default method (measured 40 388);
/// one Jacobian per accepted step (a retry after a rejected step starts
/// from the same state and keeps it). A misspelt scenario or method is bad
/// input (exit 2) naming the option.
#[test]
fn bench_selects_scenario_and_method() {
    let out = tcs(&["bench", "--quick", "--json", "--scenario", "s2", "--method", "rodas5p"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = r["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0]["method"], "rodas5p");
    assert!(rows[0]["scenario"].as_str().unwrap().starts_with("S2"));
    let rhs = rows[0]["rhs_evaluations"].as_u64().unwrap();
    assert!(rhs > 0 && rhs < 60_000, "{rhs}");
    assert_eq!(rows[0]["jacobians"].as_u64().unwrap(), rows[0]["steps"].as_u64().unwrap());
    for (args, what) in [(["--scenario", "s9"], "--scenario"), (["--method", "rk4"], "--method")] {
        let out = tcs(&["bench", "--quick", args[0], args[1]]);
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains(what), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

/// `tcs completions SHELL` prints a script that knows every command and
/// flag (bash's parses: `bash -n`), `tcs man` a roff page naming them;
/// an unknown shell is a usage error (exit 2) listing the ones there are.
#[test]
fn completions_and_the_manual_page_cover_every_command() {
    let o = tcs(&["completions", "bash"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let script = String::from_utf8(o.stdout).unwrap();
    for word in ["simulate", "campaign", "rerun", "envelope", "rare", "sensitivity", "--resume", "--threads"] {
        assert!(script.contains(word), "{word} not in the bash completions");
    }
    let dir = tmpdir("completions");
    let f = write(&dir, "tcs.bash", &script);
    let st = std::process::Command::new("bash").arg("-n").arg(&f).status().unwrap();
    assert!(st.success(), "bash -n refuses the completion script");
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = tcs(&["completions", shell]);
        assert!(o.status.success() && o.stdout.len() > 1000, "{shell}: {}", stderr(&o));
    }
    let o = tcs(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("possible values: bash"), "{}", stderr(&o));
    let o = tcs(&["man"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let page = String::from_utf8(o.stdout).unwrap();
    assert!(page.starts_with(".ie") && page.contains(".TH tcs 1"), "{}", &page[..200.min(page.len())]);
    for word in ["simulate", "campaign", "regress", "completions"] {
        assert!(page.contains(word), "{word} not in the manual page");
    }
}
