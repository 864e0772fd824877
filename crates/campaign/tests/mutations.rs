//! Property tests: mutate valid scenario, campaign, envelope and output
//! files (numbers made hostile, bytes cut or inserted, structure broken) and
//! check that parsing and validation never panic, finish in bounded time,
//! and either refuse with a typed error naming a field or accept something
//! whose draws are finite and whose records read back.

use std::path::PathBuf;
use std::time::Duration;

use proptest::prelude::*;
use tcs_campaign::design::sampling::Sampler;
use tcs_campaign::outputs::regress;
use tcs_campaign::outputs::report::{RiskMap, Summary};
use tcs_campaign::run::record::RunRecord;
use tcs_campaign::studies::envelope::{Envelope, EnvelopeFile};
use tcs_campaign::{Campaign, CampaignFile};
use tcs_core::Scenario;
use tcs_io::json;

/// Parse + validate of one mutated file must end well within this much
/// CPU time of its thread (a hang or a blow-up, not a slow machine).
const LIMIT: Duration = Duration::from_secs(5);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(repo().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

const HOSTILE_NUMBERS: [&str; 16] = [
    "0",
    "-1",
    "-0.0",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "5e-324",
    "1e-320",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775808",
    "1000000000000",
    "1e999",
    "2.5",
    "1e16",
    "-9223372036854775809",
];

const HOSTILE_SNIPPETS: [&str; 14] = [
    "[]",
    "{}",
    "null",
    ",",
    "\"\"",
    "\"../../x\"",
    "\"x\\necho PWNED; #\"",
    "[[[[[[[[]]]]]]]]",
    "\"name\": \"a\", ",
    "\"seed\": 1, ",
    "true",
    "\"é\"",
    "}",
    "]",
];

/// Byte offsets where numbers start and end in `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = (b[i].is_ascii_digit() || b[i] == b'-') && (i == 0 || !b[i - 1].is_ascii_alphanumeric());
        if starts && !(i > 0 && b[i - 1] == b'"') {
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

#[derive(Debug, Clone)]
enum Mutation {
    Number { which: usize, value: usize },
    Cut { at: usize, len: usize },
    Insert { at: usize, snippet: usize },
    Truncate { at: usize },
    DuplicateLine { at: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..HOSTILE_NUMBERS.len()).prop_map(|(which, value)| Mutation::Number { which, value }),
        1 => (any::<usize>(), 1usize..40).prop_map(|(at, len)| Mutation::Cut { at, len }),
        2 => (any::<usize>(), 0..HOSTILE_SNIPPETS.len()).prop_map(|(at, snippet)| Mutation::Insert { at, snippet }),
        1 => any::<usize>().prop_map(|at| Mutation::Truncate { at }),
        1 => any::<usize>().prop_map(|at| Mutation::DuplicateLine { at }),
    ]
}

/// The nearest char boundary at or below `i`.
fn floor(text: &str, i: usize) -> usize {
    let mut i = i.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn apply(text: &str, ms: &[Mutation]) -> String {
    let mut t = text.to_string();
    for m in ms {
        match m {
            Mutation::Number { which, value } => {
                let spans = number_spans(&t);
                if let Some(&(a, b)) = spans.get(which % spans.len().max(1)) {
                    t.replace_range(a..b, HOSTILE_NUMBERS[*value]);
                }
            }
            Mutation::Cut { at, len } => {
                let a = floor(&t, at % (t.len() + 1));
                let b = floor(&t, a + len);
                t.replace_range(a..b, "");
            }
            Mutation::Insert { at, snippet } => {
                let a = floor(&t, at % (t.len() + 1));
                t.insert_str(a, HOSTILE_SNIPPETS[*snippet]);
            }
            Mutation::Truncate { at } => {
                let a = floor(&t, at % (t.len() + 1));
                t.truncate(a);
            }
            Mutation::DuplicateLine { at } => {
                let lines: Vec<&str> = t.lines().collect();
                if !lines.is_empty() {
                    let k = at % lines.len();
                    let mut out: Vec<&str> = lines[..=k].to_vec();
                    out.push(lines[k]);
                    out.extend_from_slice(&lines[k + 1..]);
                    t = out.join("\n");
                }
            }
        }
    }
    t
}

/// An accepted campaign must draw finite values that read back.
fn check_accepted_campaign(c: &Campaign) {
    let sampler = Sampler::new(c);
    let n = c.total_runs();
    for i in [0, n / 2, n - 1] {
        let spec = sampler.run(i);
        for (p, v) in &spec.values {
            assert!(v.is_finite(), "run {i}: {p} = {v}");
        }
        let rec = RunRecord::planned(&spec);
        let line = serde_json::to_string(&rec).unwrap();
        let back: RunRecord = serde_json::from_str(&line).unwrap();
        assert_eq!(back, rec);
    }
    for a in &c.axes {
        assert!(a.edges.iter().all(|x| x.is_finite()), "{:?}", a.edges);
    }
}

/// CPU time of the calling thread: what a parse and validation costs,
/// however loaded the machine (a wall-clock bound could fail a busy laptop).
fn thread_cpu() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec it is given and nothing else.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

fn timed<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let t0 = thread_cpu();
    let r = f();
    let spent = thread_cpu().saturating_sub(t0);
    assert!(spent < LIMIT, "{what}: {spent:?} of CPU");
    r
}

/// Cases per property (the closing note of issue 13 counts them).
pub const CASES: u32 = 400;

/// Runs `check` on `CASES` mutations of the files; `check` says whether
/// the mutated text was accepted. Both outcomes must occur often, or the
/// mutations would test nothing.
fn run_property(files: &[&'static str], check: impl Fn(&'static str, &str) -> bool) {
    use std::sync::atomic::{AtomicU32, Ordering};
    let accepted = AtomicU32::new(0);
    let refused = AtomicU32::new(0);
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let strategy = (prop::sample::select(files.to_vec()), prop::collection::vec(mutation(), 1..4));
    runner
        .run(&strategy, |(file, ms)| {
            let text = apply(&read(file), &ms);
            let ok = timed(file, || check(file, &text));
            if ok { &accepted } else { &refused }.fetch_add(1, Ordering::Relaxed);
            Ok(())
        })
        .unwrap();
    let (a, r) = (accepted.into_inner(), refused.into_inner());
    eprintln!("{files:?}: {a} accepted, {r} refused of {CASES}");
    assert!(a >= CASES / 20 && r >= CASES / 20, "{a} accepted, {r} refused");
}

#[test]
fn mutated_campaigns_are_refused_or_sound() {
    let files = [
        "campaigns/quick.json",
        "campaigns/dispersion.json",
        "campaigns/nightly.json",
        "campaigns/paper_spin_sweep.json",
        "campaigns/paper_thrust_sweep.json",
    ];
    run_property(&files, |file, text| match json::parse::<CampaignFile>(text, file) {
        Err(e) => {
            assert!(e.to_string().starts_with(file), "{e}");
            false
        }
        Ok(f) => match Campaign::new(f) {
            Err(e) => {
                assert!(!e.field.is_empty() || !e.message.is_empty());
                false
            }
            Ok(c) => {
                check_accepted_campaign(&c);
                true
            }
        },
    });
}

#[test]
fn mutated_scenarios_are_refused_or_valid() {
    let files = [
        "campaigns/scenarios/reference.json",
        "campaigns/scenarios/case1_target_spin.json",
        "campaigns/scenarios/caseA_rupture.json",
        "campaigns/scenarios/table3_10n.json",
    ];
    run_property(&files, |file, text| match json::parse::<Scenario>(text, file) {
        Ok(s) => s.validate().is_ok(),
        Err(e) => {
            assert!(e.to_string().starts_with(file), "{e}");
            false
        }
    });
}

#[test]
fn mutated_envelopes_are_refused_or_valid() {
    run_property(&["campaigns/paper_envelope.json"], |file, text| {
        let Ok(f) = json::parse::<EnvelopeFile>(text, file) else { return false };
        let Ok(e) = Envelope::new(f) else { return false };
        for a in &e.file.axes {
            assert!(a.tolerance >= 8.0 * f64::EPSILON * a.range[1]);
            assert!(a.scan_points <= tcs_io::limits::MAX_SCAN_POINTS);
            assert!(((a.range[1] - a.range[0]) * a.scan_points as f64).is_finite());
        }
        true
    });
}

#[test]
fn mutated_outputs_are_refused_or_compared() {
    let files = ["reports/baselines/nightly/risk_map.json", "reports/baselines/nightly/summary.json"];
    let m0 = read(files[0]);
    let s0 = read(files[1]);
    let map: RiskMap = json::parse(&m0, "risk_map.json").unwrap();
    let sum: Summary = json::parse(&s0, "summary.json").unwrap();
    run_property(&files, |file, text| {
        let (mt, st) = if file == files[0] { (text, s0.as_str()) } else { (m0.as_str(), text) };
        let (Ok(m2), Ok(s2)) =
            (json::parse::<RiskMap>(mt, "risk_map.json"), json::parse::<Summary>(st, "summary.json"))
        else {
            return false;
        };
        let o = regress::Options::default();
        match regress::compare((&map, &sum), (&m2, &s2), &o) {
            Ok(c) => {
                // Accepted: the mutated side is a consistent output.
                assert!(regress::check_output("current", &m2, &s2).is_ok());
                let _ = regress::table(&c, &o);
                true
            }
            Err(e) => {
                assert!(!e.field.is_empty() && !e.message.is_empty(), "{e}");
                false
            }
        }
    });
}

#[test]
fn the_mutator_changes_numbers() {
    let t = r#"{"a": 12, "b": [1.5, -3e2], "c": "x9"}"#;
    assert_eq!(number_spans(t).len(), 3);
    let m = apply(t, &[Mutation::Number { which: 1, value: 3 }]);
    assert_eq!(m, r#"{"a": 12, "b": [1e308, -3e2], "c": "x9"}"#);
}
