//! End-to-end tests of the scenario's `control` section (the mitigations):
//! bad values are exit 2 naming the field, the controller acts in a
//! simulation's time series, a control number is a dispersion path where
//! the base sets it (and must be there in every variant), and a paired
//! campaign shows the attitude controller removing attitude loss on the
//! same samples.

use crate::common::{tcs, tmpdir};

use serde_json::Value;

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const PD: &str =
    r#"{"mode": "hold_orbital", "natural_frequency_rad_s": 0.1, "damping_ratio": 0.7, "max_torque_n_m": [2, 2, 2]}"#;

#[test]
fn bad_control_values_name_the_field() {
    let d = tmpdir("control_bad");
    for (body, field) in [
        (
            r#"{"control": {"attitude": {"mode": "hold_orbital", "natural_frequency_rad_s": 0.1, "damping_ratio": -1, "max_torque_n_m": [1, 1, 1]}}}"#,
            "control.attitude.damping_ratio",
        ),
        (r#"{"control": {"thrust_profile": {"kind": "ramp", "ramp_s": 0}}}"#, "control.thrust_profile.ramp_s"),
        (
            r#"{"control": {"thrust_profile": {"kind": "table", "points": [{"t_s": 5, "factor": 1}, {"t_s": 5, "factor": 0}]}}}"#,
            "control.thrust_profile.points[1].t_s",
        ),
        (
            r#"{"control": {"thrust_feedback": {"damping_n_s_m": 10, "min_n": 2, "max_n": 1}}}"#,
            "control.thrust_feedback.max_n",
        ),
        (
            r#"{"control": {"thrust_profile": {"kind": "shaped", "shaper": "zv", "damping_ratio": 1.5}}}"#,
            "control.thrust_profile.damping_ratio",
        ),
        (r#"{"control": {"attitude": {"mode": "sideways"}}}"#, "control.attitude"),
        (r#"{"control": {"thrust_direction": "up"}}"#, "control.thrust_direction"),
    ] {
        let f = write(&d, "s.json", body);
        let out = tcs(&["simulate", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{body}: {err}");
        assert!(err.contains(field), "{body}: message should name {field}: {err}");
    }
}

/// The time series carries the thrust and the controller's torque: a ZV
/// shaper's first impulse is A1 = 1/(1 + K) of the thrust until half the
/// damped period of the tow's mode (4.29 s for Table 1), then the full
/// thrust; a tug started 1° off H gets a restoring torque about z.
#[test]
fn time_series_show_the_shaped_thrust_and_the_torque() {
    let d = tmpdir("control_series");
    let body = format!(
        r#"{{"thrust_n": 2, "duration_s": 10, "deviation": {{"tug_euler_deg": [1, 0, 0]}},
        "control": {{"thrust_profile": {{"kind": "shaped", "shaper": "zv"}}, "attitude": {PD}}}}}"#
    );
    let f = write(&d, "s.json", &body);
    let out_dir = d.join("out");
    let out = tcs(&["simulate", f.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--sample-every", "0.5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(out_dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (t, f_n, tz) = (col("t_s"), col("thrust_n"), col("tug_torque_z_n_m"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let mode = tcs_core::control::longitudinal_mode(&tcs_core::Params::default());
    let imp = tcs_core::control::shaper_impulses(tcs_core::control::Shaper::Zv, mode);
    let (a1, t2) = (imp[0].0, imp[1].1);
    assert!((t2 - 4.283).abs() < 1e-2, "half period {t2}");
    for r in &rows {
        let want = if r[t] < t2 { 2.0 * a1 } else { 2.0 };
        assert!((r[f_n] - want).abs() < 1e-12, "t = {}: thrust {} vs {want}", r[t], r[f_n]);
    }
    // α = +1° about z: the PD's torque −I_z ωn² e is negative at the start
    // (e = 2 sin(α/2), 350 kg m² × 0.01 × 0.01745 = 0.061 N·m).
    assert!((rows[0][tz] + 350.0 * 0.01 * 2.0 * (0.5f64.to_radians()).sin()).abs() < 1e-6, "{}", rows[0][tz]);
}

/// A control number is a dispersion path when the base sets its section;
/// a variant that lacks it is refused before any run (exit 2 naming the
/// path and the variant).
#[test]
fn control_numbers_disperse_where_every_variant_has_them() {
    let d = tmpdir("control_disperse");
    let good = format!(
        r#"{{"name": "gains", "seed": 3, "samples": 4, "thrust_n": [2],
        "base": {{"duration_s": 20, "control": {{"attitude": {PD}}}}},
        "dispersions": {{"control.attitude.natural_frequency_rad_s": {{"uniform": [0.05, 0.2]}}}}}}"#
    );
    let f = write(&d, "good.json", &good);
    let out_dir = d.join("out");
    let out = tcs(&["campaign", "run", f.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(out_dir.join("runs.jsonl")).unwrap();
    let values: Vec<f64> = text
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            v["values"]["control.attitude.natural_frequency_rad_s"].as_f64().unwrap()
        })
        .collect();
    assert_eq!(values.len(), 4);
    assert!(values.iter().all(|x| (0.05..0.2).contains(x)), "{values:?}");
    let bad = format!(
        r#"{{"name": "gains", "seed": 3, "samples": 4, "thrust_n": [2],
        "base": {{"duration_s": 20, "control": {{"attitude": {PD}}}}},
        "dispersions": {{"control.attitude.natural_frequency_rad_s": {{"uniform": [0.05, 0.2]}}}},
        "variants": [{{"name": "pd", "overrides": {{}}}}, {{"name": "off", "overrides": {{"control.attitude": null}}}}]}}"#
    );
    let f = write(&d, "bad.json", &bad);
    let out = tcs(&["campaign", "run", f.to_str().unwrap(), "--out", d.join("out2").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("dispersions.control.attitude.natural_frequency_rad_s") && err.contains("`off`"), "{err}");
    // Without the section in the base the path is unknown.
    let none = r#"{"name": "g", "seed": 3, "samples": 4, "thrust_n": [2],
        "dispersions": {"control.attitude.natural_frequency_rad_s": {"uniform": [0.05, 0.2]}}}"#;
    let f = write(&d, "none.json", none);
    let out = tcs(&["campaign", "run", f.to_str().unwrap(), "--out", d.join("out3").to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The paired campaign on a tumbling target: the uncontrolled tug loses
/// its attitude in every run (as the shipped dispersion campaign shows at
/// 88–98%), the PD-held one in none; on the same samples that is b = n,
/// c = 0 and McNemar's exact p = 2·2^−n.
#[test]
fn attitude_control_removes_attitude_loss_on_the_same_samples() {
    let d = tmpdir("control_paired");
    let text = format!(
        r#"{{"name": "paired", "seed": 5, "samples": 8, "thrust_n": [2], "sampler": "latin_hypercube",
        "base": {{"duration_s": 400}},
        "dispersions": {{"deviation.target_rate_deg_s.x": {{"uniform": [0.8, 1.0]}},
                         "deviation.target_rate_deg_s.z": {{"uniform": [0.8, 1.0]}}}},
        "variants": [{{"name": "uncontrolled", "overrides": {{}}}},
                     {{"name": "pd", "overrides": {{"control.attitude": {PD}}}}}]}}"#
    );
    let f = write(&d, "c.json", &text);
    let out_dir = d.join("out");
    let out = tcs(&["campaign", "run", f.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let map: Value = serde_json::from_slice(&std::fs::read(out_dir.join("risk_map.json")).unwrap()).unwrap();
    let risks = map["comparison"]["variants"][0]["thrust_levels"][0]["risks"].as_array().unwrap();
    let al = risks.iter().find(|r| r["risk"] == "attitude_loss").unwrap();
    eprintln!("attitude loss pairs: {al}");
    let n = al["n_pairs"].as_u64().unwrap();
    assert_eq!(n, 8);
    assert_eq!((al["reference_only"].as_u64(), al["variant_only"].as_u64()), (Some(8), Some(0)), "{al}");
    let p = al["mcnemar_p"].as_f64().unwrap();
    assert!((p - 2.0 * 0.5f64.powi(8)).abs() < 1e-15, "{p}");
}

/// Hostile profiles: a ramp or a shaper shorter than any step (1e-300 s) is
/// a jump, not a step-size underflow: the run is the plain constant thrust's
/// (the tether's peak tension within 1e-6 relative; only the centroid's
/// initial shift, from s(0) = 0, differs). So are a subnormal ramp and
/// table step (5e-324 s), whose slope overflowed to ∞ and made the initial
/// state NaN: a numerical failure at t = 0 (found by the hostile-input hunt).
#[test]
fn profiles_shorter_than_a_step_are_jumps() {
    let d = tmpdir("control_tiny");
    let peak = |control: &str| {
        let f = write(&d, "s.json", &format!(r#"{{"thrust_n": 2, "duration_s": 200 {control}}}"#));
        let out = tcs(&["simulate", f.to_str().unwrap(), "--json"]);
        assert!(out.status.success(), "{control}: {}", String::from_utf8_lossy(&out.stderr));
        let m: Value = serde_json::from_slice(&out.stdout).unwrap();
        m["tether_tension_max_n"].as_f64().unwrap()
    };
    let plain = peak("");
    for c in [
        r#", "control": {"thrust_profile": {"kind": "ramp", "ramp_s": 1e-300}}"#,
        r#", "control": {"thrust_profile": {"kind": "shaped", "shaper": "zvd", "frequency_hz": 1e300}}"#,
        r#", "control": {"thrust_profile": {"kind": "ramp", "ramp_s": 5e-324}}"#,
        r#", "control": {"thrust_profile": {"kind": "ramp", "ramp_s": 5e-324, "shape": "cosine"}}"#,
        r#", "control": {"thrust_profile": {"kind": "table", "points": [{"t_s": 0, "factor": 0}, {"t_s": 5e-324, "factor": 1}]}}"#,
    ] {
        let p = peak(c);
        assert!((p - plain).abs() < 1e-6 * plain, "{c}: {p} vs {plain}");
    }
}

/// The limits hold exactly: the length-rate feedback's thrust never leaves
/// [min_n, max_n] and sits on max_n while the tether shortens fast (the
/// bound is a located switch, not a clip of an overshooting step), and the
/// PD's torque never exceeds its limit while a large initial error holds it
/// there.
#[test]
fn thrust_bounds_and_torque_limits_hold_exactly() {
    let d = tmpdir("control_limits");
    let body = r#"{"thrust_n": 2, "duration_s": 120,
        "deviation": {"rel_velocity_m_s": [0, 0.3, 0], "tug_euler_deg": [30, 0, 0]},
        "control": {"thrust_feedback": {"damping_n_s_m": 50, "min_n": 0.5, "max_n": 3},
                    "attitude": {"mode": "hold_orbital", "natural_frequency_rad_s": 0.2, "damping_ratio": 0.7,
                                 "max_torque_n_m": [0.05, 0.05, 0.05]}}}"#;
    let f = write(&d, "s.json", body);
    let out_dir = d.join("out");
    let out = tcs(&["simulate", f.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--sample-every", "0.1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(out_dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (fc, tz) = (col("thrust_n"), col("tug_torque_z_n_m"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let thrust: Vec<f64> = rows.iter().map(|r| r[fc]).collect();
    assert!(thrust.iter().all(|x| (0.5..=3.0).contains(x)), "thrust outside its bounds");
    let at_max = thrust.iter().filter(|x| **x == 3.0).count();
    let at_min = thrust.iter().filter(|x| **x == 0.5).count();
    let torque: Vec<f64> = rows.iter().map(|r| r[tz]).collect();
    assert!(torque.iter().all(|x| x.abs() <= 0.05), "torque beyond its limit");
    let at_limit = torque.iter().filter(|x| x.abs() == 0.05).count();
    eprintln!(
        "samples: {} at max thrust, {} at min, {} at the torque limit, of {}",
        at_max,
        at_min,
        at_limit,
        rows.len()
    );
    assert!(at_max > 0 && at_limit > 100, "the limits must be reached: {at_max}, {at_limit}");
}
