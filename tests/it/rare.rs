//! `tcs rare`, `tcs sensitivity` and `tcs campaign rank` end to end, on the
//! engine.

use crate::common;

use std::path::Path;

use crate::common::{repo, tcs, tmpdir};
use serde_json::{json, Value};
use tcs_campaign::design::normal::normal_cdf;
use tcs_core::{Risk, Scenario};

const SIGMA_Y: f64 = 0.2;
const DURATION_S: f64 = 400.0;

fn write(dir: &Path, name: &str, v: &Value) -> String {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p.to_string_lossy().into_owned()
}

fn read(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Does a run at 2 N with longitudinal relative velocity `v` (m/s) collide
/// within the study's duration?
fn collides(v: f64) -> bool {
    let s: Scenario = serde_json::from_value(json!({
        "thrust_n": 2.0,
        "duration_s": DURATION_S,
        "deviation": {"rel_velocity_m_s": [0.0, v, 0.0]}
    }))
    .unwrap();
    common::run(&s).risks.get(Risk::Collision).is_some()
}

/// The collision threshold between a safe `lo` and a colliding `hi`
/// (either order) by bisection, to 1e-7 m/s.
fn threshold(mut safe: f64, mut hit: f64) -> f64 {
    assert!(!collides(safe) && collides(hit), "{safe} / {hit}");
    while (hit - safe).abs() > 1e-7 {
        let m = 0.5 * (safe + hit);
        if collides(m) {
            hit = m;
        } else {
            safe = m;
        }
    }
    0.5 * (safe + hit)
}

fn study(name: &str, y: Value, rare: Value) -> Value {
    json!({
        "name": name,
        "seed": 11,
        "thrust_n": [2.0],
        "base": {"duration_s": DURATION_S},
        "dispersions": {"deviation.rel_velocity_m_s.y": y},
        "rare": rare
    })
}

/// A small rare study (one input, 100 samples a level, 2 levels, 20 s
/// runs): seconds, for the folder and journal tests.
fn small_study(name: &str) -> Value {
    let mut v = study(
        name,
        json!({"normal": {"mean": 0.0, "std": 0.2}}),
        json!({"risk": "collision", "subset": {"samples_per_level": 100, "max_levels": 2}}),
    );
    v["base"]["duration_s"] = json!(20.0);
    v
}

/// Writes `v` into `d` and runs it whole into `d/whole`: (file, folder).
fn run_whole(d: &Path, v: &Value) -> (String, std::path::PathBuf) {
    let f = write(d, "a.json", v);
    let whole = d.join("whole");
    let o = tcs(&["rare", &f, "--out", whole.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    (f, whole)
}

/// One dispersed input, the longitudinal relative velocity y ~ N(0, 0.2²)
/// m/s, at 2 N, 400 s: collision happens for y beyond two thresholds a > 0
/// (target moving away: the rebound) and b < 0 (approaching), each found
/// by bisection on the engine (collision is monotone on each side: checked
/// on a grid of 0.05 m/s from 0.3 to 1.5 m/s), so the exact answer is
/// P = Φ(−a/σ) + Φ(b/σ). Subset simulation's 95% interval covers it, its
/// failure samples are real collisions (risk collision, performance
/// ≥ 0, and their scenario files rerun as collisions); the same study on 1
/// thread and after an interrupted journal plus `--resume` gives the same
/// bytes. Importance sampling on the one-sided problem (y truncated to
/// [0, 3] m/s: P = (Φ(−a/σ) − Φ(−15))/(½ − Φ(−15))) covers its exact value
/// too, with its design point at y = a.
#[test]
#[expect(clippy::too_many_lines, reason = "the reference grid, both methods and their checks against it")]
fn rare_estimates_match_the_one_dimensional_reference() {
    let grid: Vec<f64> = (0..=24).map(|k| 0.3 + 0.05 * k as f64).collect();
    for side in [1.0, -1.0] {
        let hits: Vec<bool> = grid.iter().map(|v| collides(side * v)).collect();
        assert!(hits.windows(2).all(|w| !w[0] || w[1]), "collision not monotone on side {side}: {hits:?}");
        assert!(!hits[0] && hits[24], "side {side}: {hits:?}");
    }
    let a = threshold(0.3, 1.5);
    let b = threshold(-0.3, -1.5);
    let exact = normal_cdf(-a / SIGMA_Y) + normal_cdf(b / SIGMA_Y);
    println!("thresholds a = {a:.6} m/s, b = {b:.6} m/s: P = {exact:.4e}");
    assert!((1e-4..1e-2).contains(&exact), "the study should be a rare event, P = {exact}");

    let d = tmpdir("rare-1d");
    let f = write(
        &d,
        "study.json",
        &study(
            "rare_1d",
            json!({"normal": {"mean": 0.0, "std": SIGMA_Y}}),
            json!({"risk": "collision", "subset": {"samples_per_level": 500}}),
        ),
    );
    let out = d.join("two");
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--threads", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read(&out.join("rare.json"));
    let res = &r["results"][0];
    let (p, lo, hi) =
        (res["probability"].as_f64().unwrap(), res["ci95"][0].as_f64().unwrap(), res["ci95"][1].as_f64().unwrap());
    assert!(res["cov"].as_f64().unwrap() > 0.0);
    println!("subset simulation: {p:.4e} [{lo:.3e}, {hi:.3e}], CoV {}, {} runs", res["cov"], res["runs"]);
    assert!(lo <= exact && exact <= hi, "{exact} outside [{lo}, {hi}]");
    assert!(res["converged"].as_bool().unwrap());
    let runs = res["runs"].as_u64().unwrap();
    assert!(runs < 3000, "{runs}");
    // Failure samples are collisions, and their scenario files rerun so.
    let fails = res["failures"].as_array().unwrap();
    assert_eq!(fails.len() as u64, res["failures_total"].as_u64().unwrap().min(100));
    assert!(fails.len() >= 50, "p0·N = 50 failures at the last level");
    for x in fails {
        assert_eq!(x["risk"], "collision");
        assert!(x["performance"].as_f64().unwrap() >= 0.0);
        let y = x["values"]["deviation.rel_velocity_m_s.y"].as_f64().unwrap();
        assert!(y >= a || y <= b, "failure at y = {y} between the thresholds");
    }
    let o = tcs(&["report", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("figures/rare_levels.png").exists());
    let scen = out.join(fails[0]["scenario"].as_str().unwrap());
    let o = tcs(&["simulate", scen.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let m: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(m["risks"]["collision"].is_number(), "{}", m["risks"]);

    // One thread: the same bytes.
    let one = d.join("one");
    let o = tcs(&["rare", &f, "--out", one.to_str().unwrap(), "--threads", "1", "--quiet"]);
    assert_eq!(o.status.code(), Some(0));
    for name in ["rare.json", "evaluations.jsonl"] {
        assert!(std::fs::read(out.join(name)).unwrap() == std::fs::read(one.join(name)).unwrap(), "{name} differs");
    }
    // An interrupted journal (the first 40% of the runs and a torn line),
    // resumed: the same bytes, the kept runs replayed, not run again.
    let journal = std::fs::read_to_string(out.join("evaluations.jsonl")).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    let keep = lines.len() * 2 / 5;
    let part = d.join("part");
    std::fs::create_dir_all(&part).unwrap();
    let mut text: String = lines[..keep].iter().map(|l| format!("{l}\n")).collect();
    text.push_str(&lines[keep][..40]);
    std::fs::write(part.join("evaluations.jsonl"), text).unwrap();
    let mut m = read(&out.join("study.json"));
    m["complete"] = json!(false);
    std::fs::write(part.join("study.json"), m.to_string()).unwrap();
    let o = tcs(&["rare", &f, "--out", part.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "a partial study needs --resume");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    let o = tcs(&["rare", &f, "--out", part.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains(&format!("{} runs made, {keep} replayed", lines.len() - keep)), "{said}");
    for name in ["rare.json", "evaluations.jsonl"] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(part.join(name)).unwrap(),
            "{name} differs after resume"
        );
    }

    // Importance sampling on the one-sided problem.
    let tail = normal_cdf(-3.0 / SIGMA_Y);
    let exact1 = (normal_cdf(-a / SIGMA_Y) - tail) / (0.5 - tail);
    let f = write(
        &d,
        "is.json",
        &study(
            "rare_1d_is",
            json!({"normal": {"mean": 0.0, "std": SIGMA_Y, "truncate": [0.0, 3.0]}}),
            json!({"risk": "collision", "method": "importance_sampling", "importance": {"samples": 400}}),
        ),
    );
    let out = d.join("is");
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read(&out.join("rare.json"));
    let res = &r["results"][0];
    let (p, lo, hi) =
        (res["probability"].as_f64().unwrap(), res["ci95"][0].as_f64().unwrap(), res["ci95"][1].as_f64().unwrap());
    let ystar = res["design_point"]["deviation.rel_velocity_m_s.y"].as_f64().unwrap();
    println!(
        "importance sampling: {p:.4e} [{lo:.3e}, {hi:.3e}] vs {exact1:.4e}, design point y = {ystar}, {} runs",
        res["runs"]
    );
    assert!(lo <= exact1 && exact1 <= hi, "{exact1} outside [{lo}, {hi}]");
    assert!((ystar - a).abs() < 1e-3, "design point {ystar} vs threshold {a}");
    // The diagnostics: β = −Φ⁻¹(P) of the estimate; FORM's Φ(−β), exact
    // here (one input: the limit state is a half-line in u) up to the
    // design point's 1e-3 m/s, which moves P by under 2%; the importance
    // factor of the one input is 1.
    let beta = res["beta"].as_f64().unwrap();
    let ri = res["reliability_index"].as_f64().unwrap();
    assert!((ri + tcs_campaign::design::normal::normal_quantile(p)).abs() < 1e-12, "{ri}");
    let form = res["form_probability"].as_f64().unwrap();
    assert_eq!(form, normal_cdf(-beta));
    assert!((form / exact1 - 1.0).abs() < 0.02, "FORM {form} vs exact {exact1}");
    assert_eq!(res["importance_factors"], json!({"deviation.rel_velocity_m_s.y": 1.0}));
    assert!((res["design_point_u"][0].as_f64().unwrap().abs() - beta).abs() < 1e-12);
    // Subset simulation gives its β too.
    let sub = &read(&one.join("rare.json"))["results"][0];
    let ps = sub["probability"].as_f64().unwrap();
    assert!(
        (sub["reliability_index"].as_f64().unwrap() + tcs_campaign::design::normal::normal_quantile(ps)).abs() < 1e-12
    );
    assert!(sub["form_probability"].is_null() && sub["importance_factors"].is_null());
}

/// A study file is checked like a campaign file: exit 2 naming the field.
#[test]
fn bad_study_files_name_the_field() {
    let d = tmpdir("rare-bad");
    for (v, says) in [
        (study("x", json!({"normal": {"mean": 0.0, "std": 0.2}}), json!({"risk": "slack"})), "rare.risk"),
        (study("x", json!({"grid": [0.0, 1.0]}), json!({"risk": "collision"})), "continuous distributions"),
        (
            study(
                "x",
                json!({"normal": {"mean": 0.0, "std": 0.2}}),
                json!({"risk": "collision", "subset": {"p0": 0.0}}),
            ),
            "rare.subset",
        ),
    ] {
        let f = write(&d, "bad.json", &v);
        let o = tcs(&["rare", &f, "--out", d.join("o").to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("bad.json") && e.contains(says), "{e}");
    }
    let f =
        write(&d, "c.json", &study("x", json!({"normal": {"mean": 0.0, "std": 0.2}}), json!({"risk": "collision"})));
    let o = tcs(&["sensitivity", &f]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no `rare` block"), "{e}");
}

/// Sobol' indices on the engine: three relative-velocity inputs at 2 N,
/// 300 s, N = 256. The longitudinal one (σ = 0.3 m/s, 6× the others)
/// drives the minimum distance and the peak tension: it has the largest
/// total index of both, above 0.5, and every index lies in [−0.1, 1.1];
/// a risk that never occurs has no index and says why; 1 thread and 2
/// give the same bytes.
#[test]
fn sensitivity_indices_on_the_engine() {
    let d = tmpdir("sens");
    let v = json!({
        "name": "sens_test",
        "seed": 3,
        "thrust_n": [2.0],
        "base": {"duration_s": 300.0},
        "dispersions": {
            "deviation.rel_velocity_m_s.x": {"normal": {"mean": 0.0, "std": 0.05}},
            "deviation.rel_velocity_m_s.y": {"normal": {"mean": 0.0, "std": 0.3}},
            "deviation.rel_velocity_m_s.z": {"normal": {"mean": 0.0, "std": 0.05}}
        },
        "sensitivity": {"samples": 256, "bootstrap": 100}
    });
    let f = write(&d, "s.json", &v);
    let (a, b) = (d.join("a"), d.join("b"));
    let o = tcs(&["sensitivity", &f, "--out", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let o1 = tcs(&["sensitivity", &f, "--out", b.to_str().unwrap(), "--threads", "1", "--quiet"]);
    assert_eq!(o1.status.code(), Some(0));
    assert!(std::fs::read(a.join("sensitivity.json")).unwrap() == std::fs::read(b.join("sensitivity.json")).unwrap());
    let r = read(&a.join("sensitivity.json"));
    let outs = r["results"][0]["outputs"].as_array().unwrap();
    assert_eq!(r["results"][0]["runs"], 256 * 5);
    let y = "deviation.rel_velocity_m_s.y";
    for name in ["distance_min_m", "tether_tension_max_n"] {
        let o = outs.iter().find(|o| o["output"] == name).unwrap();
        let total = o["total"].as_object().unwrap();
        let best = total.iter().max_by(|p, q| p.1.as_f64().unwrap().total_cmp(&q.1.as_f64().unwrap())).unwrap();
        println!("{name}: S_T {total:?}, S {:?}", o["first"]);
        assert_eq!(best.0, y, "{name}");
        assert!(best.1.as_f64().unwrap() > 0.5, "{name}");
        for (_, s) in total.iter().chain(o["first"].as_object().unwrap()) {
            assert!((-0.1..=1.1).contains(&s.as_f64().unwrap()), "{name}: {s}");
        }
        // The robustness diagnostics are there, and these two outputs
        // converged (a drift under 0.1 between N/2 and N).
        let rb = &o["robustness"];
        println!("{name}: robustness {rb}, warnings {}", o["warnings"]);
        assert!(rb["excess_kurtosis"].is_number() && rb["top_1pct_share"].as_f64().unwrap() > 0.0, "{rb}");
        assert!(rb["half_sample_drift"].as_f64().unwrap() < 0.1, "{rb}");
    }
    let spin = outs.iter().find(|o| o["output"] == "risk.spin").unwrap();
    assert!(spin["note"].as_str().unwrap().contains("variance"), "{spin}");
    // The report: a tornado figure per thrust level for the counted risks'
    // performance and for the minimum distance.
    let o = tcs(&["report", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["tornado_0_performance_any.png", "tornado_0_distance_min_m.png"] {
        assert!(a.join("figures").join(f).exists(), "{f}");
    }
    let html = std::fs::read_to_string(a.join("report.html")).unwrap();
    assert!(html.contains("tcs sensitivity: sens_test") && html.contains("distance_min_m"));
}

/// `tcs campaign rank` on a finished campaign where the longitudinal
/// velocity (truncated to positive values, σ = 0.5 m/s) decides
/// collision and the minimum distance: it ranks first for both, with a
/// negative ρ for the distance and a positive log-odds for collision; a
/// folder that is not a campaign is exit 2.
#[test]
fn rank_orders_the_inputs_of_a_finished_campaign() {
    let d = tmpdir("rank");
    let v = json!({
        "name": "rank_test",
        "seed": 5,
        "samples": 160,
        "thrust_n": [2.0],
        "sampler": "latin_hypercube",
        "base": {"duration_s": 300.0},
        "dispersions": {
            "deviation.rel_velocity_m_s.x": {"normal": {"mean": 0.0, "std": 0.05}},
            "deviation.rel_velocity_m_s.y": {"normal": {"mean": 0.0, "std": 0.5, "truncate": [0.0, 2.0]}},
            "deviation.tug_rate_deg_s.z": {"normal": {"mean": 0.0, "std": 0.02}}
        }
    });
    let f = write(&d, "c.json", &v);
    let out = d.join("out");
    let o = tcs(&["campaign", "run", &f, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let o = tcs(&["campaign", "rank", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let r = read(&out.join("rank.json"));
    let l = &r["levels"][0];
    let y = "deviation.rel_velocity_m_s.y";
    assert_eq!(l["runs"], 160);
    assert_eq!(l["margins"]["distance_min_m"]["ranking"][0], y);
    assert!(l["margins"]["distance_min_m"]["spearman"][y].as_f64().unwrap() < -0.5);
    let c = &l["risks"]["collision"];
    assert!(c["occurred"].as_u64().unwrap() > 10, "{c}");
    assert_eq!(c["ranking"][0], y);
    assert!(c["coefficients"][y].as_f64().unwrap() > 1.0, "{c}");
    let o = tcs(&["campaign", "rank", repo().join("campaigns").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}

/// A study folder is guarded like a campaign folder: a journal that is not
/// this study's (another study's manifest, a garbage line, a link, an
/// endless line) is exit 2 naming the file, and nothing is written through
/// the link; a campaign folder is not a study folder.
#[test]
fn study_folders_are_guarded() {
    let d = tmpdir("rare-guard");
    let small = |seed: u64| {
        let mut v = small_study("guard");
        v["seed"] = json!(seed);
        v
    };
    let f = write(&d, "a.json", &small(1));
    let out = d.join("out");
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    // The same folder for another seed: refused, nothing changed.
    let before = std::fs::read(out.join("evaluations.jsonl")).unwrap();
    let g = write(&d, "b.json", &small(2));
    let o = tcs(&["rare", &g, "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("use another --out"));
    assert!(std::fs::read(out.join("evaluations.jsonl")).unwrap() == before);
    // A damaged journal line.
    let mut m = read(&out.join("study.json"));
    m["complete"] = json!(false);
    std::fs::write(out.join("study.json"), m.to_string()).unwrap();
    let mut text = String::from_utf8(before.clone()).unwrap();
    text.insert_str(0, "{\"not\": \"a run\"}\n");
    std::fs::write(out.join("evaluations.jsonl"), &text).unwrap();
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("evaluations.jsonl:1: not a study evaluation"), "{e}");
    // An endless line.
    // (64 MiB + 1 of zeros: a sparse file, no newline.)
    std::fs::File::create(out.join("evaluations.jsonl")).unwrap().set_len((64 << 20) + 1).unwrap();
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("evaluations.jsonl:1: a line longer than 67108864 bytes"));
    // A link where the journal goes.
    std::fs::remove_file(out.join("evaluations.jsonl")).unwrap();
    std::fs::write(d.join("victim"), "keep").unwrap();
    std::os::unix::fs::symlink(d.join("victim"), out.join("evaluations.jsonl")).unwrap();
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("symbolic link"));
    assert_eq!(std::fs::read_to_string(d.join("victim")).unwrap(), "keep");
    // A campaign's folder.
    let camp = d.join("camp");
    std::fs::create_dir_all(&camp).unwrap();
    std::fs::write(camp.join("manifest.json"), "{}").unwrap();
    let o = tcs(&["rare", &f, "--out", camp.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds a campaign"));
}

/// A study stopped between its first two files never leaves a folder that
/// no run takes up again (#29 item 2): an empty `evaluations.jsonl`
/// without `study.json` (what a kill between the two left with an older
/// tcs, which created the journal first) starts afresh on a plain run;
/// `study.json` without a journal (the order now) and `study.json` with an
/// empty journal do too. Each ends with the bytes of an uninterrupted run.
#[test]
fn a_study_stopped_before_its_first_run_is_taken_up_again() {
    let d = tmpdir("rare-stuck");
    let (f, whole) = run_whole(&d, &small_study("stuck"));
    let manifest = std::fs::read(whole.join("study.json")).unwrap();
    let mut incomplete: Value = serde_json::from_slice(&manifest).unwrap();
    incomplete["complete"] = json!(false);
    incomplete["runs_done"] = json!(0);
    for (case, journal, with_manifest) in
        [("journal-only", true, false), ("manifest-only", false, true), ("both-empty", true, true)]
    {
        let out = d.join(case);
        std::fs::create_dir_all(&out).unwrap();
        if journal {
            std::fs::write(out.join("evaluations.jsonl"), "").unwrap();
        }
        if with_manifest {
            std::fs::write(out.join("study.json"), incomplete.to_string()).unwrap();
        }
        let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--quiet"]);
        assert_eq!(o.status.code(), Some(0), "{case}: {}", String::from_utf8_lossy(&o.stderr));
        for name in ["rare.json", "evaluations.jsonl", "study.json"] {
            assert!(
                std::fs::read(out.join(name)).unwrap() == std::fs::read(whole.join(name)).unwrap(),
                "{case}: {name}"
            );
        }
    }
    // A journal that holds something, without a manifest, is still not
    // taken for a study's.
    let out = d.join("foreign");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("evaluations.jsonl"), "{}\n").unwrap();
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a tcs study folder"));
}

/// A study journal whose last line is damaged but ends in a newline (a
/// torn write that the file system completed) resumes as a campaign's
/// does: the line dropped, its run made again, the bytes of an
/// uninterrupted study; a second line for one evaluation with other
/// content is exit 2 naming the line (it replaced the first).
#[test]
fn study_journals_drop_a_torn_last_line_and_refuse_two_results() {
    let d = tmpdir("rare-torn");
    let (f, whole) = run_whole(&d, &small_study("torn"));
    let journal = std::fs::read_to_string(whole.join("evaluations.jsonl")).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    let prepare = |name: &str, body: String| {
        let out = d.join(name);
        std::fs::create_dir_all(&out).unwrap();
        let mut m = read(&whole.join("study.json"));
        m["complete"] = json!(false);
        std::fs::write(out.join("study.json"), m.to_string()).unwrap();
        std::fs::write(out.join("evaluations.jsonl"), body).unwrap();
        out
    };
    let half = lines[..lines.len() / 2].join("\n") + "\n";
    let torn = prepare("torn", format!("{half}{{\"thrust_index\": 0, \"key\n"));
    let o = tcs(&["rare", &f, "--out", torn.to_str().unwrap(), "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["rare.json", "evaluations.jsonl", "study.json"] {
        assert!(std::fs::read(torn.join(name)).unwrap() == std::fs::read(whole.join(name)).unwrap(), "{name}");
    }
    let mut other: Value = serde_json::from_str(lines[0]).unwrap();
    other["record"]["solver"]["steps"] = json!(other["record"]["solver"]["steps"].as_u64().unwrap() + 1);
    let key = read(&whole.join("study.json"))["study_hash"].as_str().unwrap().to_string();
    let twice = prepare("twice", format!("{half}{}\n", crate::common::reseal_with(&key, &other)));
    let o = tcs(&["rare", &f, "--out", twice.to_str().unwrap(), "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(&format!("evaluations.jsonl:{}: evaluation", lines.len() / 2 + 1))
            && e.contains("with other content"),
        "{e}"
    );
    // One margin edited by hand (a sensitivity journal's edited margin
    // moved `sensitivity.json`, #29 item 3): the line's seal gives it away,
    // first line or last.
    let t = serde_json::to_string(&other["record"]["margins"]["tether_tension_max_n"]).unwrap();
    let edited = lines[0].replace(&format!("\"tether_tension_max_n\":{t}"), "\"tether_tension_max_n\":1.5");
    assert_ne!(edited, lines[0]);
    // A damaged line before the last (not JSON) is exit 2 naming it (it
    // was exit 5 once, #29 item 9), as is a whole line without its seal.
    let unsealed = {
        let mut v: Value = serde_json::from_str(lines[0]).unwrap();
        v.as_object_mut().unwrap().remove("check");
        v.to_string()
    };
    for (name, body, want) in [
        (
            "garbage",
            format!("{}\ngarbage\n{half}", lines[0]),
            "evaluations.jsonl:2: not a study evaluation: expected value",
        ),
        (
            "unsealed",
            format!("{unsealed}\n{half}"),
            "evaluations.jsonl:1: not a study evaluation: the line has no `check`",
        ),
    ] {
        let out = prepare(name, body);
        let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume", "--quiet"]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{name}: {e}");
    }
    // A sealed line whose coordinates are not what this study draws at
    // its key (another study's journal): bad input, exit 2 (it was exit 5,
    // "the study stopped").
    let mut moved: Value = serde_json::from_str(lines[0]).unwrap();
    moved["u"][0] = json!(moved["u"][0].as_f64().unwrap() + 0.25);
    let out =
        prepare("moved", format!("{}\n{}", crate::common::reseal_with(&key, &moved), &half[lines[0].len() + 1..]));
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("has other coordinates than this study draws"));
    for (name, body) in [("edited-first", format!("{edited}\n{half}")), ("edited-last", format!("{half}{edited}\n"))] {
        let out = prepare(name, body);
        let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume", "--quiet"]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("`check` does not match its content: edited after tcs wrote it"), "{name}: {e}");
    }
}

/// A study killed (SIGKILL) while it runs, then resumed, ends with the same
/// bytes as an uninterrupted one: no run is lost or made twice.
#[test]
fn killed_study_resumes_to_the_same_bytes() {
    use std::process::{Command, Stdio};
    let d = tmpdir("rare-kill");
    let f = write(
        &d,
        "k.json",
        &study(
            "rare_kill",
            json!({"normal": {"mean": 0.0, "std": SIGMA_Y}}),
            json!({"risk": "collision", "subset": {"samples_per_level": 300}}),
        ),
    );
    let reference = d.join("ref");
    let o = tcs(&["rare", &f, "--out", reference.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let total = std::fs::read_to_string(reference.join("evaluations.jsonl")).unwrap().lines().count();
    let out = d.join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["rare", &f, "--out", out.to_str().unwrap(), "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Until a third of the runs are journaled, or the study has ended (no
    // wall-clock bound: a loaded machine only waits longer).
    loop {
        let n = std::fs::read_to_string(out.join("evaluations.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
        if n >= total / 3 || child.try_wait().ok().flatten().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = std::fs::read_to_string(out.join("evaluations.jsonl")).unwrap().lines().count();
    assert!(kept >= total / 3 && kept < total, "killed after {kept} of {total} runs");
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["rare.json", "evaluations.jsonl"] {
        assert!(
            std::fs::read(reference.join(name)).unwrap() == std::fs::read(out.join(name)).unwrap(),
            "{name} differs after kill and resume"
        );
    }
}

/// A `correlation` block end to end (normal-score correlation 0.8 between
/// the relative velocity's x and y): a campaign's 20 000 dry-run draws
/// correlate by 0.8 within 0.02 (the standard error of the estimate is
/// (1 − 0.64)/√20 000 = 0.0025), a rare study's every evaluation holds the
/// values its independent coordinates u give through the Cholesky factor
/// (x = 0.05·u₁, y = 0.2·(0.8·u₁ + 0.6·u₂), to 1e-12), and a sensitivity
/// study refuses the block (Sobol' indices assume independent inputs),
/// exit 2 naming it.
#[test]
fn correlated_inputs_in_campaigns_and_studies() {
    let d = tmpdir("corr");
    let block = json!({"fields": ["deviation.rel_velocity_m_s.x", "deviation.rel_velocity_m_s.y"],
                       "matrix": [[1.0, 0.8], [0.8, 1.0]]});
    let disp = json!({"deviation.rel_velocity_m_s.x": {"normal": {"mean": 0.0, "std": 0.05}},
                      "deviation.rel_velocity_m_s.y": {"normal": {"mean": 0.0, "std": 0.2}}});
    let c = json!({"name": "corr", "seed": 4, "samples": 20000, "thrust_n": [2.0], "base": {"duration_s": 10.0},
                   "dispersions": disp, "correlation": block});
    let f = write(&d, "c.json", &c);
    let dry = d.join("dry");
    let o = tcs(&["campaign", "run", &f, "--out", dry.to_str().unwrap(), "--dry-run", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let pairs: Vec<(f64, f64)> = std::fs::read_to_string(dry.join("samples.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            let x = &v["values"];
            (x["deviation.rel_velocity_m_s.x"].as_f64().unwrap(), x["deviation.rel_velocity_m_s.y"].as_f64().unwrap())
        })
        .collect();
    assert_eq!(pairs.len(), 20000);
    let n = pairs.len() as f64;
    let (mx, my) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let (sxx, syy, sxy) = pairs.iter().fold((0.0, 0.0, 0.0), |(a, b, c), (x, y)| {
        (a + (x - mx).powi(2), b + (y - my).powi(2), c + (x - mx) * (y - my))
    });
    let rho = sxy / (sxx * syy).sqrt();
    assert!((rho - 0.8).abs() < 0.02, "sample correlation {rho}");

    let mut r = c.clone();
    let o = r.as_object_mut().unwrap();
    o.remove("samples");
    o.insert("name".into(), "corr_rare".into());
    o.insert("base".into(), json!({"duration_s": 300.0}));
    o.insert("rare".into(), json!({"risk": "tether_slack", "subset": {"samples_per_level": 20, "max_levels": 2}}));
    let f = write(&d, "r.json", &r);
    let out = d.join("rare");
    let o = tcs(&["rare", &f, "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("evaluations.jsonl")).unwrap();
    assert!(text.lines().count() >= 20);
    for l in text.lines() {
        let e: Value = serde_json::from_str(l).unwrap();
        let u: Vec<f64> = e["u"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let v = &e["record"]["values"];
        let (x, y) =
            (v["deviation.rel_velocity_m_s.x"].as_f64().unwrap(), v["deviation.rel_velocity_m_s.y"].as_f64().unwrap());
        assert!((x - 0.05 * u[0]).abs() < 1e-12, "{l}");
        assert!((y - 0.2 * (0.8 * u[0] + 0.6 * u[1])).abs() < 1e-12, "{l}");
    }

    let mut s = r.clone();
    let o = s.as_object_mut().unwrap();
    o.remove("rare");
    o.insert("name".into(), "corr_sens".into());
    o.insert("sensitivity".into(), json!({"samples": 8}));
    let f = write(&d, "s.json", &s);
    let o = tcs(&["sensitivity", &f, "--out", d.join("sens").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("correlation: a sensitivity study needs independent inputs"), "{err}");
}
