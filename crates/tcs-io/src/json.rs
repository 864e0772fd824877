//! Strict JSON for every file tcs reads: one document and nothing after it,
//! no duplicate keys anywhere (serde_json's maps would keep the last one
//! silently), objects written as objects (serde also accepts a struct as a
//! positional array, `[]` for a whole scenario), unknown fields refused by
//! the types themselves. Errors name the origin, line, column and field path.

use serde::de::{DeserializeOwned, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::Serialize;
use serde_json::Value;

/// Why a JSON text was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}{}:{} {message}", if *line == 0 { String::new() } else { format!(":{line}:{column}") }, if field.is_empty() { String::new() } else { format!(" field `{field}`:") })]
pub struct JsonError {
    pub origin: String,
    pub line: usize,
    pub column: usize,
    /// Dotted path of the offending field ("" for the document).
    pub field: String,
    pub message: String,
}

impl tcs_core::Classified for JsonError {
    fn kind(&self) -> tcs_core::ErrorKind {
        tcs_core::ErrorKind::BadInput
    }
}

/// Parses `text` into `T` strictly (see the module doc).
pub fn parse<T: DeserializeOwned + Serialize>(text: &str, origin: &str) -> Result<T, JsonError> {
    parse_limited(text, origin, usize::MAX)
}

/// [`parse`] of at most `max_values` JSON values (numbers, strings,
/// arrays, objects…): an input file of a few megabytes made of empty
/// arrays (`[[],[],…]`) is millions of values, and reading it whole took
/// 1.4 GB before its first wrong type was named.
pub fn parse_limited<T: DeserializeOwned + Serialize>(
    text: &str,
    origin: &str,
    max_values: usize,
) -> Result<T, JsonError> {
    let fail = |line, column, field: String, message: String| JsonError {
        origin: origin.to_string(),
        line,
        column,
        field,
        message,
    };
    // 1. Syntax, trailing content and duplicate keys.
    let mut de = serde_json::Deserializer::from_str(text);
    let count = std::cell::Cell::new(0usize);
    let shape = match (Walk { path: String::new(), count: &count, max: max_values }).deserialize(&mut de) {
        Ok(v) => v,
        Err(e) => {
            let msg = e.to_string();
            // serde_json appends " at line L column C"; keep our own form.
            let msg = msg.rsplit_once(" at line ").map_or(msg.clone(), |(m, _)| m.to_string());
            let (field, msg) = match msg.split_once('\u{1}') {
                Some((f, m)) => (f.to_string(), m.to_string()),
                None => (String::new(), msg),
            };
            return Err(fail(e.line(), e.column(), field, msg));
        }
    };
    if let Err(e) = de.end() {
        return Err(fail(e.line(), e.column(), String::new(), "trailing content after the JSON document".into()));
    }
    // 2. The types (unknown fields, wrong types), with the field path.
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = match serde_path_to_error::deserialize(&mut de) {
        Ok(v) => v,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let field = if path == "." { String::new() } else { path };
            let msg = inner.to_string();
            let msg = msg.rsplit_once(" at line ").map_or(msg.clone(), |(m, _)| m.to_string());
            return Err(fail(inner.line(), inner.column(), field, crate::suggest::friendly(&msg)));
        }
    };
    // 3. An array where the type has an object: serde's positional form.
    let back = serde_json::to_value(&value).map_err(|e| fail(0, 0, String::new(), e.to_string()))?;
    if let Some(field) = positional(&shape, &back, "") {
        return Err(fail(
            0,
            0,
            field,
            "an object {...} is needed here, not an array (positional form is not accepted)".into(),
        ));
    }
    Ok(value)
}

