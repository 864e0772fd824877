//! Field paths into a scenario: `deviation.target_rate_deg_s.z`,
//! `params.node_mass_kg`, `params.bridle_points_m.0.x`, ...
//!
//! The valid paths are every numeric leaf of the default scenario (3-vectors
//! addressed by `x`, `y`, `z`; the swing pair by `theta`, `phi`; other array
//! elements by their index), plus the optional numbers that default to null
//! (`params.tether_stiffness_n_m`, `thresholds.rupture_load_n`). `thrust_n`
//! has its own list in a campaign, and `tolerance.*` is numerics, not
//! physics: neither is a dispersion path.

use serde_json::Value;
use tcs_core::Scenario;

const OPTIONAL_NUMBERS: [&str; 2] = ["params.tether_stiffness_n_m", "thresholds.rupture_load_n"];

fn component_names(path: &str, len: usize) -> Vec<String> {
    if path == "deviation.swing_deg" && len == 2 {
        return vec!["theta".into(), "phi".into()];
    }
    if len == 3 {
        return vec!["x".into(), "y".into(), "z".into()];
    }
    (0..len).map(|i| i.to_string()).collect()
}

fn walk(prefix: &str, v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                walk(&p, x, out);
            }
        }
        Value::Array(a) => {
            for (name, x) in component_names(prefix, a.len()).iter().zip(a) {
                walk(&format!("{prefix}.{name}"), x, out);
            }
        }
        Value::Number(_) => out.push(prefix.to_string()),
        _ => {}
    }
}

/// Every valid dispersion path, sorted.
pub fn valid_paths() -> Vec<String> {
    let v = serde_json::to_value(Scenario::default()).expect("scenario serialises");
    valid_paths_in(&v)
}

/// The message for `path`, not one of `valid`: the nearest valid path
/// first ("did you mean"), then the valid paths of its section (all
/// `deviation.` paths for a mistyped deviation) or, when its first part
/// is no section either, every valid path.
pub fn unknown_path_message(path: &str, valid: &[String]) -> String {
    let near = tcs_io::suggest::nearest(path, valid.iter().map(String::as_str));
    let section = path.split('.').next().unwrap_or("");
    let prefix = format!("{section}.");
    let same: Vec<&str> = valid.iter().map(String::as_str).filter(|p| p.starts_with(&prefix)).collect();
    let list = if same.is_empty() {
        format!("valid paths: {}", valid.join(", "))
    } else {
        format!("valid paths under `{prefix}`: {}", same.join(", "))
    };
    match near {
        Some(n) => format!("unknown field path `{path}`; did you mean `{n}`? ({list})"),
        None => format!("unknown field path `{path}`; {list}"),
    }
}

/// The dispersion paths of a serialised scenario: those of the default
/// scenario plus every numeric leaf it has beyond them (the numbers of a
/// `control` section it sets, e.g. `control.attitude.natural_frequency_rad_s`
/// or `control.thrust_profile.ramp_s`), sorted.
pub fn valid_paths_in(v: &Value) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(d) = serde_json::to_value(Scenario::default()) {
        walk("", &d, &mut out);
    }
    walk("", v, &mut out);
    out.extend(OPTIONAL_NUMBERS.iter().map(|s| s.to_string()));
    out.retain(|p| p != "thrust_n" && !p.starts_with("tolerance."));
    out.sort();
    out.dedup();
    out
}

fn index_of(component: &str, path_so_far: &str, len: usize) -> Option<usize> {
    component_names(path_so_far, len).iter().position(|n| n == component)
}

/// Why a field path does not lead to a value of the scenario (bad input:
/// the path comes from a campaign, envelope or study file).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    #[error("no field `{0}`")]
    NoField(String),
    #[error("no component `{0}`")]
    NoComponent(String),
    #[error("`{0}` is not a structure")]
    NotAStructure(String),
    #[error("`{at}` is a value, not a structure: it has no field `{part}`")]
    ValueHasNoField { at: String, part: String },
    #[error("empty path `{0}`")]
    Empty(String),
    #[error("`{0}` is not a dotted field path")]
    NotAPath(String),
    #[error("at most {max} parts in a field path, got {got}")]
    TooManyParts { max: usize, got: usize },
}

