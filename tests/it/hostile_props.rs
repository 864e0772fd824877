//! Property tests through the binary: mutated campaign files (`--dry-run`,
//! so that nothing is simulated), mutated output folders under `regress` and
//! `report`. Every case must end within the CPU-time guard, without a
//! panic, with an exit code of its class (0/2 for a dry run and a report;
//! 0/1/2 for regress) and, when refused, a message naming the file.

use crate::common;

use std::path::Path;
use std::time::Duration;

use proptest::prelude::*;

/// Cases per property (the closing note of issue 13 counts them).
pub const CASES: u32 = 48;
const LIMIT: Duration = Duration::from_secs(30);

fn run(args: &[&str]) -> (Option<i32>, String) {
    let (status, _, err, _) = common::tcs_limited(args, None, LIMIT);
    assert!(status.is_some(), "{args:?} did not end within {LIMIT:?}");
    (status.and_then(|s| s.code()), err)
}

fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if (b[i].is_ascii_digit() || b[i] == b'-') && (i == 0 || !b[i - 1].is_ascii_alphanumeric() && b[i - 1] != b'"')
        {
            let j = (i + 1..b.len())
                .find(|&j| !(b[j].is_ascii_digit() || matches!(b[j], b'.' | b'e' | b'E' | b'+' | b'-')))
                .unwrap_or(b.len());
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

const HOSTILE: [&str; 12] =
    ["0", "-1", "1e308", "-1e308", "5e-324", "18446744073709551615", "1e999", "2.5", "1e16", "[]", "{}", "\"x\""];

/// Replaces up to three numbers, or cuts the text at `cut` (if set).
fn mutate(text: &str, picks: &[(usize, usize)], cut: Option<usize>) -> String {
    let mut t = text.to_string();
    for (which, value) in picks {
        let spans = numbers(&t);
        if let Some(&(a, b)) = spans.get(which % spans.len().max(1)) {
            t.replace_range(a..b, HOSTILE[value % HOSTILE.len()]);
        }
    }
    if let Some(c) = cut {
        let mut c = c % (t.len() + 1);
        while !t.is_char_boundary(c) {
            c -= 1;
        }
        t.truncate(c);
    }
    t
}

fn strategy() -> impl Strategy<Value = (Vec<(usize, usize)>, Option<usize>)> {
    (prop::collection::vec((any::<usize>(), any::<usize>()), 1..4), prop::option::weighted(0.2, any::<usize>()))
}

fn config() -> ProptestConfig {
    ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() }
}

#[test]
fn mutated_campaigns_dry_run_exit_0_or_2() {
    let d = common::tmpdir("prop-dry");
    let base = std::fs::read_to_string(common::repo().join("campaigns/quick.json")).unwrap();
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let counter = std::sync::atomic::AtomicUsize::new(0);
    runner
        .run(&strategy(), |(picks, cut)| {
            let k = counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let f = d.join(format!("c{k}.json"));
            std::fs::write(&f, mutate(&base, &picks, cut)).unwrap();
            let out = d.join(format!("o{k}"));
            let (code, text) =
                run(&["campaign", "run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--dry-run", "--quiet"]);
            prop_assert!(!text.contains("panicked"), "{}", text);
            prop_assert!(code == Some(0) || code == Some(2), "{:?}: {}", code, text);
            if code == Some(2) {
                prop_assert!(text.contains(&format!("c{k}.json")), "{}", text);
            }
            let _ = std::fs::remove_dir_all(&out);
            Ok(())
        })
        .unwrap();
}

fn campaign_output(d: &Path) -> std::path::PathBuf {
    let f = d.join("c.json");
    std::fs::write(
        &f,
        r#"{"name": "pp", "seed": 3, "samples": 8, "thrust_n": [0.5, 2], "base": {"duration_s": 20},
            "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}},
            "risk_map": [{"field": "deviation.target_rate_deg_s.z", "bins": 2}]}"#,
    )
    .unwrap();
    let out = d.join("base");
    let (code, text) = run(&["campaign", "run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, Some(0), "{text}");
    out
}

#[test]
fn mutated_outputs_regress_and_report_by_exit_class() {
    let d = common::tmpdir("prop-out");
    let base = campaign_output(&d);
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let counter = std::sync::atomic::AtomicUsize::new(0);
    runner
        .run(&(strategy(), 0usize..2), |((picks, cut), which)| {
            let k = counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let cur = d.join(format!("cur{k}"));
            std::fs::create_dir_all(&cur).unwrap();
            for n in ["risk_map.json", "summary.json", "campaign.json", "runs.jsonl", "manifest.json"] {
                std::fs::copy(base.join(n), cur.join(n)).unwrap();
            }
            let name = ["risk_map.json", "summary.json"][which];
            let text = std::fs::read_to_string(base.join(name)).unwrap();
            std::fs::write(cur.join(name), mutate(&text, &picks, cut)).unwrap();
            let (code, text) =
                run(&["regress", "--baseline", base.to_str().unwrap(), "--current", cur.to_str().unwrap()]);
            prop_assert!(!text.contains("panicked"), "{}", text);
            prop_assert!(matches!(code, Some(0..=2)), "{:?}: {}", code, text);
            if code == Some(2) {
                prop_assert!(text.contains("json"), "{}", text);
            }
            if which == 0 && k % 4 == 0 {
                // report draws figures: a quarter of the risk-map cases.
                let (code, text) = run(&["report", cur.to_str().unwrap()]);
                prop_assert!(!text.contains("panicked"), "{}", text);
                prop_assert!(code == Some(0) || code == Some(2), "{:?}: {}", code, text);
            }
            let _ = std::fs::remove_dir_all(&cur);
            Ok(())
        })
        .unwrap();
}
