//! Helpers shared by the end-to-end and validation tests.
#![allow(dead_code)]

use std::path::PathBuf;

use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{Metrics, Observables, Recorder, Scenario};

/// Runs `tcs campaign run FILE --out OUT --quiet EXTRA…`, which must succeed.
pub fn run_campaign(file: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["campaign", "run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    let o = tcs(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// A file's bytes, naming the file when it cannot be read.
pub fn read(p: &std::path::Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The outputs of a campaign that must be byte-identical across thread
/// counts, shards and resumes (runs.csv too: the flat table must be as
/// deterministic as the journal).
pub const OUTPUTS: [&str; 5] = ["runs.jsonl", "risk_map.json", "summary.json", "manifest.json", "runs.csv"];

/// Every file of [`OUTPUTS`] is the same in both folders.
pub fn assert_same(a: &std::path::Path, b: &std::path::Path) {
    for f in OUTPUTS {
        assert!(read(&a.join(f)) == read(&b.join(f)), "{f} differs between {} and {}", a.display(), b.display());
    }
}

/// Runs the `tcs` binary.
pub fn tcs(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_tcs")).args(args).output().expect("run tcs")
}

/// Runs `tcs args` (in `cwd`, when given) under a CPU-time guard of
/// `limit` (RLIMIT_CPU: the kernel ends a child that has computed that
/// long, however loaded the machine is, so a busy laptop cannot fail a test
/// that a hang would): (exit status, None when the guard ended it; stdout;
/// stderr; seconds of wall time, for messages). Both pipes are read on
/// threads, so a chatty child never blocks.
pub fn tcs_limited<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    cwd: Option<&std::path::Path>,
    limit: std::time::Duration,
) -> (Option<std::process::ExitStatus>, String, String, f64) {
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    use std::process::{Command, Stdio};
    let t0 = std::time::Instant::now();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tcs"));
    cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    if let Some(d) = cwd {
        cmd.current_dir(d);
    }
    let cpu_s = limit.as_secs().max(1) as libc::rlim_t;
    // SAFETY: setrlimit is async-signal-safe; the closure touches nothing
    // of the parent's state.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit { rlim_cur: cpu_s, rlim_max: cpu_s + 5 };
            if libc::setrlimit(libc::RLIMIT_CPU, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().expect("run tcs");
    let read = |mut r: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            r.read_to_string(&mut s).ok();
            s
        })
    };
    let to = read(Box::new(child.stdout.take().unwrap()));
    let te = read(Box::new(child.stderr.take().unwrap()));
    let status = child.wait().expect("wait for tcs");
    let guarded = matches!(status.signal(), Some(libc::SIGXCPU) | Some(libc::SIGKILL));
    let status = (!guarded).then_some(status);
    (status, to.join().unwrap(), te.join().unwrap(), t0.elapsed().as_secs_f64())
}

/// A fresh temporary folder, unique to this test process and `name`.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tcs-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped scenario of `campaigns/scenarios/`.
pub fn scenario(name: &str) -> Scenario {
    let path = repo().join("campaigns/scenarios").join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn run(s: &Scenario) -> Metrics {
    simulate(s, &RunOptions::default(), &mut tcs_core::NoObserver).expect("run")
}

pub fn run_sampled(s: &Scenario, dt: f64) -> (Metrics, Vec<Observables>) {
    let mut rec = Recorder::default();
    let m = simulate(s, &RunOptions { sample_every_s: Some(dt), ..Default::default() }, &mut rec).expect("run");
    (m, rec.samples)
}

/// Times of upward zero crossings of `f` over the samples (linear
/// interpolation between samples).
pub fn upward_crossings(samples: &[Observables], f: impl Fn(&Observables) -> f64) -> Vec<f64> {
    let mut out = Vec::new();
    for w in samples.windows(2) {
        let (a, b) = (f(&w[0]), f(&w[1]));
        if a < 0.0 && b >= 0.0 {
            out.push(w[0].t_s + (w[1].t_s - w[0].t_s) * (-a) / (b - a));
        }
    }
    out
}

pub fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// A journal line edited by a test, sealed again as tcs seals it
/// (`tcs_io::seal`): a deliberate edit, which the checks behind the seal
/// must still catch. The key is the line's `campaign_hash` (runs.jsonl)
/// or `hash` (probes.jsonl); [`reseal_with`] takes a study's hash.
pub fn reseal(v: &serde_json::Value) -> String {
    let key = v["campaign_hash"].as_str().or(v["hash"].as_str()).expect("a runs.jsonl or probes.jsonl line");
    reseal_with(key, v)
}

/// [`reseal`] under `key`.
pub fn reseal_with(key: &str, v: &serde_json::Value) -> String {
    let mut v = v.clone();
    if let Some(o) = v.as_object_mut() {
        o.remove("check");
    }
    tcs_io::seal::seal(key, &v.to_string())
}
