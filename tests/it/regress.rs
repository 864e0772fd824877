//! `tcs regress`: a physics change is flagged, a rerun of the same code is
//! not (its outputs are byte-identical), another campaign is refused.

use crate::common;

use crate::common::{tcs, tmpdir};

use std::path::{Path, PathBuf};
use std::process::Output;

const CAMPAIGN: &str = r#"{
  "name": "reg",
  "seed": 99,
  "samples": 60,
  "thrust_n": [0.5, 2],
  "sampler": "latin_hypercube",
  "base": {"duration_s": 300 PARAMS},
  "dispersions": {
    "deviation.target_rate_deg_s.z": {"uniform": [0, 2]},
    "deviation.rel_velocity_m_s.y": {"uniform": [-1.5, 0.3]}
  },
  "risk_map": [{"field": "deviation.rel_velocity_m_s.y", "bins": 3}]
}"#;

fn run(dir: &Path, name: &str, params: &str) -> PathBuf {
    let file = dir.join(format!("{name}.json"));
    std::fs::write(&file, CAMPAIGN.replace(" PARAMS", params)).unwrap();
    let out = dir.join(name);
    let o = tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn regress(a: &Path, b: &Path) -> Output {
    tcs(&["regress", "--baseline", a.to_str().unwrap(), "--current", b.to_str().unwrap()])
}

/// Rewrites the campaign hash of an output folder: this makes the outputs of
/// a modified scenario stand for "the same campaign file run by a changed
/// engine", which is what a nightly regression must catch.
fn adopt_hash(dir: &Path, hash: &str) {
    for f in ["risk_map.json", "summary.json"] {
        let p = dir.join(f);
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        v["campaign"]["hash"] = hash.into();
        std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    }
}

#[test]
fn rerun_is_not_flagged_physics_change_is_and_other_campaign_is_refused() {
    let dir = tmpdir("all");
    let a = run(&dir, "a", "");
    let b = run(&dir, "b", "");
    for f in ["risk_map.json", "summary.json", "runs.jsonl"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    let o = regress(&a, &b);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no significant change"));

    // Tether stiffness ×1.5 (589.05 → 883.57 N/m): peak tensions grow ~√1.5.
    let c = run(&dir, "c", r#", "params": {"tether_stiffness_n_m": 883.57}"#);
    // Same draws: only the physics differs.
    let values = |d: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(d.join("runs.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["values"].clone())
            .collect()
    };
    assert_eq!(values(&a), values(&c));
    let map: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("risk_map.json")).unwrap()).unwrap();
    adopt_hash(&c, map["campaign"]["hash"].as_str().unwrap());
    let o = regress(&a, &c);
    let out = String::from_utf8_lossy(&o.stdout);
    println!("{out}");
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("tether_tension_max_n"), "{out}");

    // Node mass 1 → 10 kg, likewise.
    let d = run(&dir, "d", r#", "params": {"node_mass_kg": 10}"#);
    adopt_hash(&d, map["campaign"]["hash"].as_str().unwrap());
    assert_eq!(regress(&a, &d).status.code(), Some(1));

    // A different campaign (other seed) is not comparable.
    let other = dir.join("other.json");
    std::fs::write(&other, CAMPAIGN.replace(" PARAMS", "").replace("\"seed\": 99", "\"seed\": 98")).unwrap();
    let e = dir.join("e");
    assert!(tcs(&["campaign", "run", other.to_str().unwrap(), "--out", e.to_str().unwrap(), "--quiet"])
        .status
        .success());
    let o = regress(&a, &e);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("different campaigns"));
    // Bad input is exit 2 too.
    assert_eq!(regress(&a, &dir.join("missing")).status.code(), Some(2));
}

/// The committed nightly baseline belongs to `campaigns/nightly.json` as it
/// is now: a campaign edit without a baseline refresh fails here.
#[test]
fn committed_nightly_baseline_matches_the_campaign_file() {
    let base = common::repo().join("reports/baselines/nightly");
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(base.join("manifest.json")).unwrap()).unwrap();
    let text = std::fs::read_to_string(common::repo().join("campaigns/nightly.json")).unwrap();
    let c = tcs_campaign::Campaign::new(serde_json::from_str(&text).unwrap()).unwrap();
    assert_eq!(m["campaign_hash"], c.hash.as_str(), "refresh the baseline: scripts/nightly.sh --refresh-baseline");
    assert_eq!(m["complete"], true);
    let map: serde_json::Value = serde_json::from_slice(&std::fs::read(base.join("risk_map.json")).unwrap()).unwrap();
    // Every risk occurs with non-zero probability at some thrust level.
    for r in tcs_core::Risk::ALL.map(|r| r.name()) {
        let any = map["thrust_levels"].as_array().unwrap().iter().any(|l| l["risks"][r]["count"].as_u64().unwrap() > 0);
        assert!(any, "risk {r} never occurs in the nightly campaign");
    }
}

