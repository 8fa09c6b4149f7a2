//! The JSON writer every report uses: strings escaped as RFC 8259 requires, numbers that
//! JSON can hold (a NaN or an infinity is `null`).

use std::fmt::Write as _;

/// `s` as a JSON string, quotes included: `"` and `\` escaped, control characters as
/// `\n`, `\r`, `\t` or `\u00XX`.
pub fn string(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            '\r' => o.push_str("\\r"),
            '\t' => o.push_str("\\t"),
            c if u32::from(c) < 0x20 => {
                let _ = write!(o, "\\u{:04x}", u32::from(c));
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// `x` as a JSON number (Rust's shortest round-trip digits), or `null` if it is not finite.
pub fn number(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_escape_quotes_backslashes_and_control_characters() {
        assert_eq!(string("a\"b\\c"), r#""a\"b\\c""#);
        assert_eq!(string("l\n\r\t\u{1}é"), "\"l\\n\\r\\t\\u0001é\"");
    }

    #[test]
    fn numbers_that_json_cannot_hold_are_null() {
        assert_eq!(number(0.25), "0.25");
        assert_eq!(number(1e300), format!("{}", 1e300));
        assert_eq!(number(f64::NAN), "null");
        assert_eq!(number(f64::NEG_INFINITY), "null");
    }
}
