//! The hostile-input corpus: `tests/hostile/<command>/` holds one input
//! file per case (`NNN-name.json`) with its expected outcome beside it
//! (`NNN-name.expect`: the command, `{file}` standing for the input and
//! `{out}` for a fresh output folder; the exit code; a fragment of the
//! message). Every case runs the `tcs` binary under a CPU-time guard and
//! must exit with that code and a message holding that fragment, without a
//! panic, a hang or an abort. A new case is two files, reviewed like code.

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
    /// The input, relative to tests/hostile/.
    input: String,
    command: String,
    code: i32,
    fragment: String,
}

/// Every case of the corpus, sorted by command folder and name.
fn cases() -> Vec<Case> {
    let root = common::repo().join("tests/hostile");
    let mut out = Vec::new();
    let mut groups: Vec<PathBuf> =
        std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()).collect();
    groups.sort();
    for g in groups {
        let mut expects: Vec<PathBuf> = std::fs::read_dir(&g)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "expect"))
            .collect();
        expects.sort();
        for e in expects {
            let text = std::fs::read_to_string(&e).unwrap();
            let field = |k: &str| -> String {
                let v = text.lines().find_map(|l| l.strip_prefix(&format!("{k}: ")));
                v.unwrap_or_else(|| panic!("{}: no `{k}: ` line", e.display())).to_string()
            };
            let input = e.with_extension("json").strip_prefix(&root).unwrap().to_str().unwrap().to_string();
            out.push(Case {
                input,
                command: field("command"),
                code: field("exit").parse().unwrap_or_else(|_| panic!("{}: exit is not a number", e.display())),
                fragment: field("message"),
            });
        }
    }
    out
}

#[test]
fn corpus_has_at_least_248_cases_each_with_input_and_outcome() {
    let c = cases();
    assert!(c.len() >= 248, "{} cases", c.len());
    let root = common::repo().join("tests/hostile");
    for k in &c {
        assert!(root.join(&k.input).is_file(), "{}: no input beside its .expect", k.input);
        assert!(!k.fragment.is_empty(), "{}: empty message fragment", k.input);
    }
    // Every input has its expected outcome.
    for g in std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()) {
        for f in std::fs::read_dir(&g).unwrap().map(|e| e.unwrap().path()) {
            if f.extension().is_some_and(|x| x == "json") {
                assert!(f.with_extension("expect").is_file(), "{}: no .expect beside it", f.display());
            }
        }
    }
}

#[test]
fn every_hostile_input_gives_its_exit_code_and_message() {
    let all = cases();
    let root = common::tmpdir("hostile");
    let inputs = common::repo().join("tests/hostile");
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
