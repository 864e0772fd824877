//! Terminal text: lines that fit in [`WIDTH`] columns, numbers with
//! sensible significant digits, plurals.

/// The widest line a terminal summary prints (columns).
pub const WIDTH: usize = 100;

/// Columns taken by `s` (one per character: the summaries are ASCII and a
/// few one-column symbols).
pub fn width(s: &str) -> usize {
    s.chars().count()
}

/// `text` wrapped at spaces to [`WIDTH`] columns: the first line starts
/// with `first`, the others with `rest`; every line ends with a newline.
/// A single word longer than the line is left whole.
pub fn wrap(text: &str, first: &str, rest: &str) -> String {
    let mut out = String::new();
    let mut line = first.to_string();
    let mut empty = true;
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        if !empty && width(&line) + 1 + width(word) > WIDTH {
            out += &line;
            out.push('\n');
            line = rest.to_string();
            empty = true;
        }
        if !empty {
            line.push(' ');
        }
        line += word;
        empty = false;
    }
    out += &line;
    out.push('\n');
    out
}

/// `x` with 3 significant digits, no exponent for the rates a campaign
/// prints (0.0123, 1.23, 12.3, 123, 12345).
pub fn sig3(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    let digits = (2 - magnitude).clamp(0, 12) as usize;
    let s = format!("{x:.digits$}");
    // 99.96 rounds to 100.0: one decade up, one decimal fewer.
    match s.parse::<f64>() {
        Ok(r) if digits > 0 && r.abs() >= 10f64.powi(magnitude + 1) => format!("{x:.prec$}", prec = digits - 1),
        _ => s,
    }
}

/// `n thing` or `n things`.
pub fn count(n: u64, thing: &str) -> String {
    if n == 1 {
        format!("1 {thing}")
    } else {
        format!("{n} {thing}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_every_line_within_the_width() {
        let text = "unsafe from 0.4102 m/s, safe from 1.3125 m/s, ".repeat(8);
        let w = wrap(&text, "    ", "      ");
        assert!(w.lines().count() >= 4, "{w}");
        assert!(w.lines().all(|l| width(l) <= WIDTH), "{w}");
        assert!(w.starts_with("    unsafe") && w.lines().nth(1).unwrap().starts_with("      "));
        // Nothing lost: the words in order.
        let back: Vec<&str> = w.split_whitespace().collect();
        assert_eq!(back, text.split_whitespace().collect::<Vec<_>>());
        assert_eq!(wrap("short", "  ", "  "), "  short\n");
    }

    #[test]
    fn three_significant_digits_and_plurals() {
        assert_eq!(sig3(11.6667), "11.7");
        assert_eq!(sig3(0.05012), "0.0501");
        assert_eq!(sig3(1.234), "1.23");
        assert_eq!(sig3(432.6), "433");
        assert_eq!(sig3(12345.6), "12346");
        assert_eq!(sig3(99.96), "100");
        assert_eq!(sig3(9.996), "10.0");
        assert_eq!(sig3(0.09996), "0.100");
        assert_eq!(count(1, "thread"), "1 thread");
        assert_eq!(count(2, "thread"), "2 threads");
    }
}
