//! Convergence (the performance issue's accuracy floor): every metric of
//! `metrics.json` with the default method and tolerance (RODAS5P, 3e-9)
//! agrees with a run at 1000× tighter tolerance, to 1e-4 relative (1e-6
//! absolute for values near zero; a slack severity, a ratio to its
//! thresholds, to 1e-4 absolute: its decision scale is 1); every risk
//! first-time to 1e-3 s. The
//! tight run uses the explicit DOPRI5, an independent method whose steps
//! are held to ~11 ms by the node's stiff mode, so its error is far below
//! the tolerance (`tcs bench` shows the same check for S1–S4).

mod common;

use common::{run, scenario};
use serde_json::Value;

const REL_TOL: f64 = 1e-4;
const ABS_TOL: f64 = 1e-6;
const RISK_TIME_TOL_S: f64 = 1e-3;

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => m.iter().for_each(|(k, x)| flatten(&format!("{prefix}.{k}"), x, out)),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| flatten(&format!("{prefix}[{i}]"), x, out)),
        _ => out.push((prefix.to_string(), v.clone())),
    }
}

fn check(name: &str) {
    let s = scenario(name);
    assert_eq!(s.tolerance.method, tcs_core::params::Method::Rodas5p, "the default method");
    let mut tight = s.clone();
    tight.tolerance.rtol /= 1000.0;
    tight.tolerance.atol /= 1000.0;
    tight.tolerance.method = tcs_core::params::Method::Dopri5;
    let a = serde_json::to_value(run(&s)).unwrap();
    let b = serde_json::to_value(run(&tight)).unwrap();
    let (mut fa, mut fb) = (Vec::new(), Vec::new());
    flatten("", &a, &mut fa);
    flatten("", &b, &mut fb);
    let mut worst = (String::new(), 0.0_f64);
    for ((k, x), (_, y)) in fa.iter().zip(fb.iter()) {
        if k.starts_with(".solver") {
            continue;
        }
        match (x, y) {
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                let err = if k.starts_with(".risks") {
                    assert!((x - y).abs() < RISK_TIME_TOL_S, "{name} {k}: {x} vs {y}");
                    0.0
                } else if k.ends_with("severity") {
                    (x - y).abs()
                } else if y.abs() < ABS_TOL / REL_TOL {
                    (x - y).abs() / ABS_TOL * REL_TOL
                } else {
                    ((x - y) / y).abs()
                };
                if err > worst.1 {
                    worst = (k.clone(), err);
                }
                assert!(err <= REL_TOL, "{name} {k}: {x} (default) vs {y} (1000× tighter)");
            }
            (x, y) => assert_eq!(x, y, "{name} {k}"),
        }
    }
    println!("{name}: worst relative difference {:.2e} at {}", worst.1, worst.0);
}

#[test]
fn convergence_reference_state() {
    check("reference");
}

#[test]
fn convergence_case1_target_spin() {
    check("case1_target_spin");
}

#[test]
fn convergence_case2_transversal() {
    check("case2_transversal");
}

#[test]
fn convergence_case3_repeated_slack() {
    check("case3_longitudinal");
}
