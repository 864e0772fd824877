//! The hostile-input corpus: every case of `tests/hostile/cases.tsv` (made
//! by `tests/hostile/gen.py`) runs the `tcs` binary on its input under a
//! CPU-time guard and must exit with the expected code and a message
//! holding the expected fragment, without a panic, a hang or an abort.

use crate::common;

use std::path::{Path, PathBuf};
use std::time::Duration;

/// No case may compute longer (a hang); validation failures take milliseconds.
pub const CASE_LIMIT: Duration = Duration::from_secs(30);

/// Runs `tcs args` under the CPU-time guard; (exit code, stdout + stderr, seconds).
pub fn run_limited(args: &[String], cwd: &Path) -> (Option<i32>, String, f64) {
    let (status, out, err, secs) = common::tcs_limited(args, Some(cwd), CASE_LIMIT);
    (status.and_then(|s| s.code()), out + &err, secs)
}

struct Case {
    input: String,
    command: String,
    code: i32,
    fragment: String,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(common::repo().join("tests/hostile/cases.tsv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            assert_eq!(f.len(), 4, "cases.tsv: {l}");
            Case { input: f[0].into(), command: f[1].into(), code: f[2].parse().unwrap(), fragment: f[3].into() }
        })
        .collect()
}

#[test]
fn corpus_has_at_least_150_cases_with_their_files() {
    let c = cases();
    assert!(c.len() >= 150, "{} cases", c.len());
    for k in &c {
        assert!(common::repo().join("tests/hostile/inputs").join(&k.input).is_file(), "{}", k.input);
    }
}

#[test]
fn every_hostile_input_gives_its_exit_code_and_message() {
    let all = cases();
    let root = common::tmpdir("hostile");
    let inputs = common::repo().join("tests/hostile/inputs");
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(c) = all.get(i) else { break };
                let out: PathBuf = root.join(format!("out-{i}"));
                std::fs::create_dir_all(&out).unwrap();
                let args: Vec<String> = c
                    .command
                    .split(' ')
                    .map(|a| {
                        a.replace("{file}", inputs.join(&c.input).to_str().unwrap())
                            .replace("{out}", out.to_str().unwrap())
                    })
                    .collect();
                let (code, text, secs) = run_limited(&args, &out);
                let ok = code == Some(c.code)
                    && text.contains(&c.fragment)
                    && !text.contains("panicked")
                    && !text.contains("RUST_BACKTRACE");
                if !ok {
                    failures.lock().unwrap().push(format!(
                        "{} `{}`: expected exit {} with {:?}, got {:?} after {secs:.1} s:\n{}",
                        c.input,
                        c.command,
                        c.code,
                        c.fragment,
                        code,
                        text.chars().take(600).collect::<String>()
                    ));
                }
            });
        }
    });
    let f = failures.into_inner().unwrap();
    assert!(f.is_empty(), "{} of {} cases failed:\n{}", f.len(), all.len(), f.join("\n"));
}
