//! Sharded campaigns on a real Slurm cluster (`scripts/slurm-local.sh up`).
//! Ignored by `cargo test`; `.ci/run` starts the cluster and runs it with
//! `cargo test --release --test it slurm:: -- --ignored`.
//!
//! A 4-task job array of a small campaign: one task is cancelled with
//! `scancel` before it starts; `merge` must name exactly its indices as
//! missing; rerunning that shard with `--resume` completes it, and the merged
//! outputs are byte-identical to a local single-process run.

use crate::common::tcs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

const CAMPAIGN: &str = r#"{
  "name": "slurm_small",
  "seed": 11,
  "samples": 16,
  "thrust_n": [0.5, 2, 10],
  "sampler": "sobol",
  "base": { "duration_s": 600 },
  "dispersions": {
    "deviation.target_rate_deg_s.z": { "uniform": [0.0, 2.5] },
    "deviation.rel_velocity_m_s.y": { "uniform": [-1.0, 0.2] }
  },
  "risk_map": [{ "field": "deviation.target_rate_deg_s.z", "bins": 5 }]
}"#;

fn wait_for(job: &str) {
    let t0 = Instant::now();
    loop {
        let q = Command::new("squeue").args(["-h", "-j", job, "-o", "%i"]).output().expect("squeue");
        if String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            return;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "job {job} still queued after 600 s");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn same(a: &Path, b: &Path) {
    for f in ["runs.jsonl", "risk_map.json", "summary.json", "manifest.json", "campaign.json"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{f} differs between {} and {}", a.display(), b.display());
    }
}

#[test]
#[ignore = "needs a running Slurm cluster: scripts/slurm-local.sh up"]
fn slurm_array_cancel_resume_merge_is_byte_identical() {
    let dir: PathBuf = std::env::temp_dir().join(format!("tcs-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("campaign.json");
    std::fs::write(&file, CAMPAIGN).unwrap();
    let f = file.to_str().unwrap();

    let t0 = Instant::now();
    ok(tcs(&["campaign", "run", f, "--out", dir.join("local").to_str().unwrap(), "--quiet", "--threads", "2"]));
    let local_s = t0.elapsed().as_secs_f64();

    // One task at a time (2 CPUs each on this 2-core node), so task 2 is
    // still pending when it is cancelled.
    let cl = dir.join("cluster");
    let t1 = Instant::now();
    let out = ok(tcs(&[
        "campaign",
        "slurm",
        f,
        "--shards",
        "4",
        "--cpus-per-task",
        "2",
        "--out",
        cl.to_str().unwrap(),
        "--submit",
    ]));
    let job = out.lines().find_map(|l| l.strip_prefix("submitted job array ")).expect("job id").trim().to_string();
    ok(Command::new("scancel").arg(format!("{job}_2")).output().unwrap());
    wait_for(&job);
    let array_s = t1.elapsed().as_secs_f64();

    let merged = dir.join("merged");
    let o = tcs(&["campaign", "merge", cl.to_str().unwrap(), "--out", merged.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "merge must refuse: {}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    // Shard 3 of 4 holds i ≡ 2 (mod 4): 2, 6, ..., 46.
    let expected: Vec<String> = (0..48).filter(|i| i % 4 == 2).map(|i| i.to_string()).collect();
    assert!(err.contains(&format!("12 missing run indices: {}", expected.join(", "))), "{err}");

    let t2 = Instant::now();
    ok(tcs(&[
        "campaign",
        "run",
        f,
        "--out",
        cl.to_str().unwrap(),
        "--shard",
        "3/4",
        "--resume",
        "--quiet",
        "--threads",
        "2",
    ]));
    let rerun_s = t2.elapsed().as_secs_f64();
    ok(tcs(&["campaign", "merge", cl.to_str().unwrap(), "--out", merged.to_str().unwrap()]));
    same(&dir.join("local"), &merged);

    // The complete array, run again from scratch, merges identically too.
    let full = dir.join("full");
    let t3 = Instant::now();
    ok(tcs(&[
        "campaign",
        "slurm",
        f,
        "--shards",
        "4",
        "--cpus-per-task",
        "1",
        "--out",
        full.to_str().unwrap(),
        "--submit",
        "--wait",
    ]));
    let full_s = t3.elapsed().as_secs_f64();
    same(&dir.join("local"), &full);
    println!(
        "timings: local run (2 threads) {local_s:.2} s; array with a cancelled task {array_s:.2} s; \
         rerun of shard 3 {rerun_s:.2} s; full 4-task array with --wait and merge {full_s:.2} s; \
         48 runs: {:.2} runs/s local, {:.2} runs/s on the cluster",
        48.0 / local_s,
        48.0 / full_s
    );
}