/// The first path where `input` has an array and the parsed value an object.
fn positional(input: &Value, parsed: &Value, path: &str) -> Option<String> {
    let join = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match (input, parsed) {
        (Value::Array(_), Value::Object(_)) => Some(if path.is_empty() { ".".into() } else { path.to_string() }),
        (Value::Object(a), Value::Object(b)) => {
            a.iter().find_map(|(k, v)| b.get(k).and_then(|w| positional(v, w, &join(k))))
        }
        (Value::Array(a), Value::Array(b)) => {
            a.iter().zip(b).enumerate().find_map(|(i, (v, w))| positional(v, w, &join(&i.to_string())))
        }
        _ => None,
    }
}

/// A visitor that builds a [`Value`] and refuses duplicate keys, naming the path.
struct Walk<'c> {
    path: String,
    /// Values met so far, and the most allowed.
    count: &'c std::cell::Cell<usize>,
    max: usize,
}

impl<'de> DeserializeSeed<'de> for Walk<'_> {
    type Value = Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        let n = self.count.get() + 1;
        self.count.set(n);
        if n > self.max {
            return Err(serde::de::Error::custom(format!(
                "{}\u{1}more than {} JSON values: no input of tcs has so many (a limit against memory exhaustion)",
                self.path, self.max
            )));
        }
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Walk<'_> {
    type Value = Value;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        while let Some(v) = seq.next_element_seed(Walk {
            path: format!("{}.{}", self.path, out.len()),
            count: self.count,
            max: self.max,
        })? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = serde_json::Map::new();
        while let Some(k) = map.next_key::<String>()? {
            let path = if self.path.is_empty() { k.clone() } else { format!("{}.{k}", self.path) };
            if out.contains_key(&k) {
                // \u{1} separates the field path from the message (see parse).
                return Err(serde::de::Error::custom(format!("{path}\u{1}duplicate key `{k}`")));
            }
            let v = map.next_value_seed(Walk { path, count: self.count, max: self.max })?;
            out.insert(k, v);
        }
        Ok(Value::Object(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use tcs_core::Scenario;

    /// A file with a map of named entries, as a campaign's `dispersions`.
    #[derive(Debug, serde::Deserialize, serde::Serialize)]
    #[serde(deny_unknown_fields)]
    struct Named {
        #[allow(dead_code)]
        name: String,
        #[allow(dead_code)]
        dispersions: BTreeMap<String, Value>,
    }

    #[test]
    fn trailing_content_is_refused() {
        let e = parse::<Scenario>("{} x", "s.json").unwrap_err();
        assert_eq!(e.to_string(), "s.json:1:4: trailing content after the JSON document");
        assert!(parse::<Scenario>("{}\n\n", "s.json").is_ok());
    }

    #[test]
    fn positional_forms_are_refused() {
        let e = parse::<Scenario>("[]", "s.json").unwrap_err();
        assert!(e.message.contains("positional"), "{e}");
        assert_eq!(e.field, ".");
        let e = parse::<Scenario>(r#"{"thresholds": []}"#, "s.json").unwrap_err();
        assert_eq!(e.field, "thresholds", "{e}");
        // A vector stays an array.
        parse::<Scenario>(r#"{"deviation": {"target_rate_deg_s": [0, 0, 1]}}"#, "s.json").unwrap();
    }

    #[test]
    fn duplicate_keys_are_refused_with_their_path() {
        let text = r#"{"name": "d",
            "dispersions": {"params.node_mass_kg": {"fixed": 1}, "params.node_mass_kg": {"fixed": 2}}}"#;
        let e = parse::<Named>(text, "c.json").unwrap_err();
        assert_eq!(e.field, "dispersions.params.node_mass_kg", "{e}");
        assert!(e.message.contains("duplicate key `params.node_mass_kg`"), "{e}");
        assert_eq!(e.line, 2);
    }

    #[test]
    fn type_errors_name_the_field() {
        let e = parse::<Scenario>(r#"{"thresholds": {"collision_distance_m": "far"}}"#, "s.json").unwrap_err();
        assert_eq!(e.field, "thresholds.collision_distance_m");
        assert!(e.to_string().starts_with("s.json:1:"), "{e}");
    }
}
