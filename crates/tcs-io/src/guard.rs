//! A panic inside one run is that run's failure, not the campaign's end.

use tcs_core::{Classified, ErrorKind};

/// A caught panic: a bug reached by some input (shown as `panic: <message>`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("panic: {0}")]
pub struct Panic(pub String);

impl Classified for Panic {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Internal
    }
}

/// Runs `f`; a panic becomes [`Panic`] with its message. (The panic hook
/// still prints the message and location on stderr.)
pub fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, Panic> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        let what = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        Panic(what)
    })
}

#[cfg(test)]
mod tests {
    use super::catch_panic;

    #[test]
    fn a_panic_becomes_a_message() {
        assert_eq!(catch_panic(|| 7), Ok(7));
        let v: Vec<u32> = Vec::new();
        let i = v.len() + 3;
        let e = catch_panic(|| v[i]).unwrap_err();
        assert_eq!(e.to_string(), "panic: index out of bounds: the len is 0 but the index is 3");
        let e = catch_panic(|| -> u8 { panic!("custom {}", 5) }).unwrap_err();
        assert_eq!(e.to_string(), "panic: custom 5");
    }
}
