//! End-to-end tests of `tcs campaign run`: determinism on 1 and N threads
//! and across an interrupt plus `--resume`, torn journal lines, dry runs,
//! numerical failures as results, and validation messages.

use crate::common::{assert_same, read, run_campaign, tcs, tmpdir};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// A small campaign: 3 thrust levels × 12 samples of 300 s runs.
const SMALL: &str = r#"{
  "name": "small",
  "seed": 7,
  "samples": 12,
  "thrust_n": [0.5, 2, 10],
  "sampler": "random",
  "base": { "duration_s": 300 },
  "dispersions": {
    "deviation.target_rate_deg_s.z": { "uniform": [0.0, 2.5] },
    "deviation.rel_velocity_m_s.y": { "normal": { "mean": -0.3, "std": 0.3, "truncate": [-1.0, 0.2] } },
    "params.node_mass_kg": { "fixed": 1.0 }
  },
  "risk_map": [
    { "field": "deviation.target_rate_deg_s.z", "edges": [0, 1, 2, 2.5] },
    { "field": "deviation.rel_velocity_m_s.y", "bins": 3 }
  ]
}"#;

fn write_campaign(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("campaign.json");
    std::fs::write(&p, text).unwrap();
    p
}

/// Waits until the journal in `out` holds `n` runs, or `child` has ended
/// (no wall-clock bound: a loaded machine only waits longer).
fn wait_for_runs(child: &mut std::process::Child, out: &Path, n: usize) {
    while std::fs::read_to_string(out.join("runs.jsonl")).map(|t| t.lines().count()).unwrap_or(0) < n
        && child.try_wait().ok().flatten().is_none()
    {
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn same_bytes_on_1_and_2_threads() {
    let dir = tmpdir("threads");
    let file = write_campaign(&dir, SMALL);
    run_campaign(&file, &dir.join("t1"), &["--threads", "1"]);
    run_campaign(&file, &dir.join("t2"), &["--threads", "2"]);
    run_campaign(&file, &dir.join("t3"), &["--threads", "3"]);
    assert_same(&dir.join("t1"), &dir.join("t2"));
    assert_same(&dir.join("t1"), &dir.join("t3"));
    // The documented maximum, 4 096: the pool starts one thread per run at
    // most and 4 per core (it took seconds to start thousands, and could
    // abort under an address-space limit), and the bytes are the same.
    let out = dir.join("t4096");
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--threads", "4096"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let text = String::from_utf8_lossy(&o.stdout);
    let expect = format!(" on {} threads", 36.min(4 * cores));
    assert!(text.contains(&expect), "{expect} not in {text}");
    assert_same(&dir.join("t1"), &out);
    let map: serde_json::Value = serde_json::from_slice(&read(&dir.join("t1/risk_map.json"))).unwrap();
    assert_eq!(map["schema_version"], 4);
    let levels = map["thrust_levels"].as_array().unwrap();
    assert_eq!(levels.len(), 3);
    for l in levels {
        assert_eq!(l["n"], 12);
        assert_eq!(l["cells"].as_array().unwrap().len(), 9);
        let any = &l["risks"]["any"];
        let p = any["probability"].as_f64().unwrap();
        let [lo, hi] = [any["wilson95"][0].as_f64().unwrap(), any["wilson95"][1].as_f64().unwrap()];
        assert!(lo <= p && p <= hi);
        let cells_n: u64 = l["cells"].as_array().unwrap().iter().map(|c| c["n"].as_u64().unwrap()).sum();
        assert_eq!(cells_n + l["outside_map"].as_u64().unwrap(), 12);
    }
    // Thrust levels see the same deviations (common random numbers).
    let lines: Vec<serde_json::Value> = std::str::from_utf8(&read(&dir.join("t1/runs.jsonl")))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 36);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["index"], i as u64);
        assert_eq!(l["values"], lines[i % 12]["values"]);
        assert_eq!(l["values"]["params.node_mass_kg"], 1.0);
    }
}

