//! criterion benchmarks: one right-hand-side evaluation, one Jacobian with
//! its factorisation and solve, one run of each standard scenario S1–S3
//! with the default method and DOPRI5, and campaign throughput on the
//! `quick` campaign at 1 and 2 threads. `cargo bench --manifest-path bench/Cargo.toml`; the machine-independent
//! counts (steps, RHS evaluations) come from `tcs bench`.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use tcs_core::model::{idx, Model, State};
use tcs_core::params::Method;
use tcs_core::sim::{simulate, RunOptions};
use tcs_core::{NoObserver, Scenario};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scenario(name: &str) -> Scenario {
    let p = repo().join("campaigns/scenarios").join(format!("{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn rhs(c: &mut Criterion) {
    let s = scenario("case1_target_spin");
    let m = Model::new(&s);
    let mut y = m.initial_state(&s);
    y[idx::P + 1] += 1e-3;
    let modes = tcs_core::model::Modes::all_taut();
    let mut dy = State::zeros();
    c.bench_function("rhs_evaluation", |b| b.iter(|| m.rhs(0.0, std::hint::black_box(&y), &modes, &mut dy)));
}

fn jacobian(c: &mut Criterion) {
    let s = scenario("case1_target_spin");
    let m = Model::new(&s);
    let mut y = m.initial_state(&s);
    y[idx::P + 1] += 1e-3;
    let modes = tcs_core::model::Modes::all_taut();
    let mut j = m.jacobian(0.0, &y, &modes);
    c.bench_function("jacobian", |b| b.iter(|| m.jacobian_into(0.0, std::hint::black_box(&y), &modes, &mut j)));
    let mut shift = 30.0;
    c.bench_function("factor_and_solve", |b| {
        b.iter(|| {
            shift += 1e-9;
            let mut x = State::from_element(1.0);
            j.solve_shifted(shift, &mut x);
            x
        })
    });
    c.bench_function("solve", |b| {
        b.iter(|| {
            let mut x = State::from_element(1.0);
            j.solve_shifted(shift, &mut x);
            x
        })
    });
}

fn runs(c: &mut Criterion) {
    let mut g = c.benchmark_group("standard_scenarios");
    g.sample_size(10);
    for (label, name) in [("S1", "case1_target_spin"), ("S2", "case2_transversal"), ("S3", "case3_longitudinal")] {
        for (mname, method) in [("rodas5p", Method::Rodas5p), ("dopri5", Method::Dopri5)] {
            let mut s = scenario(name);
            s.tolerance.method = method;
            g.bench_function(format!("{label}_{mname}"), |b| {
                b.iter(|| simulate(&s, &RunOptions::default(), &mut NoObserver).unwrap())
            });
        }
    }
    g.finish();
}

fn campaign(c: &mut Criterion) {
    let text = std::fs::read_to_string(repo().join("campaigns/quick.json")).unwrap();
    let camp = tcs_campaign::Campaign::new(serde_json::from_str(&text).unwrap()).unwrap();
    let mut g = c.benchmark_group("quick_campaign");
    g.sample_size(10);
    for threads in [1usize, 2] {
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| {
                let out = std::env::temp_dir().join(format!("tcs-bench-quick-{}-{threads}", std::process::id()));
                let _ = std::fs::remove_dir_all(&out);
                let cfg =
                    tcs_campaign::RunConfig { out: out.clone(), threads: Some(threads), resume: false, shard: None };
                tcs_campaign::run::runner::run(&camp, &cfg, &tcs_campaign::NoProgress).unwrap();
                let _ = std::fs::remove_dir_all(&out);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, rhs, jacobian, runs, campaign);
criterion_main!(benches);
