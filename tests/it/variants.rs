//! End-to-end tests of campaign `variants`: designs compared pair by pair on
//! the same draws. A known answer (thresholds that flag a predictable,
//! nested subset of the same physics), the comparison's 2×2 tables against
//! the journal, the same draws in every variant, determinism on 1 and 2
//! threads, resume after a cut journal, shards plus merge, `rerun` of a
//! variant's run, and the validation of a bad variant (exit 2).

use crate::common;

use crate::common::{assert_same, read, run_campaign, tcs, tmpdir};

use std::path::{Path, PathBuf};

use serde_json::Value;

/// 3 variants × 2 thrust levels × 16 samples of 40 s runs. The reference
/// flags a collision when the distance falls below 100 m (the campaign's
/// `thresholds`): at 40 s the smallest distance of these draws lies between
/// about 85 m and 115 m, so a fair share of the runs do. `stricter` (105 m)
/// flags a superset of the reference's runs, `looser` (95 m) a subset: a
/// threshold changes the verdict, not the trajectory before it (a collision
/// ends the run where the distance first falls below the threshold, and a
/// larger threshold is crossed first), so the nesting is exact.
const PAIRS: &str = r#"{
  "name": "pairs",
  "seed": 11,
  "samples": 16,
  "thrust_n": [0.5, 2],
  "base": { "duration_s": 40 },
  "thresholds": { "collision_distance_m": 100.0 },
  "dispersions": {
    "deviation.rel_velocity_m_s.y": { "uniform": [-1.0, 0.2] },
    "deviation.target_rate_deg_s.z": { "uniform": [0.0, 2.0] },
    "params.node_mass_kg": { "fixed": 1.0 }
  },
  "variants": [
    { "name": "reference", "overrides": {} },
    { "name": "stricter", "description": "collision below 105 m", "overrides": { "thresholds.collision_distance_m": 105.0 } },
    { "name": "looser", "overrides": { "thresholds.collision_distance_m": 95.0, "params.tug_control_moment_n_m": [0, 0, 0] } }
  ]
}"#;

const VARIANTS: [&str; 3] = ["reference", "stricter", "looser"];
const LEVELS: usize = 2;
const SAMPLES: usize = 16;
const RUNS: usize = 3 * LEVELS * SAMPLES;

fn write_campaign(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("campaign.json");
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn journal(dir: &Path) -> Vec<Value> {
    String::from_utf8(read(&dir.join("runs.jsonl")))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&read(p)).unwrap()
}

fn flagged(r: &Value, risk: &str, counted: &[String]) -> bool {
    if risk == "any" {
        counted.iter().any(|k| !r["risks"][k].is_null())
    } else {
        !r["risks"][risk].is_null()
    }
}