/// SIGTERM (Ctrl-C is SIGINT, the same path): the manifest's counter is
/// the journal's at once, exit 143, and --resume finishes to the same bytes.
#[test]
fn sigterm_writes_the_progress_counter_then_resume_is_identical() {
    let dir = tmpdir("sigterm");
    let file = write_campaign(&dir, SMALL);
    let reference = dir.join("ref");
    run_campaign(&file, &reference, &["--threads", "1"]);
    let out = dir.join("termed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_runs(&mut child, &out, 5);
    let st = Command::new("kill").arg("-TERM").arg(child.id().to_string()).status().unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    let journal = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let kept = journal.lines().count() as u64;
    assert!(kept < 36, "finished before the signal: make the campaign longer");
    assert_eq!(o.status.code(), Some(143), "{e}");
    assert!(e.contains(&format!("interrupted: {} holds {kept} runs", out.display())), "{e}");
    let m: serde_json::Value = serde_json::from_slice(&read(&out.join("manifest.json"))).unwrap();
    assert_eq!(m["runs_done"], kept);
    assert_eq!(m["complete"], false);
    run_campaign(&file, &out, &["--resume"]);
    assert_same(&reference, &out);
}

/// A dry run killed while it writes `samples.jsonl` leaves its partial
/// temporary (`.tcs-HOST-PID-samples.jsonl.*.tmp.jsonl`, up to gigabytes at
/// the run limit); the next tcs that takes the folder's lock removes it
/// (its writer is gone), and the dry run then writes the whole file.
#[test]
fn a_killed_dry_run_leaves_no_temporary_behind() {
    let dir = tmpdir("dry-kill");
    let big = SMALL.replace("\"samples\": 12", "\"samples\": 100000");
    let file = write_campaign(&dir, &big);
    let out = dir.join("o");
    let temporaries = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d)
            .map(|r| {
                r.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(".tmp"))
                    .collect()
            })
            .unwrap_or_default()
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--dry-run"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Until the temporary appears (a dry run of 300 000 draws takes
    // seconds; the loop ends when the child has ended too).
    let mut seen = Vec::new();
    while seen.is_empty() && child.try_wait().unwrap().is_none() {
        seen = temporaries(&out);
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let left = temporaries(&out);
    assert!(!left.is_empty(), "the dry run ended before it could be killed: make it longer ({seen:?})");
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--dry-run"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    assert_eq!(std::fs::read_to_string(out.join("samples.jsonl")).unwrap().lines().count(), 300_000);
}

#[test]
fn interrupt_then_resume_gives_the_same_bytes() {
    let dir = tmpdir("resume");
    let file = write_campaign(&dir, SMALL);
    let reference = dir.join("ref");
    run_campaign(&file, &reference, &["--threads", "1"]);

    let out = dir.join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_runs(&mut child, &out, 5);
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let kept = partial.lines().count();
    assert!((5..36).contains(&kept), "killed after {kept} runs: make the campaign longer");

    // Without --resume the partial folder is refused.
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));

    run_campaign(&file, &out, &["--resume"]);
    assert_same(&reference, &out);
    // Running a complete campaign again makes no run and changes no byte.
    run_campaign(&file, &out, &[]);
    let again = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("0 runs made (36 already done"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
    assert_same(&reference, &out);
}

#[test]
fn torn_last_line_is_rerun() {
    let dir = tmpdir("torn");
    let file = write_campaign(&dir, SMALL);
    let reference = dir.join("ref");
    run_campaign(&file, &reference, &[]);
    let out = dir.join("torn");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::copy(reference.join("manifest.json"), out.join("manifest.json")).unwrap();
    let journal = std::fs::read_to_string(reference.join("runs.jsonl")).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    // Ten full lines, then half of the eleventh.
    let mut torn = lines[..10].join("\n") + "\n";
    torn += &lines[10][..lines[10].len() / 2];
    std::fs::write(out.join("runs.jsonl"), torn).unwrap();
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("26 runs made (10 already done, a torn last line dropped)"), "{stdout}");
    assert_same(&reference, &out);
}

