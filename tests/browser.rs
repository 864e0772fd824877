//! report.html of a shipped scenario (Case 1) in a real headless browser (Debian's chromium, installed by
//! `.ci/run`). Ignored by `cargo test`; `.ci/run` runs it with
//! `cargo test --release --test browser -- --ignored`.
//!
//! Checks: the page loads without script errors or console errors, every
//! figure has a non-zero rendered size (measured by the browser's layout and
//! written into the DOM by the page's own load handler), and a screenshot of
//! the page is not blank.

mod common;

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

#[test]
#[ignore = "needs chromium: .ci/run installs it"]
fn report_renders_in_headless_chromium() {
    let dir: PathBuf = std::env::temp_dir().join(format!("tcs-browser-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scen = dir.join("s.json");
    std::fs::write(
        &scen,
        r#"{"name": "browser check", "duration_s": 300, "deviation": {"target_rate_deg_s": [0, 0, 0.5]}}"#,
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_tcs"))
        .args(["simulate", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--plot"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let url = format!("file://{}", out.join("report.html").display());

    let o = chromium(&["--virtual-time-budget=5000", "--dump-dom", &url], &dir.join("profile1"));
    let dom = String::from_utf8_lossy(&o.stdout);
    let log = String::from_utf8_lossy(&o.stderr);
    let figures = attr(&dom, "data-figures").expect("the page's load handler ran");
    let visible = attr(&dom, "data-figures-visible").unwrap();
    let errors = attr(&dom, "data-errors").unwrap();
    println!("figures {figures}, with non-zero size {visible}, script errors {errors}");
    assert_eq!(figures, 6);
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
    assert_eq!(sizes.len(), 6);
    assert!(sizes.iter().all(|(w, h)| *w > 300 && *h > 100), "{sizes:?}");

    let shot = dir.join("shot.png");
    let o = chromium(
        &["--window-size=1200,2000", &format!("--screenshot={}", shot.display()), &url],
        &dir.join("profile2"),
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
