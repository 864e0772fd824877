//! `tcs report` and `tcs simulate --plot`: every figure of each kind is
//! written as SVG and PNG, the PNGs are not blank, and report.html is
//! self-contained (figures inlined, no external references).

use crate::common::{tcs, tmpdir};

use std::path::Path;

/// Decodes a PNG and returns (width, height, number of distinct colours).
pub fn png_stats(p: &Path) -> (u32, u32, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(p).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bpp = info.line_size / info.width as usize;
    let mut colours = std::collections::HashSet::new();
    for px in buf[..info.buffer_size()].chunks(bpp) {
        colours.insert(px.to_vec());
        if colours.len() > 64 {
            break;
        }
    }
    (info.width, info.height, colours.len())
}

/// A figure's data (figures/NAME.json).
fn fig_data(dir: &Path, name: &str) -> serde_json::Value {
    let p = dir.join("figures").join(format!("{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The points of a figure's series as (x, y).
fn points(series: &serde_json::Value) -> Vec<(f64, f64)> {
    series["points"].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect()
}

fn read_journal(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("runs.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn check_report(dir: &Path, expect: &[&str]) {
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(
        !html.contains("src=\"http") && !html.contains("href=\"http") && !html.contains("<link"),
        "external reference"
    );
    for name in expect {
        let svg = dir.join("figures").join(format!("{name}.svg"));
        let png = dir.join("figures").join(format!("{name}.png"));
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"), "{}", svg.display());
        let (w, h, colours) = png_stats(&png);
        assert!(w >= 600 && h >= 300 && colours > 8, "{}: {w}×{h}, {colours} colours", png.display());
        assert!(html.contains(&format!("id=\"fig-{name}\"")), "{name} not in report.html");
    }
    assert!(html.matches("<svg").count() >= expect.len());
}

#[test]
fn simulate_plot_draws_the_papers_time_histories() {
    let dir = tmpdir("sim");
    let scen = dir.join("s.json");
    std::fs::write(&scen, r#"{"name": "short case 3", "thrust_n": 2, "duration_s": 150, "deviation": {"rel_velocity_m_s": [0, -0.1, 0]}}"#).unwrap();
    let out = dir.join("out");
    let o =
        tcs(&["simulate", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--plot", "--sample-every", "0.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check_report(&out, &["tensions", "elongation", "swing", "euler", "psi", "distance"]);
}

#[test]
fn time_histories_end_at_the_collision_and_mark_every_first_risk() {
    let dir = tmpdir("sim_end");
    let scen = dir.join("s.json");
    std::fs::write(
        &scen,
        r#"{"name": "collides", "thrust_n": 2, "duration_s": 400, "deviation": {"rel_velocity_m_s": [0, -1.5, 0]}}"#,
    )
    .unwrap();
    let out = dir.join("out");
    let o = tcs(&["simulate", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--plot", "--sample-every", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["end_reason"], "collision");
    let t_end = m["risks"]["collision"].as_f64().unwrap();
    let risks: Vec<(String, f64)> =
        m["risks"].as_object().unwrap().iter().filter_map(|(k, v)| Some((k.replace('_', " "), v.as_f64()?))).collect();
    assert!(risks.len() >= 2, "{risks:?}");
    for name in ["tensions", "elongation", "swing", "euler", "psi", "distance"] {
        let d = fig_data(&out, name);
        assert_eq!(d["x_range"][1].as_f64(), Some(t_end), "{name}: the x range ends at the collision");
        for s in d["series"].as_array().unwrap() {
            assert!(points(s).iter().all(|p| p.0 <= t_end), "{name}");
        }
        // Every first-risk time is a marker.
        let ev: Vec<f64> = d["events"].as_array().unwrap().iter().map(|e| e[1].as_f64().unwrap()).collect();
        for (r, t) in &risks {
            assert!(ev.contains(t), "{name}: {r} at {t} not marked");
        }
    }
    // The distance on the scale of its motion: its y range is the data's
    // (D_safe is near here, so drawn).
    let d = fig_data(&out, "distance");
    let ys: Vec<f64> = points(&d["series"][0]).iter().map(|p| p.1).collect();
    let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, y| (a.0.min(*y), a.1.max(*y)));
    let yr = (d["y_range"][0].as_f64().unwrap(), d["y_range"][1].as_f64().unwrap());
    assert!(yr.0 <= lo && yr.1 >= hi && yr.1 - yr.0 < 1.2 * (hi - lo), "{yr:?} for data {lo}..{hi}");
}

#[test]
fn a_far_threshold_does_not_flatten_the_distance() {
    let dir = tmpdir("sim_far");
    let scen = dir.join("s.json");
    std::fs::write(&scen, r#"{"thrust_n": 2, "duration_s": 100}"#).unwrap();
    let out = dir.join("out");
    assert!(tcs(&["simulate", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--plot"]).status.success());
    let d = fig_data(&out, "distance");
    assert!(d["thresholds"].as_array().unwrap().is_empty(), "D_safe 20 m is far below a 100 m tether's motion");
    assert!(d["y_range"][0].as_f64().unwrap() > 50.0, "{}", d["y_range"]);
}

#[test]
#[expect(clippy::too_many_lines, reason = "one campaign report checked figure by figure")]
fn campaign_report_draws_prisk_heatmaps_cdfs_and_the_runs_to_look_at() {
    let dir = tmpdir("camp");
    let file = dir.join("c.json");
    std::fs::write(
        &file,
        r#"{"name": "rep", "seed": 2, "samples": 12, "thrust_n": [2, 10], "base": {"duration_s": 200},
            "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 2]}, "deviation.rel_velocity_m_s.y": {"uniform": [-2, 0.2]}},
            "risk_map": [{"field": "deviation.target_rate_deg_s.z", "bins": 2}, {"field": "deviation.rel_velocity_m_s.y", "bins": 2}]}"#,
    )
    .unwrap();
    let out = dir.join("out");
    assert!(tcs(&["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .status
        .success());
    let o = tcs(&["report", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check_report(
        &out,
        &[
            "prisk_thrust",
            "heatmap_any_2",
            "heatmap_any_10",
            "cdf_distance_min",
            "cdf_tension_max",
            "cdf_psi1_max",
            "cdf_tug_euler_max",
            "runs_to_look_at",
        ],
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("Risk probabilities (95% Wilson interval)"));
    // The runs to look at: the smallest distance of the journal, with its
    // index and the command that reruns it.
    let journal = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let (mut best, mut at) = (f64::INFINITY, 0);
    for l in journal.lines() {
        let r: serde_json::Value = serde_json::from_str(l).unwrap();
        let d = r["margins"]["distance_min_m"].as_f64().unwrap();
        if d < best {
            (best, at) = (d, r["index"].as_u64().unwrap());
        }
    }
    assert!(html.contains("Runs to look at"));
    let row = "<td>smallest distance_min_m</td><td>";
    let i = html.find(row).expect("a row for the smallest distance");
    let rest = &html[i + row.len()..];
    let cells: Vec<&str> = rest.split("</td><td>").take(3).collect();
    assert_eq!(cells[1], at.to_string(), "{rest:.300}");
    assert!(cells[2].contains("rel_velocity_m_s.y = "), "{}", cells[2]);
    assert!(html.contains(&format!("tcs campaign rerun {} --index {at} --plot", out.display())));

    // P(risk) against thrust: one point per thrust level and counted risk,
    // at the risk map's probability, its error bar the Wilson interval.
    let map: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("risk_map.json")).unwrap()).unwrap();
    let levels = map["thrust_levels"].as_array().unwrap();
    let p = fig_data(&out, "prisk_thrust");
    let mut names: Vec<String> =
        map["counted_risks"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    names.push("any".into());
    let series = p["series"].as_array().unwrap();
    assert_eq!(series.len(), names.len());
    for (si, (s, r)) in series.iter().zip(&names).enumerate() {
        let pts = points(s);
        assert_eq!(pts.len(), levels.len(), "{r}");
        for (pt, l) in pts.iter().zip(levels) {
            let f = l["thrust_n"].as_f64().unwrap();
            assert!((pt.0 - f).abs() < 0.05 * 8.0, "{r}: x {} for F = {f}", pt.0);
            assert_eq!(pt.1, l["risks"][r]["probability"].as_f64().unwrap(), "{r} at {f} N");
        }
        let band = &p["bands"][si]["points"];
        for (b, l) in band.as_array().unwrap().iter().zip(levels) {
            let w = l["risks"][r]["wilson95"].as_array().unwrap();
            assert_eq!((b[1].as_f64(), b[2].as_f64()), (w[0].as_f64(), w[1].as_f64()), "{r}");
        }
    }
    // Margin CDFs: per thrust level a non-decreasing step curve from 0 to
    // exactly 1, over the values of that level's runs.
    let runs = read_journal(&out);
    let cdf = fig_data(&out, "cdf_distance_min");
    let series = cdf["series"].as_array().unwrap();
    assert_eq!(series.len(), levels.len());
    for (s, l) in series.iter().zip(levels) {
        let f = l["thrust_n"].as_f64().unwrap();
        let pts = points(s);
        assert_eq!(pts.first().unwrap().1, 0.0);
        assert_eq!(pts.last().unwrap().1, 1.0);
        assert!(pts.windows(2).all(|w| w[1].1 >= w[0].1 && w[1].0 >= w[0].0), "{pts:?}");
        let mut want: Vec<f64> = runs
            .iter()
            .filter(|r| r["thrust_n"].as_f64() == Some(f))
            .map(|r| r["margins"]["distance_min_m"].as_f64().unwrap())
            .collect();
        want.sort_by(f64::total_cmp);
        let mut got: Vec<f64> = pts[1..].iter().map(|p| p.0).collect();
        got.dedup();
        want.dedup();
        assert_eq!(got, want, "F = {f}");
    }
    assert_eq!(cdf["vthresholds"][0][1].as_f64(), Some(20.0), "D_safe drawn (runs come near it)");
    // The runs to look at, rerun and overlaid: at most 8, each listed in the
    // table, each curve ending where its run ended (at its collision).
    let o = fig_data(&out, "runs_to_look_at");
    let panels = o["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 5);
    let dist = &panels[1]["series"];
    let overlaid = dist.as_array().unwrap();
    assert!(!overlaid.is_empty() && overlaid.len() <= 8);
    let mut collided = 0;
    for s in overlaid {
        let name = s["name"].as_str().unwrap();
        let idx: u64 = name.strip_prefix("run ").unwrap().split(':').next().unwrap().parse().unwrap();
        assert!(html.contains(&format!("--index {idx} --plot")), "{name} not in the table");
        let rec = runs.iter().find(|r| r["index"].as_u64() == Some(idx)).unwrap();
        let pts = points(s);
        let end = pts.last().unwrap().0;
        let dmin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(dmin >= rec["margins"]["distance_min_m"].as_f64().unwrap() - 1e-9, "{name}");
        match rec["risks"]["collision"].as_f64() {
            Some(t) => {
                collided += 1;
                assert_eq!(end, t, "{name}: the curve ends at the collision");
            }
            None => assert!(end <= 200.0, "{name}"),
        }
    }
    assert!(collided > 0, "the campaign has collisions, and the first one is overlaid");
    let note = o["note"].as_str().expect("the figure's note");
    assert!(!note.contains("NOT REPRODUCED"), "every overlaid run reproduces its journal line: {note}");

    // The journal is read as the runner reads it: a torn last line and a
    // repeated index are skipped (first line wins); fewer runs than
    // risk_map.json counts is said in a note; a damaged line before the
    // last, or a journal that is not a regular file, is exit 2 naming it;
    // a missing one leaves the CDFs out with a note.
    let text = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let variant = |name: &str, body: String| {
        let d = dir.join(name);
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        for f in ["risk_map.json", "summary.json", "manifest.json", "campaign.json"] {
            std::fs::copy(out.join(f), d.join(f)).unwrap();
        }
        std::fs::write(d.join("runs.jsonl"), body).unwrap();
        let o = tcs(&["report", d.to_str().unwrap()]);
        let html = std::fs::read_to_string(d.join("report.html")).unwrap_or_default();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).to_string(), html, d)
    };
    let (code, _, html, d) = variant("short", format!("{}\n{}\n{}", lines[0], lines[1], &lines[2][..20]));
    assert_eq!(code, Some(0));
    assert!(html.contains(&format!("holds 2 of the {} runs", lines.len())), "the note on a short journal");
    assert!(d.join("figures/cdf_distance_min.png").exists(), "CDFs of the two runs");
    let (code, _, html, _) = variant("repeated", format!("{text}{}\n", lines[0]));
    assert_eq!(code, Some(0));
    assert!(!html.contains("runs with margins that risk_map.json counts"), "a repeated line is not counted twice");
    let (code, err, _, _) = variant("damaged", format!("{}\nnot json\n{}\n", lines[0], lines[1]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("runs.jsonl:2: not a run record"), "{err}");
    let d = dir.join("missing");
    std::fs::create_dir_all(&d).unwrap();
    for f in ["risk_map.json", "summary.json", "manifest.json", "campaign.json"] {
        std::fs::copy(out.join(f), d.join(f)).unwrap();
    }
    let o = tcs(&["report", d.to_str().unwrap()]);
    assert!(o.status.success());
    let html = std::fs::read_to_string(d.join("report.html")).unwrap();
    assert!(html.contains("runs.jsonl: missing: no margin distributions"));
    assert!(!d.join("figures/cdf_distance_min.png").exists());
    std::fs::create_dir(d.join("runs.jsonl")).unwrap();
    let o = tcs(&["report", d.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("runs.jsonl: not a regular file"));
    // A file where the figures folder goes is exit 2 too.
    std::fs::remove_dir(d.join("runs.jsonl")).unwrap();
    std::fs::remove_dir_all(d.join("figures")).unwrap();
    std::fs::write(d.join("figures"), "").unwrap();
    let o = tcs(&["report", d.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("figures: exists and is not a folder"));
}

#[test]
fn envelope_and_sweep_reports() {
    let dir = tmpdir("env");
    let file = dir.join("e.json");
    std::fs::write(
        &file,
        r#"{"name": "rep_env", "thrust_n": [2], "base": {"duration_s": 100}, "risks": ["collision", "rupture"],
            "axes": [{"name": "away", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "direction": -1, "range": [0, 6], "scan_points": 3, "tolerance": 0.5}],
            "planes": [{"name": "p", "x": {"name": "x", "field": "deviation.rel_velocity_m_s.x", "unit": "m/s", "range": [0, 1], "tolerance": 0.1},
                        "y": {"name": "y", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "direction": -1, "range": [0, 6], "tolerance": 0.1},
                        "rays": 2, "scan_points": 3, "tolerance": 0.1}]}"#,
    )
    .unwrap();
    let out = dir.join("out");
    assert!(tcs(&["envelope", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]).status.success());
    let o = tcs(&["report", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check_report(&out, &["critical_0", "plane_0"]);
    assert!(std::fs::read_to_string(out.join("report.html")).unwrap().contains("Critical deviations"));
    // Critical magnitudes: the envelope's own, per risk; labels in words.
    let env: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("envelope.json")).unwrap()).unwrap();
    let c = fig_data(&out, "critical_0");
    let axis = &env["axes"][0];
    for s in c["series"].as_array().unwrap() {
        let name = s["name"].as_str().unwrap();
        let b = if name == "any counted risk" { &axis["any"] } else { &axis["per_risk"][name.replace(' ', "_")] };
        match b["critical"].as_f64() {
            Some(v) => assert_eq!(points(s), vec![(2.0, v)], "{name}"),
            None => assert!(points(s).is_empty(), "{name}"),
        }
    }
    let p = fig_data(&out, "plane_0");
    for k in ["x_label", "y_label"] {
        let l = p[k].as_str().unwrap();
        assert!(!l.contains("deviation.") && l.contains("(m/s)"), "{k}: {l}");
    }

    let sweep = dir.join("s.json");
    std::fs::write(
        &sweep,
        r#"{"name": "rep_sweep", "seed": 1, "thrust_n": [2], "sampler": "grid", "base": {"duration_s": 60},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"grid": [-6, -3, -1.5, 0]}},
            "risk_map": [{"field": "deviation.rel_velocity_m_s.y", "bins": 3}]}"#,
    )
    .unwrap();
    let so = dir.join("sweep");
    assert!(tcs(&["campaign", "run", sweep.to_str().unwrap(), "--out", so.to_str().unwrap(), "--quiet"])
        .status
        .success());
    assert!(tcs(&["report", so.to_str().unwrap()]).status.success());
    check_report(&so, &["sweep_2"]);
    // The sweep: one point per run, coloured by its own verdict.
    let runs = read_journal(&so);
    let sw = fig_data(&so, "sweep_2");
    let dist = &sw["panels"][0];
    assert_eq!(dist["y_label"], "distance min (m)");
    let (risk, safe) = (points(&dist["series"][1]), points(&dist["series"][2]));
    assert_eq!(risk.len() + safe.len(), runs.len());
    for r in &runs {
        let x = r["values"]["deviation.rel_velocity_m_s.y"].as_f64().unwrap();
        let y = r["margins"]["distance_min_m"].as_f64().unwrap();
        let side = if r["risks"]["collision"].is_number() { &risk } else { &safe };
        assert!(side.contains(&(x, y)), "run at {x}: {y}");
    }
    assert!(!risk.is_empty() && !safe.is_empty(), "the sweep crosses the collision boundary");
    // A grid's share of points with a risk is not a probability: no P(risk)
    // figure and no CDFs.
    assert!(!so.join("figures/prisk_thrust.png").exists() && !so.join("figures/cdf_distance_min.png").exists());
    // A grid over thrust alone: the margins against thrust, one point per level.
    let thr = dir.join("t.json");
    std::fs::write(
        &thr,
        r#"{"name": "rep_thrust", "seed": 1, "thrust_n": [0.5, 2, 10], "sampler": "grid", "base": {"duration_s": 60},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"fixed": -1}}}"#,
    )
    .unwrap();
    let to = dir.join("thrust");
    assert!(tcs(&["campaign", "run", thr.to_str().unwrap(), "--out", to.to_str().unwrap(), "--quiet"])
        .status
        .success());
    assert!(tcs(&["report", to.to_str().unwrap()]).status.success());
    check_report(&to, &["sweep_thrust"]);
    let st = fig_data(&to, "sweep_thrust");
    let dist = &st["panels"][0];
    let mut xs: Vec<f64> = points(&dist["series"][1]).iter().chain(&points(&dist["series"][2])).map(|p| p.0).collect();
    xs.sort_by(f64::total_cmp);
    assert_eq!(xs, vec![0.5, 2.0, 10.0]);
    assert_eq!(dist["x_label"], "Thrust F (N)");
    // A damaged campaign.json: exit 2 naming it; a missing one: the report
    // without the overlay, saying why.
    let camp = std::fs::read_to_string(so.join("campaign.json")).unwrap();
    std::fs::write(so.join("campaign.json"), &camp[..camp.len() / 2]).unwrap();
    let o = tcs(&["report", so.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("campaign.json"), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_file(so.join("campaign.json")).unwrap();
    let o = tcs(&["report", so.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(so.join("report.html")).unwrap();
    assert!(html.contains("campaign.json: missing: the runs to look at are not overlaid"));
    assert!(!html.contains("id=\"fig-runs_to_look_at\""));
    // Not an output folder: exit 2.
    assert_eq!(tcs(&["report", dir.to_str().unwrap()]).status.code(), Some(2));
}