#[test]
fn another_campaign_in_the_folder_is_refused() {
    let dir = tmpdir("other");
    let file = write_campaign(&dir, SMALL);
    let out = dir.join("out");
    run_campaign(&file, &out, &[]);
    let other = dir.join("other.json");
    std::fs::write(&other, SMALL.replace("\"seed\": 7", "\"seed\": 8")).unwrap();
    let o = tcs(&["campaign", "run", other.to_str().unwrap(), "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds campaign"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn dry_run_writes_the_same_draws() {
    let dir = tmpdir("dry");
    let file = write_campaign(&dir, SMALL);
    run_campaign(&file, &dir.join("dry"), &["--dry-run"]);
    run_campaign(&file, &dir.join("real"), &[]);
    let dry = std::fs::read_to_string(dir.join("dry/samples.jsonl")).unwrap();
    let real = std::fs::read_to_string(dir.join("real/runs.jsonl")).unwrap();
    assert!(!dir.join("dry/runs.jsonl").exists());
    for (d, r) in dry.lines().zip(real.lines()) {
        let d: serde_json::Value = serde_json::from_str(d).unwrap();
        let r: serde_json::Value = serde_json::from_str(r).unwrap();
        assert_eq!(d["status"], "planned");
        assert_eq!(d["index"], r["index"]);
        assert_eq!(d["values"], r["values"]);
    }
    assert_eq!(dry.lines().count(), 36);
}

/// Every sampler gives values inside the distributions' supports, and the
/// Latin hypercube puts exactly one sample in each of its strata.
#[test]
fn samplers_cover_their_strata() {
    let dir = tmpdir("samplers");
    for sampler in ["random", "latin_hypercube", "sobol"] {
        let text = SMALL.replace("\"sampler\": \"random\"", &format!("\"sampler\": \"{sampler}\""));
        let file = write_campaign(&dir, &text);
        let out = dir.join(sampler);
        run_campaign(&file, &out, &["--dry-run"]);
        let draws: Vec<f64> = std::fs::read_to_string(out.join("samples.jsonl"))
            .unwrap()
            .lines()
            .take(12)
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["values"]["deviation.target_rate_deg_s.z"]
                    .as_f64()
                    .unwrap()
            })
            .collect();
        assert!(draws.iter().all(|x| (0.0..=2.5).contains(x)), "{sampler}: {draws:?}");
        if sampler == "latin_hypercube" {
            let mut strata: Vec<usize> = draws.iter().map(|x| (x / 2.5 * 12.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..12).collect::<Vec<_>>(), "{draws:?}");
        }
    }
    let grid = r#"{"name": "g", "seed": 1, "thrust_n": [0.5], "sampler": "grid", "base": {"duration_s": 10},
      "dispersions": {"deviation.target_rate_deg_s.z": {"grid": [0, 1, 2]}, "deviation.rel_velocity_m_s.x": {"grid": [0.1, 0.2]}}}"#;
    let file = write_campaign(&dir, grid);
    run_campaign(&file, &dir.join("grid"), &[]);
    let pairs: Vec<(f64, f64)> = std::fs::read_to_string(dir.join("grid/runs.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (
                v["values"]["deviation.rel_velocity_m_s.x"].as_f64().unwrap(),
                v["values"]["deviation.target_rate_deg_s.z"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(pairs, vec![(0.1, 0.0), (0.1, 1.0), (0.1, 2.0), (0.2, 0.0), (0.2, 1.0), (0.2, 2.0)]);
}

/// A run that fails numerically is a result: recorded, counted, and the
/// campaign goes on. The 1e9× stiffer tether is integrated by the default
/// implicit method (1 991 steps for 50 s, against ~60 for the paper's), so
/// `max_steps` = 1000 is what makes it fail.
#[test]
fn numerical_failure_is_recorded_and_counted() {
    let dir = tmpdir("numfail");
    let text = r#"{"name": "nf", "seed": 1, "sampler": "grid", "thrust_n": [0.5, 2], "base": {"duration_s": 50, "tolerance": {"max_steps": 1000}},
      "dispersions": {"params.tether_stiffness_n_m": {"grid": [589.05, 5.9e11]}}}"#;
    let file = write_campaign(&dir, text);
    let out = dir.join("out");
    // Failures are never silent: exit 5 with the count and the first indices.
    let f = file.to_str().unwrap();
    let o = tcs(&["campaign", "run", f, "--out", out.to_str().unwrap(), "--quiet"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{e}");
    assert!(e.contains("2 of 4 runs failed (first indices: 1, 3)"), "{e}");
    // Run again with --allow-failures: the same complete folder, exit 0, still said.
    let o = run_campaign(&file, &out, &["--allow-failures"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("warning: 2 of 4 runs failed"), "{e}");
    let recs: Vec<serde_json::Value> = std::fs::read_to_string(out.join("runs.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let failed = recs.iter().filter(|r| r["status"] == "numerical_failure").count();
    let ok = recs.iter().filter(|r| r["status"] == "ok").count();
    assert_eq!(failed + ok, 4);
    assert_eq!((failed, ok), (2, 2), "{recs:?}");
    assert!(failed >= 1 && ok >= 1, "{recs:?}");
    assert!(recs
        .iter()
        .filter(|r| r["status"] == "numerical_failure")
        .all(|r| r["message"].as_str().unwrap().contains("numerical failure at t =")));
    let map: serde_json::Value = serde_json::from_slice(&read(&out.join("risk_map.json"))).unwrap();
    assert_eq!(map["thrust_levels"][0]["numerical_failures"], 1);
    assert_eq!(map["thrust_levels"][0]["n"], 1);
}

fn bad(text: &str, expect: &[&str]) {
    let dir = tmpdir("bad");
    let file = write_campaign(&dir, text);
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("campaign.json"), "names the file: {e}");
    for x in expect {
        assert!(e.contains(x), "expected {x:?} in: {e}");
    }
}

#[test]
fn campaign_validation_names_file_field_and_value() {
    let base = r#""name": "b", "seed": 1, "samples": 3, "thrust_n": [0.5]"#;
    bad(
        &format!("{{{base}, \"dispersions\": {{\"deviation.spin\": {{\"fixed\": 1}}}}}}"),
        &["unknown field path `deviation.spin`", "deviation.target_rate_deg_s.z"],
    );
    bad(
        &format!("{{{base}, \"dispersions\": {{\"params.node_mass_kg\": {{\"uniform\": [3, 1]}}}}}}"),
        &["dispersions.params.node_mass_kg.uniform", "lo < hi", "[3, 1]"],
    );
    bad(
        &format!(
            "{{{base}, \"dispersions\": {{\"params.node_mass_kg\": {{\"normal\": {{\"mean\": 1, \"std\": 0}}}}}}}}"
        ),
        &["normal.std", "must be > 0, got 0"],
    );
    bad(r#"{"name": "b", "seed": 1, "samples": 0, "thrust_n": [0.5]}"#, &["samples", "must be > 0"]);
    bad(&format!("{{{base}, \"samplr\": \"sobol\"}}"), &["unknown field `samplr`"]);
    bad(
        &format!("{{{base}, \"base\": {{\"params\": {{\"node_mass\": 1}}}}}}"),
        &["base.params", "unknown field `node_mass`"],
    );
    bad(&format!("{{{base}, \"base\": {{\"params\": {{\"node_mass_kg\": -1}}}}}}"), &["base.params.node_mass_kg"]);
    bad(
        &format!("{{{base}, \"risk_map\": [{{\"field\": \"deviation.target_rate_deg_s.z\", \"bins\": 3}}]}}"),
        &["risk_map[0].field", "not a dispersed"],
    );
    bad(&format!("{{{base}, \"thresholds\": {{\"collision_m\": 3}}}}"), &["thresholds", "collision_m"]);
}

/// Shards by flag, by Slurm's array variables and by a Kubernetes index,
/// merged: byte-identical to the single-process run. A missing shard is
/// reported by index; a shard of another campaign is refused.
#[test]
fn shards_merge_byte_identical_and_report_missing() {
    let dir = tmpdir("shards");
    let file = write_campaign(&dir, SMALL);
    let f = file.to_str().unwrap();
    run_campaign(&file, &dir.join("local"), &[]);
    let out = dir.join("sharded");
    let o = out.to_str().unwrap();
    run_campaign(&file, &out, &["--shard", "1/4"]);
    let env_run = |vars: &[(&str, &str)]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_tcs"));
        c.args(["campaign", "run", f, "--out", o]);
        for (k, v) in vars {
            c.env(k, v);
        }
        let r = c.output().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        String::from_utf8_lossy(&r.stderr).into_owned()
    };
    let e = env_run(&[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "0")]);
    assert!(e.contains("shard 2/4 from SLURM_ARRAY_TASK_ID=1"), "{e}");
    let e = env_run(&[("JOB_COMPLETION_INDEX", "2"), ("TCS_SHARD_COUNT", "4")]);
    assert!(e.contains("shard 3/4 from JOB_COMPLETION_INDEX=2"), "{e}");
    assert!(out.join("shard-2-of-4/manifest.json").exists() && out.join("shard-3-of-4/runs.jsonl").exists());

    // Shard 4 missing: indices 3, 7, ..., 35.
    let merged = dir.join("merged");
    let r = tcs(&["campaign", "merge", o, "--out", merged.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("9 missing run indices: 3, 7, 11, 15, 19, 23, 27, 31, 35"), "{err}");

    run_campaign(&file, &out, &["--shard", "4/4"]);
    let r = tcs(&["campaign", "merge", o, "--out", merged.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_same(&dir.join("local"), &merged);

    // The same shard twice is a duplication.
    let r = tcs(&[
        "campaign",
        "merge",
        out.join("shard-1-of-4").to_str().unwrap(),
        o,
        "--out",
        dir.join("dup").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("present more than once: 0, 4, 8"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );

    // A shard of another campaign is refused.
    let other = dir.join("other.json");
    std::fs::write(&other, SMALL.replace("\"seed\": 7", "\"seed\": 9")).unwrap();
    run_campaign(&other, &dir.join("o2"), &["--shard", "1/4"]);
    let r =
        tcs(&["campaign", "merge", o, dir.join("o2").to_str().unwrap(), "--out", dir.join("bad").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("belongs to campaign"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let r = tcs(&["campaign", "run", f, "--shard", "5/4"]);
    assert_eq!(r.status.code(), Some(2));
}
