//! The check that ends every journal line tcs writes (`runs.jsonl`,
//! `probes.jsonl`, a study's `evaluations.jsonl`).
//!
//! A line is a JSON object whose last member is `"check"`: the first 16
//! hexadecimal digits of SHA-256 over the key (the hash of the campaign,
//! envelope or study the line belongs to), a newline, and the line's bytes
//! up to that member, followed by `}`: i.e. the object as it would read
//! without the check. Readers that believe a line (resume, merge, the
//! reports, the tables, rerun) verify it first and refuse a line whose
//! check is missing or wrong, naming the file and line.
//!
//! What it guards against: a line edited by hand or by a script after tcs
//! wrote it (a margin changed in one place, where every field still agrees
//! with every other), a line copied from another campaign, silent damage.
//! What it is not: an authentication. The key is in the folder's manifest
//! and the digest is documented, so whoever wants to forge a line can;
//! the check makes such an edit deliberate and visible, never an accident.
//!
//! SHA-256 (the `sha2` crate, already the campaign hash's digest) rather
//! than a shorter checksum: one digest for every hash tcs writes, and 64
//! bits of it make an accidental match negligible.

use sha2::{Digest, Sha256};

/// The name of the last member of every sealed line.
pub const FIELD: &str = "check";
/// Hexadecimal digits in a check.
pub const DIGITS: usize = 16;
const PREFIX: &[u8] = b",\"check\":\"";

/// Why a line's check does not hold.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SealError {
    #[error("the line has no `check` (its last member): not written by this version of tcs, or edited")]
    Missing,
    #[error("the line's `check` does not match its content: edited after tcs wrote it")]
    Mismatch,
}

fn digest(key: &str, unsealed: &[u8]) -> String {
    let mut h = Sha256::new();
    h.update(key.as_bytes());
    h.update(b"\n");
    h.update(unsealed);
    let d = h.finalize();
    d.iter().take(DIGITS / 2).map(|b| format!("{b:02x}")).collect()
}

/// `object` (one JSON object, compact, no trailing newline) with its check
/// appended as the last member. An object that is not `{…}` with at least
/// one member is returned as it is (tcs never writes one).
#[must_use]
pub fn seal(key: &str, object: &str) -> String {
    let Some(open) = object.strip_suffix('}').filter(|o| o.starts_with('{') && o.len() > 1) else {
        return object.to_string();
    };
    let check = digest(key, object.as_bytes());
    format!("{open},\"{FIELD}\":\"{check}\"}}")
}

/// Splits a sealed line (with or without its one newline; trailing spaces
/// or a carriage return are not allowed) into the object without its
/// check, returned as owned bytes, and the check.
///
/// # Errors
/// [`SealError::Missing`] if the line does not end with a check member.
pub fn split(line: &[u8]) -> Result<(Vec<u8>, &[u8]), SealError> {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    let n = line.len();
    let tail = PREFIX.len() + DIGITS + 2; // ,"check":" + digits + "}
    if n < tail + 2 || !line.starts_with(b"{") || !line.ends_with(b"\"}") {
        return Err(SealError::Missing);
    }
    let at = n - tail;
    if &line[at..at + PREFIX.len()] != PREFIX {
        return Err(SealError::Missing);
    }
    let check = &line[at + PREFIX.len()..n - 2];
    if !check.iter().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(b)) {
        return Err(SealError::Missing);
    }
    let mut object = line[..at].to_vec();
    object.push(b'}');
    Ok((object, check))
}

/// Verifies a sealed line under `key` and returns the object without its
/// check (what the writer sealed), ready to parse.
///
/// # Errors
/// [`SealError::Missing`] or [`SealError::Mismatch`].
pub fn open(key: &str, line: &[u8]) -> Result<Vec<u8>, SealError> {
    let (object, check) = split(line)?;
    if digest(key, &object).as_bytes() != check {
        return Err(SealError::Mismatch);
    }
    Ok(object)
}

/// Whether a line is not one whole JSON value: what a write cut off
/// leaves. A reader drops such a last line (its run is made again) but
/// refuses a whole line whose seal or content does not hold: an edit.
#[must_use]
pub fn is_torn(line: &[u8]) -> bool {
    serde_json::from_slice::<serde::de::IgnoredAny>(line).is_err()
}

/// Whether `line` (its newline, if any, aside) can be what a write of a
/// line beginning with `start` left when it was cut off: it begins with
/// `start`, or is a non-empty beginning of it. A reader drops only such a
/// torn last line; any other last line is not its journal's (a user's
/// file of the same name) and is refused, never truncated away.
#[must_use]
pub fn is_cut_from(line: &[u8], start: &str) -> bool {
    let l = line.strip_suffix(b"\n").unwrap_or(line);
    !l.is_empty() && (l.starts_with(start.as_bytes()) || start.as_bytes().starts_with(l))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SHA-256("k\n{\"a\":1}") is 4cdbc37b3c3f891d…: computed independently
    /// with Python's hashlib (`hashlib.sha256(b'k\n{"a":1}').hexdigest()`).
    #[test]
    fn the_check_is_the_documented_digest() {
        let line = seal("k", r#"{"a":1}"#);
        let want = format!("{{\"a\":1,\"check\":\"{}\"}}", &PY_DIGEST[..DIGITS]);
        assert_eq!(line, want);
        assert_eq!(open("k", line.as_bytes()).unwrap(), br#"{"a":1}"#.to_vec());
        assert_eq!(open("k", format!("{line}\n").as_bytes()).unwrap(), br#"{"a":1}"#.to_vec());
        assert_eq!(open("k", format!("{line}\r\n").as_bytes()), Err(SealError::Missing));
    }
    const PY_DIGEST: &str = "4cdbc37b3c3f891d14ff7a20b16087486c07c189001c6d7b257ed2ac21b22a7c";

    #[test]
    fn an_edit_a_missing_check_or_another_key_is_refused() {
        let line = seal("k", r#"{"a":1,"b":[2,3]}"#);
        assert_eq!(open("other", line.as_bytes()), Err(SealError::Mismatch));
        assert_eq!(open("k", line.replace("[2,3]", "[2,4]").as_bytes()), Err(SealError::Mismatch));
        assert_eq!(open("k", br#"{"a":1,"b":[2,3]}"#), Err(SealError::Missing));
        assert_eq!(open("k", format!("{line} ").as_bytes()), Err(SealError::Missing));
        assert_eq!(open("k", line.to_uppercase().as_bytes()), Err(SealError::Missing));
        assert_eq!(open("k", b""), Err(SealError::Missing));
        assert_eq!(seal("k", "{}"), "{}");
    }

    #[test]
    fn only_a_beginning_of_a_line_is_a_torn_write() {
        for cut in [&b"{\"index\":3,\"camp"[..], b"{\"ind", b"{", b"{\"index\":"] {
            assert!(is_cut_from(cut, "{\"index\":"), "{cut:?}");
        }
        for other in [&b"x\n"[..], b"", b"\n", b"{\"hash\":\"ab", b"index,thrust_n"] {
            assert!(!is_cut_from(other, "{\"index\":"), "{other:?}");
        }
    }
}