/// The known answer: every comparison table equals the one counted pair by
/// pair from the journal; the stricter threshold has no reference-only
/// collision, the looser no variant-only one, and both differ from the
/// reference somewhere (the test is not vacuous). The runs of a sample
/// carry the same draws in every variant and at every thrust level, and the
/// outputs are the same bytes on 1 and 2 threads.
#[test]
#[expect(clippy::too_many_lines, reason = "the comparison checked pair by pair over one campaign")]
fn comparison_matches_the_journal_pair_by_pair() {
    let dir = tmpdir("variants-known");
    let file = write_campaign(&dir, PAIRS);
    let o = run_campaign(&file, &dir.join("t1"), &["--threads", "1"]);
    assert!(o.stdout.is_empty());
    run_campaign(&file, &dir.join("t2"), &["--threads", "2"]);
    assert_same(&dir.join("t1"), &dir.join("t2"));
    let out = dir.join("t1");
    let recs = journal(&out);
    assert_eq!(recs.len(), RUNS);
    // Layout: index = (variant × levels + level) × samples + sample.
    for (i, r) in recs.iter().enumerate() {
        let (v, t, j) = (i / (LEVELS * SAMPLES), (i / SAMPLES) % LEVELS, i % SAMPLES);
        assert_eq!(r["index"], i as u64);
        assert_eq!(r["variant"], VARIANTS[v], "run {i}");
        assert_eq!(r["sample"], j as u64);
        assert_eq!(r["thrust_n"], [0.5, 2.0][t]);
        assert_eq!(r["status"], "ok", "run {i}");
        // The same draws, bit for bit (JSON text), as sample j of the reference's first level.
        assert_eq!(r["values"].to_string(), recs[j]["values"].to_string(), "run {i}");
    }
    let map = json(&out.join("risk_map.json"));
    assert_eq!(map["schema_version"], 4);
    let counted: Vec<String> =
        map["counted_risks"].as_array().unwrap().iter().map(|x| x.as_str().unwrap().to_string()).collect();
    assert!(counted.contains(&"collision".to_string()));
    // The top-level levels are the reference's.
    assert_eq!(map["thrust_levels"], map["variants"][0]["thrust_levels"]);
    assert_eq!(map["variants"][1]["description"], "collision below 105 m");
    assert_eq!(map["variants"][1]["overrides"]["thresholds.collision_distance_m"], 105.0);
    // Each variant's counts are its own runs'.
    for (v, name) in VARIANTS.iter().enumerate() {
        let mv = &map["variants"][v];
        assert_eq!(mv["name"], *name);
        for t in 0..LEVELS {
            let runs: Vec<&Value> = (0..SAMPLES).map(|j| &recs[(v * LEVELS + t) * SAMPLES + j]).collect();
            let k = runs.iter().filter(|r| flagged(r, "collision", &counted)).count();
            let stat = &mv["thrust_levels"][t]["risks"]["collision"];
            assert_eq!(stat["count"], k as u64, "{name} level {t}");
            assert_eq!(stat["probability"].as_f64().unwrap(), k as f64 / SAMPLES as f64);
            assert!(stat["wilson95"][0].as_f64().unwrap() <= stat["probability"].as_f64().unwrap());
        }
    }
    let cmp = &map["comparison"];
    assert_eq!(cmp["reference"], "reference");
    assert_eq!(cmp["test"], "mcnemar_exact");
    assert_eq!(cmp["interval"], "newcombe_hybrid_score_95");
    let mut discordant = [0u64; 2];
    for (k, vc) in cmp["variants"].as_array().unwrap().iter().enumerate() {
        let v = k + 1;
        assert_eq!(vc["variant"], VARIANTS[v]);
        for t in 0..LEVELS {
            let level = &vc["thrust_levels"][t];
            assert_eq!(level["thrust_n"], [0.5, 2.0][t]);
            let names: Vec<&str> =
                level["risks"].as_array().unwrap().iter().map(|r| r["risk"].as_str().unwrap()).collect();
            // Every risk (the operational slack risks too), then `any`.
            let mut want: Vec<&str> = tcs_core::Risk::ALL.iter().map(|r| r.name()).collect();
            want.push("any");
            assert_eq!(names, want);
            for pr in level["risks"].as_array().unwrap() {
                let risk = pr["risk"].as_str().unwrap();
                let mut tab = [0u64; 4];
                for j in 0..SAMPLES {
                    let a = flagged(&recs[t * SAMPLES + j], risk, &counted);
                    let b = flagged(&recs[(v * LEVELS + t) * SAMPLES + j], risk, &counted);
                    tab[match (a, b) {
                        (true, true) => 0,
                        (true, false) => 1,
                        (false, true) => 2,
                        (false, false) => 3,
                    }] += 1;
                }
                let got = [&pr["both"], &pr["reference_only"], &pr["variant_only"], &pr["neither"]]
                    .map(|x| x.as_u64().unwrap());
                assert_eq!(got, tab, "{} level {t} {risk}", VARIANTS[v]);
                assert_eq!(pr["n_pairs"], SAMPLES as u64);
                let n = SAMPLES as f64;
                assert_eq!(pr["p_reference"].as_f64().unwrap(), (tab[0] + tab[1]) as f64 / n);
                assert_eq!(pr["p_variant"].as_f64().unwrap(), (tab[0] + tab[2]) as f64 / n);
                let d = pr["difference"].as_f64().unwrap();
                assert_eq!(d, (tab[2] as f64 - tab[1] as f64) / n);
                let [lo, hi] = [pr["difference_ci95"][0].as_f64().unwrap(), pr["difference_ci95"][1].as_f64().unwrap()];
                assert!(-1.0 <= lo && lo <= d && d <= hi && hi <= 1.0, "{lo} {d} {hi}");
                assert_eq!(
                    pr["mcnemar_p"].as_f64().unwrap(),
                    tcs_campaign::outputs::stats::mcnemar_exact_p(tab[1], tab[2])
                );
                if risk == "collision" {
                    // Nested verdicts: a stricter threshold never clears a
                    // run that the reference flags, a looser one never flags
                    // a run that the reference clears.
                    match VARIANTS[v] {
                        "stricter" => assert_eq!(tab[1], 0, "level {t}: {tab:?}"),
                        "looser" => assert_eq!(tab[2], 0, "level {t}: {tab:?}"),
                        _ => unreachable!(),
                    }
                    discordant[k] += tab[1] + tab[2];
                    // A pair that neither threshold ends is the same run.
                    for j in 0..SAMPLES {
                        let (a, b) = (&recs[t * SAMPLES + j], &recs[(v * LEVELS + t) * SAMPLES + j]);
                        if a["risks"]["collision"].is_null() && b["risks"]["collision"].is_null() {
                            assert_eq!(a["margins"], b["margins"], "{} level {t} sample {j}", VARIANTS[v]);
                        }
                    }
                }
            }
        }
    }
    assert!(discordant.iter().all(|d| *d > 0), "the thresholds change no verdict: {discordant:?}");
    // The summary has each variant's margins too.
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["variants"].as_array().unwrap().len(), 3);
    assert_eq!(summary["thrust_levels"], summary["variants"][0]["thrust_levels"]);
    // runs.csv: a `variant` column after `index`.
    let csv = String::from_utf8(read(&out.join("runs.csv"))).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("index,variant,thrust_n,sample,"));
    assert!(lines.nth(SAMPLES * LEVELS).unwrap().starts_with(&format!("{},stricter,0.5,0,", SAMPLES * LEVELS)));
    // The terminal table: each variant, then the comparison.
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&out)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("variant reference (reference):") && text.contains("variant looser:"), "{text}");
    assert!(text.contains("paired against reference"), "{text}");
}

