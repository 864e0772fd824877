//! Reading input files: errors name the file, the field path and the line.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::exit::BadInput;

/// Parses a JSON file into `T`; a failure names the file, the field path
/// (e.g. `deviation.target_rate_deg_s`) and the line and column.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| BadInput(format!("{}: cannot read: {e}", path.display())))?;
    parse_json(&text, &path.display().to_string())
}

pub fn parse_json<T: DeserializeOwned>(text: &str, origin: &str) -> anyhow::Result<T> {
    let de = &mut serde_json::Deserializer::from_str(text);
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Ok(v),
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let field = if path.is_empty() || path == "." { String::new() } else { format!(" field `{path}`:") };
            Err(BadInput(format!("{origin}:{}:{}:{field} {inner}", inner.line(), inner.column())).into())
        }
    }
}
