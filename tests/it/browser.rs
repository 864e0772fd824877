//! report.html in a real headless browser (Debian's chromium, installed by
//! `.ci/run`), for a report of every kind that holds every figure kind:
//! time histories (simulate, ending at a collision), P(risk) against
//! thrust, risk-map heatmaps, margin CDFs and the overlay of the runs to
//! look at (campaign), a one-field sweep, a two-field grid's margin
//! heatmaps, envelope (critical magnitudes, a plane, the probabilistic
//! envelope), rare-event levels and sensitivity tornado charts. Ignored by
//! `cargo test`; `.ci/run` runs it with
//! `cargo test --release --test it browser:: -- --ignored`.
//!
//! Checks: each page loads without script errors or console errors, every
//! figure has a non-zero rendered size (measured by the browser's layout and
//! written into the DOM by the page's own load handler), each expected
//! figure is on its page, and a screenshot of a page is not blank.

use std::path::{Path, PathBuf};
use std::process::Command;

fn chromium(args: &[&str], profile: &Path) -> std::process::Output {
    Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output()
        .expect("chromium: install Debian's chromium (apt-get install chromium)")
}

fn attr(dom: &str, name: &str) -> Option<u64> {
    let i = dom.find(&format!("{name}=\""))? + name.len() + 2;
    dom[i..].split('"').next()?.parse().ok()
}