/// A journal cut in the middle of the second variant (a torn last line
/// included) resumes to the bytes of the uninterrupted run; the shards of a
/// sharded run merge to them as well; a dry run writes the same draws with
/// the variant's name; `rerun` of a variant's run reproduces it.
#[test]
fn resume_shards_dry_run_and_rerun_keep_the_variants() {
    let dir = tmpdir("variants-resume");
    let file = write_campaign(&dir, PAIRS);
    let reference = dir.join("ref");
    run_campaign(&file, &reference, &[]);

    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::copy(reference.join("manifest.json"), cut.join("manifest.json")).unwrap();
    let text = String::from_utf8(read(&reference.join("runs.jsonl"))).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let keep = LEVELS * SAMPLES + 5;
    let mut torn = lines[..keep].join("\n") + "\n";
    torn += &lines[keep][..lines[keep].len() / 2];
    std::fs::write(cut.join("runs.jsonl"), torn).unwrap();
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&cut), "--resume", "--threads", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("{} runs made ({keep} already done, a torn last line dropped)", RUNS - keep)),
        "{stdout}"
    );
    assert_same(&reference, &cut);

    // A journal line with another variant's name at an index is refused.
    let bad = dir.join("relabelled");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(reference.join("manifest.json"), bad.join("manifest.json")).unwrap();
    // (Sealed again: the draw check behind the seal must catch it.)
    let mut first: Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(first["variant"], "reference");
    first["variant"] = "looser".into();
    let relabelled = common::reseal(&first) + "\n" + &lines[1..3].join("\n") + "\n";
    std::fs::write(bad.join("runs.jsonl"), relabelled).unwrap();
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&bad), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("field `variant` of run 0"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let sharded = dir.join("sharded");
    for k in 1..=3 {
        run_campaign(&file, &sharded, &["--shard", &format!("{k}/3")]);
    }
    let merged = dir.join("merged");
    let r = tcs(&["campaign", "merge", s(&sharded), "--out", s(&merged)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_same(&reference, &merged);

    let dry = dir.join("dry");
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&dry), "--dry-run", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let planned = journal_named(&dry, "samples.jsonl");
    let done = journal(&reference);
    assert_eq!(planned.len(), RUNS);
    for (p, d) in planned.iter().zip(&done) {
        assert_eq!((&p["index"], &p["variant"], &p["sample"]), (&d["index"], &d["variant"], &d["sample"]));
        assert_eq!(p["values"].to_string(), d["values"].to_string());
    }

    let index = 2 * LEVELS * SAMPLES + SAMPLES + 3; // looser, F = 2 N, sample 3
    let o = tcs(&["campaign", "rerun", s(&reference), "--index", &index.to_string(), "--out", s(&dir.join("rerun"))]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains(&format!("run {index} (variant looser): thrust 2 N, sample 3")), "{stdout}");
    assert!(stdout.contains(&format!("run {index} reproduced")), "{stdout}");
    let scenario = json(&dir.join("rerun/scenario.json"));
    assert_eq!(scenario["thresholds"]["collision_distance_m"], 95.0);
}

fn journal_named(dir: &Path, name: &str) -> Vec<Value> {
    String::from_utf8(read(&dir.join(name))).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn bad(variants: &str, expect: &[&str]) {
    let dir = tmpdir("variants-bad");
    let text = format!(
        r#"{{"name": "b", "seed": 1, "samples": 3, "thrust_n": [0.5], "base": {{"duration_s": 20}},
            "dispersions": {{"deviation.target_rate_deg_s.z": {{"uniform": [0, 1]}}}}, "variants": {variants}}}"#
    );
    let file = write_campaign(&dir, &text);
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&dir.join("o"))]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("campaign.json"), "names the file: {e}");
    for x in expect {
        assert!(e.contains(x), "expected {x:?} in: {e}");
    }
    assert!(!dir.join("o/runs.jsonl").exists(), "a bad variant runs nothing");
}