impl tcs_core::Classified for PathError {
    fn kind(&self) -> tcs_core::ErrorKind {
        tcs_core::ErrorKind::BadInput
    }
}

/// Sets the number at `path` in a serialised scenario. The path must be one
/// of [`valid_paths`].
pub fn set(v: &mut Value, path: &str, x: f64) -> Result<(), PathError> {
    let mut cur = v;
    let mut so_far = String::new();
    let parts: Vec<&str> = path.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        let next_path = if so_far.is_empty() { part.to_string() } else { format!("{so_far}.{part}") };
        cur = match cur {
            Value::Object(m) => {
                if last {
                    m.insert(part.to_string(), Value::from(x));
                    return Ok(());
                }
                m.get_mut(*part).ok_or_else(|| PathError::NoField(next_path.clone()))?
            }
            Value::Array(a) => {
                let len = a.len();
                let k = index_of(part, &so_far, len).ok_or_else(|| PathError::NoComponent(next_path.clone()))?;
                if last {
                    a[k] = Value::from(x);
                    return Ok(());
                }
                &mut a[k]
            }
            _ => return Err(PathError::NotAStructure(so_far)),
        };
        so_far = next_path;
    }
    Err(PathError::Empty(path.to_string()))
}

/// Sets any JSON value at `path` of a serialised scenario (a variant's
/// override): objects are addressed by key, arrays by their component names
/// (`x`, `y`, `z`, `theta`, `phi`, or the index). A missing or null object on
/// the way is created, so that a whole section (`control.attitude`) can be
/// set where the default scenario has none; whether the result is a valid
/// scenario is for its deserialisation to say.
pub fn set_value(v: &mut Value, path: &str, x: Value) -> Result<(), PathError> {
    if path.is_empty() || path.split('.').any(str::is_empty) {
        return Err(PathError::NotAPath(path.to_string()));
    }
    let parts: Vec<&str> = path.split('.').collect();
    if parts.len() > tcs_io::limits::MAX_PATH_PARTS {
        return Err(PathError::TooManyParts { max: tcs_io::limits::MAX_PATH_PARTS, got: parts.len() });
    }
    let mut cur = v;
    let mut so_far = String::new();
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        let next_path = if so_far.is_empty() { part.to_string() } else { format!("{so_far}.{part}") };
        if cur.is_null() {
            *cur = Value::Object(Default::default());
        }
        cur = match cur {
            Value::Object(m) => {
                if last {
                    m.insert(part.to_string(), x);
                    return Ok(());
                }
                m.entry(part.to_string()).or_insert(Value::Null)
            }
            Value::Array(a) => {
                let len = a.len();
                let k = index_of(part, &so_far, len).ok_or_else(|| PathError::NoComponent(next_path.clone()))?;
                if last {
                    a[k] = x;
                    return Ok(());
                }
                &mut a[k]
            }
            _ => return Err(PathError::ValueHasNoField { at: so_far, part: part.to_string() }),
        };
        so_far = next_path;
    }
    unreachable!("a non-empty path ends in its last part")
}

/// The value at `path` of a serialised scenario (any JSON; None where the
/// path leads nowhere).
pub fn get_value<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    let mut cur = v;
    let mut so_far = String::new();
    for part in path.split('.') {
        cur = match cur {
            Value::Object(m) => m.get(part)?,
            Value::Array(a) => a.get(index_of(part, &so_far, a.len())?)?,
            _ => return None,
        };
        so_far = if so_far.is_empty() { part.to_string() } else { format!("{so_far}.{part}") };
    }
    Some(cur)
}