/// Runs `tcs args`, which must succeed.
fn tcs(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_tcs")).args(args).output().unwrap();
    assert!(o.status.success(), "tcs {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// Loads DIR/report.html: every figure visible with a real size, no
/// errors, each of `expect` (figure stems, a prefix ending in `*`) present.
fn check_page(out: &Path, profile: &Path, expect: &[&str]) {
    let url = format!("file://{}", out.join("report.html").display());
    let o = chromium(&["--virtual-time-budget=5000", "--dump-dom", &url], profile);
    let dom = String::from_utf8_lossy(&o.stdout);
    let log = String::from_utf8_lossy(&o.stderr);
    let figures = attr(&dom, "data-figures").expect("the page's load handler ran");
    let visible = attr(&dom, "data-figures-visible").unwrap();
    let errors = attr(&dom, "data-errors").unwrap();
    println!("{}: figures {figures}, with non-zero size {visible}, script errors {errors}", out.display());
    assert!(figures as usize >= expect.len());
    assert_eq!(visible, figures, "every figure must have a non-zero size");
    assert_eq!(errors, 0);
    for line in log.lines() {
        assert!(!line.contains("Uncaught") && !line.contains(":CONSOLE("), "console: {line}");
    }
    let mut sizes = Vec::new();
    for part in dom.split("<figure ").skip(1) {
        let w = attr(part, "data-width").unwrap_or(0);
        let h = attr(part, "data-height").unwrap_or(0);
        sizes.push((w, h));
    }
    assert_eq!(sizes.len() as u64, figures);
    assert!(sizes.iter().all(|(w, h)| *w > 300 && *h > 100), "{sizes:?}");
    for e in expect {
        let id = match e.strip_suffix('*') {
            Some(prefix) => format!("id=\"fig-{prefix}"),
            None => format!("id=\"fig-{e}\""),
        };
        assert!(dom.contains(&id), "{}: no figure {e}", out.display());
    }
}

#[test]
#[ignore = "needs chromium: .ci/run installs it"]
#[expect(clippy::too_many_lines, reason = "one browser session over every report kind")]
fn every_figure_kind_renders_in_headless_chromium() {
    let dir: PathBuf = std::env::temp_dir().join(format!("tcs-browser-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let out = |name: &str| dir.join(name).to_str().unwrap().to_string();
    // Time histories of a run that collides.
    let s = file(
        "s.json",
        r#"{"name": "browser check", "thrust_n": 2, "duration_s": 300, "deviation": {"rel_velocity_m_s": [0, -1.5, 0], "target_rate_deg_s": [0, 0, 0.5]}}"#,
    );
    tcs(&["simulate", &s, "--out", &out("sim"), "--plot"]);
    // A dispersion campaign with a 2-D risk map.
    let c = file(
        "c.json",
        r#"{"name": "browser_campaign", "seed": 2, "samples": 12, "thrust_n": [2, 10], "base": {"duration_s": 200},
            "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 2]}, "deviation.rel_velocity_m_s.y": {"uniform": [-2, 0.2]}},
            "risk_map": [{"field": "deviation.target_rate_deg_s.z", "bins": 2}, {"field": "deviation.rel_velocity_m_s.y", "bins": 2}]}"#,
    );
    tcs(&["campaign", "run", &c, "--out", &out("campaign"), "--quiet"]);
    // A one-field sweep and a two-field grid.
    let w = file(
        "w.json",
        r#"{"name": "browser_sweep", "seed": 1, "thrust_n": [2], "sampler": "grid", "base": {"duration_s": 100},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"grid": [-3, -1.5, 0]}}}"#,
    );
    tcs(&["campaign", "run", &w, "--out", &out("sweep"), "--quiet"]);
    let g = file(
        "g.json",
        r#"{"name": "browser_grid", "seed": 1, "thrust_n": [2], "sampler": "grid", "base": {"duration_s": 100},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"grid": [-3, 0]}, "deviation.target_rate_deg_s.z": {"grid": [0, 1]}}}"#,
    );
    tcs(&["campaign", "run", &g, "--out", &out("grid"), "--quiet"]);
    // An envelope with an axis, a plane and the probabilistic envelope.
    let e = file(
        "e.json",
        r#"{"name": "browser_env", "thrust_n": [2], "base": {"duration_s": 100}, "risks": ["collision", "rupture"],
            "axes": [{"name": "away", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "direction": -1, "range": [0, 6], "scan_points": 3, "tolerance": 0.5}],
            "planes": [{"name": "p", "x": {"name": "x", "field": "deviation.rel_velocity_m_s.x", "unit": "m/s", "range": [0, 1], "tolerance": 0.1},
                        "y": {"name": "y", "field": "deviation.rel_velocity_m_s.y", "unit": "m/s", "direction": -1, "range": [0, 6], "tolerance": 0.1},
                        "rays": 2, "scan_points": 3, "tolerance": 0.1}],
            "probabilistic": {"campaign": {"name": "browser_prob", "seed": 1, "samples": 8, "thrust_n": [2], "base": {"duration_s": 100},
                              "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0, "std": 0.5}}}},
                              "scales": [0.5, 1], "target": 0.5}}"#,
    );
    tcs(&["envelope", &e, "--out", &out("envelope"), "--quiet"]);
    // Rare-event levels and sensitivity tornado charts.
    let r = file(
        "r.json",
        r#"{"name": "browser_rare", "seed": 11, "thrust_n": [2], "base": {"duration_s": 200},
            "dispersions": {"deviation.rel_velocity_m_s.y": {"normal": {"mean": 0, "std": 0.3}}},
            "rare": {"risk": "collision", "subset": {"samples_per_level": 100}}}"#,
    );
    tcs(&["rare", &r, "--out", &out("rare"), "--quiet"]);
    let t = file(
        "t.json",
        r#"{"name": "browser_sens", "seed": 3, "thrust_n": [2], "base": {"duration_s": 100},
            "dispersions": {"deviation.rel_velocity_m_s.x": {"normal": {"mean": 0, "std": 0.05}},
                            "deviation.rel_velocity_m_s.y": {"normal": {"mean": 0, "std": 0.3}}},
            "sensitivity": {"samples": 32, "bootstrap": 20}}"#,
    );
    tcs(&["sensitivity", &t, "--out", &out("sens"), "--quiet"]);
    let pages: [(&str, &[&str]); 7] = [
        ("sim", &["tensions", "elongation", "swing", "euler", "psi", "distance"]),
        ("campaign", &["prisk_thrust", "heatmap_any_2", "cdf_distance_min", "cdf_psi1_max", "runs_to_look_at"]),
        ("sweep", &["sweep_2", "runs_to_look_at"]),
        ("grid", &["grid_distance_min_2"]),
        ("envelope", &["critical_0", "plane_0", "probabilistic"]),
        ("rare", &["rare_levels"]),
        ("sens", &["tornado_*"]),
    ];
    for (i, (name, expect)) in pages.iter().enumerate() {
        let d = dir.join(name);
        if *name != "sim" {
            tcs(&["report", d.to_str().unwrap()]);
        }
        check_page(&d, &dir.join(format!("profile{i}")), expect);
    }

    let url = format!("file://{}", dir.join("campaign").join("report.html").display());
    let shot = dir.join("shot.png");
    let o = chromium(
        &["--window-size=1200,2000", &format!("--screenshot={}", shot.display()), &url],
        &dir.join("profile-shot"),
    );
    assert!(shot.exists(), "{}", String::from_utf8_lossy(&o.stderr));
    let decoder = png::Decoder::new(std::fs::File::open(&shot).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bpp = info.line_size / info.width as usize;
    let mut colours = std::collections::HashSet::new();
    let mut non_white = 0usize;
    for px in buf[..info.buffer_size()].chunks(bpp) {
        if px[..3] != [255, 255, 255] {
            non_white += 1;
        }
        if colours.len() < 1000 {
            colours.insert(px.to_vec());
        }
    }
    let total = (info.width * info.height) as usize;
    println!(
        "screenshot {}×{}: {} colours, {:.1}% non-white",
        info.width,
        info.height,
        colours.len(),
        100.0 * non_white as f64 / total as f64
    );
    assert!(colours.len() > 50 && non_white * 100 > total, "blank page");
}
