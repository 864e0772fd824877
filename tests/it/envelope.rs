//! `tcs envelope`: critical magnitudes against the paper's thresholds,
//! non-monotone boundaries, the probabilistic envelope's binomial bound,
//! determinism across threads.

use crate::common::tmpdir;

use std::path::Path;
use std::process::Command;

fn envelope(file: &Path, out: &Path, threads: &str) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["envelope", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--threads", threads, "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(out.join("envelope.json")).unwrap()).unwrap()
}

/// The paper (Fig. 12, F = 2 N): 0.81 m/s brings the bodies within 20 m,
/// 5.5 m/s reaches the rupture load. The envelope's critical magnitudes must
/// lie below those example values (the examples show the risk) and near
/// them: the engine's bisected thresholds, 0.742 and 5.28 m/s (README), to
/// the axis tolerance of 0.01 m/s (collision located within 400 s runs).
const LONGITUDINAL: &str = r#"{
  "name": "t_longitudinal",
  "thrust_n": [2],
  "base": {"duration_s": 400},
  "risks": ["collision", "rupture", "intertwist", "spin"],
  "axes": [{"name": "longitudinal velocity, away", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s",
            "direction": -1, "range": [0, 6], "scan_points": 7, "tolerance": 0.01}],
  "probabilistic": {"campaign": {"name": "p", "seed": 3, "samples": 20, "thrust_n": [2], "base": {"duration_s": 200},
     "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0, "std": 0.5}}}},
     "scales": [0.25, 1, 2], "target": 0.2, "risks": ["collision", "rupture"]}
}"#;

#[test]
fn paper_fig12_collision_and_rupture_thresholds() {
    let dir = tmpdir("long");
    let file = dir.join("env.json");
    std::fs::write(&file, LONGITUDINAL).unwrap();
    let r1 = envelope(&file, &dir.join("t1"), "1");
    let r2 = envelope(&file, &dir.join("t2"), "2");
    assert_eq!(
        std::fs::read(dir.join("t1/envelope.json")).unwrap(),
        std::fs::read(dir.join("t2/envelope.json")).unwrap()
    );
    assert_eq!(r1, r2);
    let a = &r1["axes"][0];
    let collision = a["per_risk"]["collision"]["critical"].as_f64().unwrap();
    let rupture = a["per_risk"]["rupture"]["critical"].as_f64().unwrap();
    println!("collision from {collision} m/s, rupture from {rupture} m/s");
    assert!(collision < 0.81 && (collision - 0.742).abs() < 0.02, "{collision}");
    assert!(rupture < 5.5 && (rupture - 5.28).abs() < 0.03, "{rupture}");
    assert_eq!(a["any"]["risk"], "collision");
    let br = a["per_risk"]["collision"]["switches"][0]["bracket"].as_array().unwrap();
    assert!(br[1].as_f64().unwrap() - br[0].as_f64().unwrap() <= 0.01 + 1e-12);
    // Probabilistic envelope: with zero failures the bound is 1 − 0.05^(1/n).
    let p = &r1["probabilistic"][0];
    let s0 = &p["scales"][0];
    assert_eq!(s0["failures"], 0);
    let n = s0["n"].as_f64().unwrap();
    assert!((s0["upper95"].as_f64().unwrap() - (1.0 - 0.05f64.powf(1.0 / n))).abs() < 1e-12);
    let max_scale = p["max_scale"].as_f64().unwrap();
    for s in p["scales"].as_array().unwrap() {
        let below = s["upper95"].as_f64().unwrap() < 0.2;
        assert_eq!(s["below_target"].as_bool().unwrap(), below);
        if s["scale"].as_f64().unwrap() <= max_scale {
            assert!(below);
        }
    }
    let md = std::fs::read_to_string(dir.join("t1/envelope.md")).unwrap();
    assert!(md.contains("| longitudinal velocity, away (m/s) | 0.7") && md.contains("(collision, t ="), "{md}");
}

/// Fig. 6 at 0.5 N: ψ1 exceeds 90° from about 1.27 °/s, but not at 2.5 °/s
/// (the paper-sweep campaign: ψ1 max 60°): the scan must report both the
/// safe→unsafe and the unsafe→safe switch of intertwist.
#[test]
fn non_monotone_intertwist_boundary_is_reported() {
    let dir = tmpdir("spin");
    let file = dir.join("env.json");
    std::fs::write(
        &file,
        r#"{"name": "t_spin", "thrust_n": [0.5], "base": {"duration_s": 3000}, "risks": ["intertwist"],
            "axes": [{"name": "target spin", "field": "deviation.target_rate_deg_s.z", "unit": "deg/s",
                      "range": [0, 2.75], "scan_points": 12, "tolerance": 0.02}]}"#,
    )
    .unwrap();
    let r = envelope(&file, &dir.join("out"), "2");
    let sw = r["axes"][0]["any"]["switches"].as_array().unwrap();
    println!("{sw:?}");
    assert!(sw.len() >= 2, "{sw:?}");
    assert_eq!(sw[0]["kind"], "safe_to_unsafe");
    let first = sw[0]["magnitude"].as_f64().unwrap();
    assert!((first - 1.27).abs() < 0.05, "{first}");
    assert!(sw.iter().any(|s| s["kind"] == "unsafe_to_safe"));
    assert_eq!(r["axes"][0]["any"]["critical"].as_f64().unwrap(), first);
}

