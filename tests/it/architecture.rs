//! The rooms of ARCHITECTURE.md hold: each layer uses only the layers below
//! it. Read from the sources, so a `use` that breaks the order fails here.

use std::path::{Path, PathBuf};

use crate::common;

/// Every `.rs` file under `dir`, recursively (`dir` itself when a file).
fn sources(dir: &Path) -> Vec<PathBuf> {
    if dir.is_file() {
        return vec![dir.to_path_buf()];
    }
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The (file, line) pairs under `dir` whose code (comments left out)
/// names any of `needles`.
fn uses(dir: &Path, needles: &[&str]) -> Vec<String> {
    let mut hits = Vec::new();
    for f in sources(dir) {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap();
            if needles.iter().any(|n| code.contains(n)) {
                hits.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
            }
        }
    }
    hits
}

#[test]
fn each_room_uses_only_the_rooms_below_it() {
    let repo = common::repo();
    let campaign = repo.join("crates/campaign/src");
    let checks: [(PathBuf, &[&str]); 7] = [
        (
            campaign.join("design"),
            &["crate::run", "crate::outputs", "crate::studies", "crate::pipeline", "crate::merge"],
        ),
        (campaign.join("run"), &["crate::outputs", "crate::studies", "crate::pipeline", "crate::merge"]),
        (campaign.join("outputs"), &["crate::studies", "crate::pipeline", "crate::merge"]),
        (campaign.join("studies"), &["crate::pipeline", "crate::merge"]),
        (repo.join("crates/tcs-io/src"), &["tcs_campaign", "tcs_report"]),
        (repo.join("crates/tcs-core/src"), &["tcs_io", "tcs_campaign::", "tcs_report", "std::fs::"]),
        // The CLI parses, dispatches and prints: figures are tcs-report's.
        (repo.join("src"), &["plotters"]),
    ];
    let mut broken = Vec::new();
    for (dir, needles) in &checks {
        assert!(dir.is_dir(), "{}", dir.display());
        broken.extend(uses(dir, needles));
    }
    // Only the studies use the studies (apart from the crate root naming them).
    for f in [campaign.join("pipeline.rs"), campaign.join("merge.rs"), campaign.join("error.rs")] {
        let text = std::fs::read_to_string(&f).unwrap();
        if text.lines().any(|l| l.split("//").next().unwrap().contains("crate::studies")) {
            broken.push(format!("{}: uses crate::studies", f.display()));
        }
    }
    assert!(broken.is_empty(), "uses that break the rooms' order:\n{}", broken.join("\n"));
}

/// The report reads every file of a folder with its writer's type (a
/// missing or mistyped field is exit 2 naming it), never as untyped JSON.
#[test]
fn the_report_reads_no_output_as_untyped_json() {
    let hits = uses(
        &common::repo().join("crates/tcs-report/src"),
        &[
            "parse::<Value>",
            "from_slice::<Value>",
            "from_str::<Value>",
            "from_reader::<",
            ": Value = tcs_io::json::parse",
        ],
    );
    assert!(hits.is_empty(), "untyped reads of tcs outputs:\n{}", hits.join("\n"));
    // The drawing code reads typed fields: no JSON value outside the
    // figures' own data files (plots.rs writes those).
    let lib = uses(&common::repo().join("crates/tcs-report/src/lib.rs"), &["Value", "from_value", "to_value"]);
    assert!(lib.is_empty(), "JSON values in the report's drawing code:\n{}", lib.join("\n"));
}

#[test]
fn the_lower_crates_do_not_depend_on_the_upper_ones() {
    let repo = common::repo();
    for (krate, forbidden) in [
        ("crates/tcs-core/Cargo.toml", &["tcs-io", "tcs-campaign", "tcs-report"][..]),
        ("crates/tcs-io/Cargo.toml", &["tcs-campaign", "tcs-report"][..]),
        ("crates/campaign/Cargo.toml", &["tcs-report"][..]),
    ] {
        let toml = std::fs::read_to_string(repo.join(krate)).unwrap();
        for dep in forbidden {
            assert!(!toml.lines().any(|l| l.trim_start().starts_with(dep)), "{krate} depends on {dep}");
        }
    }
}
