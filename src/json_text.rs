//! JSON text with the non-JSON number tokens `NaN`, `Infinity` and `-Infinity` that numeric
//! tools write: they are replaced by marker strings before parsing, so the parser accepts the
//! text and the caller can report each one with its path instead of a bare syntax error. The
//! lowest layer: it uses nothing else of the crate.

/// What a marked token becomes: a string that JSON text cannot hold raw (it starts with NUL, so
/// it is written escaped), followed by the token.
pub const NON_FINITE_MARK: &str = "\u{0}non-finite:";

/// `text` with every `NaN`, `Infinity` and `-Infinity` outside strings replaced by the string
/// `NON_FINITE_MARK + token`; true when any was found. Strings are walked in whole UTF-8
/// characters, escapes included.
pub fn mark_non_finite_tokens(text: &str) -> (String, bool) {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut found = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else if let Some(token) = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t))
        {
            out.push_str("\"\\u0000non-finite:");
            out.push_str(token);
            out.push('"');
            rest = &rest[token.len()..];
            found = true;
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    (out, found)
}

/// The token of a marked string (`NaN`, `Infinity` or `-Infinity`).
pub fn marked_token(s: &str) -> Option<&str> {
    s.strip_prefix(NON_FINITE_MARK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_outside_strings_are_marked_and_strings_of_any_script_pass_through() {
        let text = r#"{"a": NaN, "b": [-Infinity, 1], "c": "NaN \"é\\ 漢字 \u00e9"}"#;
        let (out, found) = mark_non_finite_tokens(text);
        assert!(found);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(marked_token(v["a"].as_str().unwrap()), Some("NaN"));
        assert_eq!(marked_token(v["b"][0].as_str().unwrap()), Some("-Infinity"));
        assert_eq!(v["c"], "NaN \"é\\ 漢字 é");
        // A backslash before a multi-byte character (invalid JSON) must not panic here.
        let (_, found) = mark_non_finite_tokens("\"\\é\" NaN");
        assert!(found);
    }
}
