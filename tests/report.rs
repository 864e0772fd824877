//! `tcs report` and `tcs simulate --plot`: every figure of each kind is
//! written as SVG and PNG, the PNGs are not blank, and report.html is
//! self-contained (figures inlined, no external references).

mod common;

use common::{tcs, tmpdir};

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
fn campaign_report_draws_prisk_heatmaps_cdfs_and_the_runs_to_look_at() {
    let dir = tmpdir("camp");
    let file = dir.join("c.json");
    std::fs::write(
        &file,
        r#"{"name": "rep", "seed": 2, "samples": 12, "thrust_n": [2], "base": {"duration_s": 200},
            "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 2]}, "deviation.rel_velocity_m_s.y": {"uniform": [-1, 0.2]}},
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
    check_report(&out, &["plane_0"]);
    assert!(std::fs::read_to_string(out.join("report.html")).unwrap().contains("Critical deviations"));

    let sweep = dir.join("s.json");
    std::fs::write(
        &sweep,
        r#"{"name": "rep_sweep", "seed": 1, "thrust_n": [2], "sampler": "grid", "base": {"duration_s": 60},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"grid": [-6, -3, 0]}},
            "risk_map": [{"field": "deviation.rel_velocity_m_s.y", "bins": 3}]}"#,
    )
    .unwrap();
    let so = dir.join("sweep");
    assert!(tcs(&["campaign", "run", sweep.to_str().unwrap(), "--out", so.to_str().unwrap(), "--quiet"])
        .status
        .success());
    assert!(tcs(&["report", so.to_str().unwrap()]).status.success());
    check_report(&so, &["sweep_2"]);
    // Not an output folder: exit 2.
    assert_eq!(tcs(&["report", dir.to_str().unwrap()]).status.code(), Some(2));
}