#[test]
fn envelope_validation_names_the_field() {
    let dir = tmpdir("bad");
    let file = dir.join("env.json");
    std::fs::write(&file, r#"{"name": "b", "thrust_n": [1], "axes": [{"name": "a", "field": "deviation.nope", "unit": "", "range": [0, 1], "tolerance": 0.1}]}"#).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_tcs")).args(["envelope", file.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("env.json") && e.contains("axes[0].field") && e.contains("deviation.nope"), "{e}");
    std::fs::write(&file, r#"{"name": "b", "thrust_n": [1], "risks": ["boom"]}"#).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_tcs")).args(["envelope", file.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown risk `boom`"));
}

/// The risk-verdicts issue's example: longitudinal velocity (target moving
/// away) at 0.5 N with a coarse scan of 6 points over 0–7 m/s. The scan
/// sees only collisions and ruptures; the narrow intertwist band near
/// 0.08–0.37 m/s is found by the bisection of the first switch. Every
/// probe serves every risk, so: each risk's critical value is the smallest
/// magnitude at which any probe saw it, bracketed below by the largest
/// probe clean of it; `any` is the minimum over the counted risks; and the
/// intertwist band's end (collisions end those runs first) is flagged
/// non-monotone. A ray of a plane along the same axis gives the same
/// boundary.
#[test]
fn every_probe_serves_every_risk() {
    let dir = tmpdir("pool");
    let file = dir.join("env.json");
    let axis = r#"{"name": "longitudinal, away", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s",
                   "direction": -1, "range": [0, 7], "scan_points": 6, "tolerance": 0.01}"#;
    let other = r#"{"name": "transversal", "field": "deviation.rel_velocity_m_s.x", "unit": "m/s",
                    "range": [0, 1], "scan_points": 6, "tolerance": 0.01}"#;
    std::fs::write(
        &file,
        format!(
            r#"{{"name": "t_pool", "thrust_n": [0.5], "base": {{"duration_s": 1500}},
                "risks": ["collision", "rupture", "intertwist", "spin"],
                "axes": [{axis}, {other}],
                "planes": [{{"name": "p", "x": {axis}, "y": {other}, "rays": 2, "scan_points": 6, "tolerance": 0.001}}]}}"#
        ),
    )
    .unwrap();
    let r = envelope(&file, &dir.join("out"), "2");
    for a in r["axes"].as_array().unwrap() {
        let probes = a["probes"].as_array().unwrap();
        let mags: Vec<f64> = probes.iter().map(|p| p["magnitude"].as_f64().unwrap()).collect();
        assert!(mags.windows(2).all(|w| w[0] < w[1]), "probes sorted and distinct");
        let seen = |risk: &str, p: &serde_json::Value| {
            p["failure"].is_string() || p["risks"].as_array().unwrap().iter().any(|x| x == risk)
        };
        let mut min_any: Option<f64> = None;
        for (risk, b) in a["per_risk"].as_object().unwrap() {
            let first = probes.iter().position(|p| seen(risk, p));
            let crit = b["critical"].as_f64();
            assert_eq!(crit, first.map(|i| mags[i]), "{risk}: critical is the smallest magnitude that saw it");
            if let Some(i) = first {
                let below = b["bracket"][0].as_f64();
                assert_eq!(below, (i > 0).then(|| mags[i - 1]), "{risk}: bracketed by the probe below");
                min_any = Some(min_any.map_or(mags[i], |m: f64| m.min(mags[i])));
            }
            let flips = probes.windows(2).filter(|w| seen(risk, &w[0]) && !seen(risk, &w[1])).count();
            assert_eq!(b["non_monotone"].as_bool().unwrap(), flips > 0, "{risk}");
        }
        assert_eq!(a["any"]["critical"].as_f64(), min_any, "any = min over the counted risks");
    }
    let a = &r["axes"][0];
    let it = a["per_risk"]["intertwist"]["critical"].as_f64().unwrap();
    println!("intertwist from {it} m/s; any {}", a["any"]["critical"]);
    assert!((it - 0.078).abs() < 0.011, "{it}: the README's 0.078 m/s at 0.5 N, to the tolerance");
    assert_eq!(a["any"]["risk"], "intertwist");
    assert!(a["per_risk"]["intertwist"]["non_monotone"].as_bool().unwrap());
    // The plane's ray along the x axis (angle 0) is the same axis.
    let ray = &r["planes"][0]["rays"][0];
    assert_eq!(ray["angle_deg"], 0.0);
    let x = ray["point"][0].as_f64().unwrap().abs();
    assert!((x - it).abs() < 0.011, "ray boundary {x} vs axis {it}");
    let md = std::fs::read_to_string(dir.join("out/envelope.md")).unwrap();
    assert!(md.contains("## Non-monotone boundaries") && md.contains("intertwist | unsafe from 0.07"), "{md}");
}