/// A bad variant is exit 2 before any run, naming the variant and the
/// override's path.
#[test]
fn bad_variants_are_refused_naming_the_field() {
    bad(
        r#"[{"name": "a", "overrides": {}}, {"name": "b", "overrides": {"params.nope": 1}}]"#,
        &["variants[1].overrides.params.nope", "unknown field `nope`"],
    );
    bad(
        r#"[{"name": "a", "overrides": {}}, {"name": "b", "overrides": {"params.node_mass_kg": "heavy"}}]"#,
        &["variants[1].overrides.params.node_mass_kg"],
    );
    bad(r#"[{"name": "a", "overrides": {"params.node_mass_kg": -1}}]"#, &["variants[0]", "node_mass_kg"]);
    bad(
        r#"[{"name": "a", "overrides": {"params.node_mass_kg.x": 1}}]"#,
        &["variants[0].overrides.params.node_mass_kg.x"],
    );
    bad(r#"[{"name": "a", "overrides": {"thrust_n": 1}}]"#, &["variants[0].overrides.thrust_n"]);
    bad(
        r#"[{"name": "a", "overrides": {"deviation.target_rate_deg_s.z": 1}}]"#,
        &["variants[0].overrides.deviation.target_rate_deg_s.z", "dispersed"],
    );
    // A whole vector or section holding the dispersed path (the draws
    // would replace its z and keep its x and y: half applied).
    bad(
        r#"[{"name": "a", "overrides": {"deviation.target_rate_deg_s": [1, 1, 1]}}]"#,
        &["variants[0].overrides.deviation.target_rate_deg_s", "holds the dispersed `deviation.target_rate_deg_s.z`"],
    );
    bad(
        r#"[{"name": "a", "overrides": {"deviation": {}}}]"#,
        &["variants[0].overrides.deviation", "holds the dispersed"],
    );
    // A path that only starts with the same letters is not covered.
    let ok = tmpdir("variants-prefix");
    let text = r#"{"name": "p", "seed": 1, "samples": 2, "thrust_n": [0.5], "base": {"duration_s": 20},
        "dispersions": {"deviation.tug_rate_deg_s.z": {"uniform": [0, 0.1]}},
        "variants": [{"name": "a", "overrides": {"deviation.tug_euler_deg": [1, 0, 0]}}]}"#;
    let file = write_campaign(&ok, text);
    let o = tcs(&["campaign", "run", s(&file), "--out", s(&ok.join("o")), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    bad(r#"[{"name": "a"}, {"name": "a"}]"#, &["variants[1].name", "also the name of variants[0]"]);
    bad(r#"[{"name": "a/b"}]"#, &["variants[0].name"]);
    bad(r#"[]"#, &["variants", "1 to 16"]);
    let many: Vec<String> = (0..17).map(|i| format!(r#"{{"name": "v{i}"}}"#)).collect();
    bad(&format!("[{}]", many.join(",")), &["variants", "got 17"]);
    bad(r#"[{"name": "a", "overides": {}}]"#, &["overides"]);
    let deep = vec!["params"; 40].join(".");
    bad(
        &format!(r#"[{{"name": "a", "overrides": {{"{deep}": 1}}}}]"#),
        &["variants[0].overrides.params.params", "at most 32 parts"],
    );
    let many: Vec<String> = (0..1001).map(|i| format!(r#""name{i}": 1"#)).collect();
    bad(
        &format!(r#"[{{"name": "a", "overrides": {{{}}}}}]"#, many.join(",")),
        &["variants[0].overrides", "at most 1000 overrides"],
    );
    // Runs beyond the limit: 1 000 001 samples × 5 levels is within it,
    // × 2 variants is not (the run is killed after 30 s if it starts).
    let big = r#"{"name": "b", "seed": 1, "samples": 1000001, "thrust_n": [0.5, 1, 2, 4, 8], "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}}, "variants": [{"name": "a"}, {"name": "b"}]}"#;
    let dir = tmpdir("variants-big");
    let f = write_campaign(&dir, big);
    let (status, _, e, _) = common::tcs_limited(
        &["campaign", "run", s(&f), "--out", s(&dir.join("o"))],
        None,
        std::time::Duration::from_secs(30),
    );
    assert_eq!(status.and_then(|s| s.code()), Some(2), "{e}");
    assert!(e.contains("1000001 samples × 5 thrust levels × 2 variants exceeds the limit of 10000000 runs"), "{e}");
}

/// The whole sections of an override: an array at a vector's path, a
/// number at one component, and a null where the scenario takes one.
#[test]
fn overrides_set_arrays_components_and_nulls() {
    let dir = tmpdir("variants-values");
    let text = r#"{"name": "v", "seed": 3, "samples": 2, "thrust_n": [1], "base": {"duration_s": 20},
        "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}},
        "variants": [
          {"name": "base", "overrides": {"params.tether_stiffness_n_m": 900.0, "after_rupture": "end"}},
          {"name": "vec", "overrides": {"params.tug_control_moment_n_m": [0, 0, 0.01], "params.bridle_points_m.0.x": 1.5,
                                        "params.tether_stiffness_n_m": null, "after_rupture": "cut"}}
        ]}"#;
    let file = write_campaign(&dir, text);
    let out = dir.join("o");
    run_campaign(&file, &out, &[]);
    let o = tcs(&["campaign", "rerun", s(&out), "--index", "3", "--out", s(&dir.join("r"))]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let sc = json(&dir.join("r/scenario.json"));
    assert_eq!(sc["params"]["tug_control_moment_n_m"], serde_json::json!([0.0, 0.0, 0.01]));
    assert_eq!(sc["params"]["bridle_points_m"][0][0], 1.5);
    assert!(sc["params"]["tether_stiffness_n_m"].is_null());
    assert_eq!(sc["after_rupture"], "cut");
    let o = tcs(&["campaign", "rerun", s(&out), "--index", "0", "--out", s(&dir.join("r0"))]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(json(&dir.join("r0/scenario.json"))["params"]["tether_stiffness_n_m"], 900.0);
}

/// `tcs report` of a campaign with variants: the figure of P(risk) per
/// variant and thrust (one series per variant, the risk map's numbers, with
/// its data file), and the paired comparison as a table of the HTML report.
#[test]
fn report_shows_each_variant_and_the_comparison() {
    let dir = tmpdir("variants-report");
    let file = write_campaign(&dir, PAIRS);
    let out = dir.join("o");
    run_campaign(&file, &out, &[]);
    let o = tcs(&["report", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let map = json(&out.join("risk_map.json"));
    for risk in ["any", "collision"] {
        let stem = format!("prisk_variants_{risk}");
        for ext in ["svg", "png"] {
            assert!(out.join(format!("figures/{stem}.{ext}")).exists(), "{stem}.{ext}");
        }
        let data = json(&out.join(format!("figures/{stem}.json")));
        let series = data["series"].as_array().unwrap();
        assert_eq!(series.len(), 3);
        assert_eq!(series[1]["name"], "stricter");
        for (v, sr) in series.iter().enumerate() {
            for (t, pt) in sr["points"].as_array().unwrap().iter().enumerate() {
                let want = &map["variants"][v]["thrust_levels"][t]["risks"][risk];
                assert_eq!(pt[1], want["probability"], "{stem} series {v} level {t}");
                let band = &data["bands"][v]["points"][t];
                assert_eq!((&band[1], &band[2]), (&want["wilson95"][0], &want["wilson95"][1]));
            }
        }
    }
    // No figure of a risk that no variant shows.
    assert!(!out.join("figures/prisk_variants_rupture.json").exists());
    let html = String::from_utf8(read(&out.join("report.html"))).unwrap();
    assert!(html.contains("Paired comparison against reference"), "no comparison table");
    assert!(html.contains("<th>McNemar p</th>"));
    // stricter at 2 N: 0 reference-only, 4 variant-only collision pairs (see the known-answer test).
    let risks = map["comparison"]["variants"][0]["thrust_levels"][1]["risks"].as_array().unwrap();
    let pr = risks.iter().find(|r| r["risk"] == "collision").unwrap();
    let row = format!(
        "<td>stricter</td><td>2.0</td><td>collision</td><td>16</td><td>{:.1}%</td><td>{:.1}%</td>",
        100.0 * pr["p_reference"].as_f64().unwrap(),
        100.0 * pr["p_variant"].as_f64().unwrap()
    );
    assert!(html.contains(&row), "{row}");
    assert!(html.contains("<th>variant</th><th>thrust (N)</th><th>n</th>"));
}

/// `tcs regress` compares variant by variant: a change in a non-reference
/// variant alone (the top-level levels, the reference's, unchanged) is a
/// significant change naming the variant; two runs of the file are no
/// change. `tcs campaign rank` ranks each variant's levels on its own runs.
#[test]
fn regress_and_rank_go_variant_by_variant() {
    let dir = tmpdir("variants-regress");
    let file = write_campaign(&dir, PAIRS);
    let (a, b) = (dir.join("a"), dir.join("b"));
    run_campaign(&file, &a, &[]);
    run_campaign(&file, &b, &["--threads", "1"]);
    let o = tcs(&["regress", "--baseline", s(&a), "--current", s(&b)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    // 3 variants × 2 levels × (7 risks + any): 48 proportion tests; paired
    // (both folders hold their runs): 3 × 2 × (7 risks + 16 margins) = 138.
    assert!(text.contains("48 proportion and 138 paired tests") && text.contains("no significant change"), "{text}");
    // A baseline whose paired comparison of the variants was removed is a
    // damaged output, not one to compare without it.
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    for n in ["risk_map.json", "summary.json", "campaign.json", "manifest.json", "runs.jsonl"] {
        std::fs::copy(a.join(n), cut.join(n)).unwrap();
    }
    let mut m = json(&cut.join("risk_map.json"));
    m.as_object_mut().unwrap().remove("comparison");
    std::fs::write(cut.join("risk_map.json"), m.to_string()).unwrap();
    let o = tcs(&["regress", "--baseline", s(&cut), "--current", s(&b)]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("risk_map.json comparison"), "{e}");

    // The stricter variant's collisions at 0.5 N vanish in `b`.
    let p = b.join("risk_map.json");
    let mut map = json(&p);
    let stat = &mut map["variants"][1]["thrust_levels"][0]["risks"]["collision"];
    assert_eq!(stat["count"], 10, "the known answer moved: {stat}");
    *stat = serde_json::json!({"count": 0, "probability": 0.0, "wilson95": [0.0, 0.2]});
    std::fs::write(&p, serde_json::to_string_pretty(&map).unwrap()).unwrap();
    let report = dir.join("regress.json");
    let o = tcs(&["regress", "--baseline", s(&a), "--current", s(&b), "--json", s(&report)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("stricter/collision"), "{text}");
    let r = json(&report);
    let sig = r["significant"].as_array().unwrap();
    assert!(sig.iter().all(|t| t["variant"] == "stricter"), "{sig:?}");
    assert!(sig.iter().any(|t| t["risk"] == "collision" && t["baseline"] == serde_json::json!([10, 16])));

    // A risk map whose top level is not its reference's, or with no
    // variants listed, is not comparable (exit 2): neither can hide a level.
    for (edit, why) in [("top", "not the reference variant's"), ("empty", "1 to 16 variants, got 0")] {
        let mut m = json(&a.join("risk_map.json"));
        match edit {
            "top" => m["thrust_levels"][0]["risks"]["any"]["count"] = serde_json::json!(0),
            _ => m["variants"] = serde_json::json!([]),
        }
        let c = dir.join(format!("bad-{edit}"));
        std::fs::create_dir_all(&c).unwrap();
        std::fs::copy(a.join("summary.json"), c.join("summary.json")).unwrap();
        std::fs::write(c.join("risk_map.json"), serde_json::to_string(&m).unwrap()).unwrap();
        let o = tcs(&["regress", "--baseline", s(&a), "--current", s(&c)]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{edit}: {e}");
        assert!(e.contains(why), "{edit}: {e}");
    }

    let o = tcs(&["campaign", "rank", s(&a)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("variant looser, 2 N (16 runs)"), "{text}");
    let rank = json(&a.join("rank.json"));
    let levels = rank["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 6);
    for (k, l) in levels.iter().enumerate() {
        assert_eq!(l["variant"], VARIANTS[k / LEVELS]);
        assert_eq!(l["runs"], SAMPLES as u64);
    }
}

/// Without `variants` nothing new is written: no `variant` in the records,
/// no `variants` or `comparison` in risk_map.json and summary.json, no
/// `variant` column (the committed nightly baseline, byte for byte, is
/// `tests/it/regress.rs`'s and `scripts/nightly.sh`'s check).
#[test]
fn without_variants_the_outputs_have_no_variant_fields() {
    let dir = tmpdir("variants-none");
    let plain = PAIRS.split("\"variants\"").next().unwrap().trim_end().trim_end_matches(',').to_string() + "\n}";
    let file = write_campaign(&dir, &plain);
    let out = dir.join("o");
    run_campaign(&file, &out, &[]);
    let recs = journal(&out);
    assert_eq!(recs.len(), LEVELS * SAMPLES);
    assert!(recs.iter().all(|r| r.get("variant").is_none()));
    let map = json(&out.join("risk_map.json"));
    assert!(map.get("variants").is_none() && map.get("comparison").is_none());
    assert!(json(&out.join("summary.json")).get("variants").is_none());
    assert!(String::from_utf8(read(&out.join("runs.csv"))).unwrap().starts_with("index,thrust_n,sample,"));
    // The reference variant with no overrides runs what the plain campaign runs.
    let with = dir.join("with");
    let file = write_campaign(&dir, PAIRS);
    run_campaign(&file, &with, &[]);
    let vrecs = journal(&with);
    for (a, b) in recs.iter().zip(&vrecs) {
        for k in ["index", "thrust_n", "sample", "values", "risks", "margins", "solver"] {
            assert_eq!(a[k], b[k], "run {}: {k}", a["index"]);
        }
    }
    assert_eq!(map["thrust_levels"], json(&with.join("risk_map.json"))["thrust_levels"]);
}