/// Reads the number at `path` of a serialised scenario (null → None).
pub fn get(v: &Value, path: &str) -> Option<f64> {
    let mut cur = v;
    let mut so_far = String::new();
    for part in path.split('.') {
        cur = match cur {
            Value::Object(m) => m.get(part)?,
            Value::Array(a) => &a[index_of(part, &so_far, a.len())?],
            _ => return None,
        };
        so_far = if so_far.is_empty() { part.to_string() } else { format!("{so_far}.{part}") };
    }
    cur.as_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_include_components_and_params() {
        let p = valid_paths();
        for want in [
            "deviation.target_rate_deg_s.z",
            "deviation.swing_deg.theta",
            "deviation.tether_elongation_m",
            "params.node_mass_kg",
            "params.bridle_points_m.0.x",
            "params.tether_stiffness_n_m",
            "thresholds.collision_distance_m",
        ] {
            assert!(p.iter().any(|x| x == want), "{want} missing");
        }
        assert!(!p.iter().any(|x| x == "thrust_n" || x.starts_with("tolerance.")));
    }

    /// A base with a control section makes its numbers dispersible.
    #[test]
    fn control_numbers_are_paths_where_the_base_sets_them() {
        let s: Scenario = serde_json::from_value(serde_json::json!({"control": {"attitude": {
            "mode": "hold_orbital", "natural_frequency_rad_s": 0.1, "damping_ratio": 0.7,
            "max_torque_n_m": [1, 2, 3]}}}))
        .unwrap();
        let p = valid_paths_in(&serde_json::to_value(&s).unwrap());
        for want in
            ["control.attitude.natural_frequency_rad_s", "control.attitude.max_torque_n_m.z", "params.node_mass_kg"]
        {
            assert!(p.iter().any(|x| x == want), "{want} missing");
        }
        assert!(!valid_paths().iter().any(|x| x.starts_with("control.")));
    }

    #[test]
    fn set_then_deserialise() {
        let mut v = serde_json::to_value(Scenario::default()).unwrap();
        set(&mut v, "deviation.target_rate_deg_s.z", 1.5).unwrap();
        set(&mut v, "deviation.swing_deg.phi", -2.0).unwrap();
        set(&mut v, "params.tether_stiffness_n_m", 800.0).unwrap();
        set(&mut v, "params.bridle_points_m.2.z", -9.0).unwrap();
        let s: Scenario = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(s.deviation.target_rate_deg_s, [0.0, 0.0, 1.5]);
        assert_eq!(s.deviation.swing_deg, [0.0, -2.0]);
        assert_eq!(s.params.tether_stiffness_n_m, Some(800.0));
        assert_eq!(s.params.bridle_points_m[2], [-2.0, 2.0, -9.0]);
        assert_eq!(get(&v, "deviation.swing_deg.phi"), Some(-2.0));
        assert!(set(&mut v, "deviation.nope.x", 1.0).is_err());
    }

    /// A variant's override sets any value, creates missing objects and
    /// addresses vector components by name.
    #[test]
    fn set_value_sets_objects_and_components() {
        let mut v = serde_json::to_value(Scenario::default()).unwrap();
        set_value(&mut v, "params.tug_control_moment_n_m", serde_json::json!([0, 0, 0.01])).unwrap();
        set_value(&mut v, "params.bridle_points_m.0.x", serde_json::json!(1.5)).unwrap();
        set_value(&mut v, "new.section.mode", serde_json::json!("hold")).unwrap();
        assert_eq!(v["new"], serde_json::json!({"section": {"mode": "hold"}}));
        assert_eq!(get_value(&v, "params.bridle_points_m.0.x"), Some(&serde_json::json!(1.5)));
        assert_eq!(get_value(&v, "params.tug_control_moment_n_m.z"), Some(&serde_json::json!(0.01)));
        assert!(get_value(&v, "params.nope").is_none());
        assert!(set_value(&mut v, "params.node_mass_kg.x", serde_json::json!(1)).is_err());
        assert!(set_value(&mut v, "params..x", serde_json::json!(1)).is_err());
        assert!(set_value(&mut v, "params.bridle_points_m.7.x", serde_json::json!(1)).is_err());
        let deep = vec!["a"; tcs_io::limits::MAX_PATH_PARTS + 1].join(".");
        assert!(set_value(&mut v, &deep, serde_json::json!(1)).unwrap_err().to_string().contains("at most 32 parts"));
    }
}
