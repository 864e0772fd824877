//! "Did you mean": the nearest of a set of names to a misspelt one, for
//! messages about unknown fields, dispersion paths and values.
//!
//! The measure is `strsim`'s Jaro–Winkler similarity (what clap uses for
//! its own suggestions), which favours a shared beginning: a field path
//! with its last part wrong (`deviation.rel_velocity_m_s.w`) finds its
//! siblings, a name with a letter missing (`thrust`) the one it lacks.

/// The similarity above which a name is offered as a suggestion.
const THRESHOLD: f64 = 0.8;

/// The candidate most like `name`, if one is like it at all.
pub fn nearest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|c| (strsim::jaro_winkler(name, c), c))
        .filter(|(s, _)| *s >= THRESHOLD)
        // The first of equally similar ones: the order given.
        .fold(None, |best: Option<(f64, &str)>, (s, c)| match best {
            Some((b, _)) if b >= s => best,
            _ => Some((s, c)),
        })
        .map(|(_, c)| c)
}

/// serde's messages in the words of the rest: `expected f64` as "a
/// number", integers as whole numbers, and an unknown field or variant
/// followed by the nearest expected name ("did you mean `thrust_n`?").
pub fn friendly(message: &str) -> String {
    let mut m = message.to_string();
    for (from, to) in [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u16", "expected a whole number ≥ 0"),
        ("expected u8", "expected a whole number ≥ 0"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
    ] {
        m = m.replace(from, to);
    }
    for kind in ["unknown field `", "unknown variant `"] {
        let Some(rest) = m.strip_prefix(kind) else { continue };
        let Some((name, tail)) = rest.split_once('`') else { continue };
        let expected: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
        if let Some(near) = nearest(name, expected.iter().copied()) {
            return format!("{m} (did you mean `{near}`?)");
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggests_the_nearest_and_nothing_unlike() {
        let paths = ["deviation.rel_velocity_m_s.x", "deviation.rel_velocity_m_s.y", "params.node_mass_kg"];
        assert_eq!(nearest("deviation.rel_velocity_m_s.w", paths), Some("deviation.rel_velocity_m_s.x"));
        assert_eq!(nearest("params.node_mass", paths), Some("params.node_mass_kg"));
        assert_eq!(nearest("zzz", paths), None);
    }

    #[test]
    fn serde_messages_in_plain_words() {
        assert_eq!(
            friendly("unknown field `thrust`, expected one of `name`, `thrust_n`, `base`"),
            "unknown field `thrust`, expected one of `name`, `thrust_n`, `base` (did you mean `thrust_n`?)"
        );
        assert_eq!(
            friendly("unknown variant `sobel`, expected one of `random`, `latin_hypercube`, `sobol`, `grid`"),
            "unknown variant `sobel`, expected one of `random`, `latin_hypercube`, `sobol`, `grid` (did you mean `sobol`?)"
        );
        assert_eq!(
            friendly("invalid type: string \"1\", expected f64"),
            "invalid type: string \"1\", expected a number"
        );
        assert_eq!(
            friendly("invalid value: integer `-1`, expected u64"),
            "invalid value: integer `-1`, expected a whole number ≥ 0"
        );
        assert_eq!(
            friendly("unknown field `qq`, expected `fields` or `matrix`"),
            "unknown field `qq`, expected `fields` or `matrix`"
        );
    }
}