fn regress_args(a: &Path, b: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["regress", "--baseline", a.to_str().unwrap(), "--current", b.to_str().unwrap()];
    args.extend_from_slice(extra);
    tcs(&args)
}

/// The gate tells the engine's chaos from a change, both ways. The
/// baseline is calibrated (`--calibrate`: two replicas with every initial
/// state perturbed by 1e-9 relative); a campaign that differs only by a
/// tighter, contract-keeping tolerance (rtol = atol = 5e-9 against the
/// default) passes `--across-tolerances`, its chaotic runs moved both ways;
/// the same campaign with the tether's stiffness × 1.3 (589.05 → 765.77
/// N/m) under the baseline's hash fails, and the report names the paired
/// signed-rank test on the tether tension, its median difference positive
/// at every thrust level (a stiffer spring stops the same relative motion
/// with a higher peak force). The quantile bounds, widened by the
/// order-statistic interval of 60 runs a level, need not see it: the
/// paired tests are the gate's sharp edge.
#[test]
fn the_calibrated_gate_passes_chaos_and_fails_a_planted_change() {
    let dir = tmpdir("gate");
    let a = run(&dir, "a", "");
    let o = tcs(&["regress", "--calibrate", a.to_str().unwrap(), "--members", "2", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let chaos: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("chaos.json")).unwrap()).unwrap();
    assert_eq!(chaos["members"], 2);
    assert!(!chaos["spreads"].as_array().unwrap().is_empty());

    let tight = run(&dir, "tight", r#", "tolerance": {"rtol": 5e-9, "atol": 5e-9}"#);
    let o = regress_args(&a, &tight, &["--across-tolerances"]);
    let out = String::from_utf8_lossy(&o.stdout);
    println!("{out}");
    assert_eq!(o.status.code(), Some(0), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("paired tests") && out.contains("chaos spread"), "{out}");
    // Without the flag the two campaigns are different campaigns.
    assert_eq!(regress_args(&a, &tight, &[]).status.code(), Some(2));

    let c = run(&dir, "stiff", r#", "params": {"tether_stiffness_n_m": 765.77}"#);
    let map: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("risk_map.json")).unwrap()).unwrap();
    adopt_hash(&c, map["campaign"]["hash"].as_str().unwrap());
    let json = dir.join("stiff.json.out");
    let o = regress_args(&a, &c, &["--json", json.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    println!("{out}");
    assert_eq!(o.status.code(), Some(1), "{out}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["chaos_calibrated"], true);
    let paired: Vec<(String, String)> = r["paired_significant"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["test"].as_str().unwrap().to_string(), t["quantity"].as_str().unwrap().to_string()))
        .collect();
    assert!(paired.contains(&("signed_rank".into(), "tether_tension_max_n".into())), "{paired:?}");
    let tension: Vec<f64> = r["paired_significant"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["quantity"] == "tether_tension_max_n")
        .map(|t| t["median_difference"].as_f64().unwrap())
        .collect();
    assert_eq!(tension.len(), 2, "{r}");
    assert!(tension.iter().all(|d| *d > 0.0), "{tension:?}");
    assert!(r["drifts"].as_array().unwrap().iter().all(|d| d["bound"].as_f64().unwrap() > 0.0), "{r}");
}

/// `--across-tolerances` compares campaigns that differ in their
/// tolerance only: any other difference is exit 2, naming the field.
#[test]
fn across_tolerances_names_the_first_other_difference() {
    let dir = tmpdir("across");
    let a = run(&dir, "a", "");
    let b = run(&dir, "b", r#", "tolerance": {"rtol": 1e-8}, "thresholds": {"collision_distance_m": 25}"#);
    let o = regress_args(&a, &b, &["--across-tolerances"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("`base.thresholds.collision_distance_m`") && err.contains("not only in"), "{err}");
}
