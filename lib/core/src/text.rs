//! Text that came from a file, made fit to print in a message.
//!
//! A recording or a calibration file may hold anything: a header of sixteen megabytes, NUL
//! bytes, terminal escape sequences. A message quotes such text through [`shown`], which
//! escapes every control character and cuts it to [`SHOWN_CHARS`] characters, saying how
//! much was left out, so that stderr stays readable and proportional to nothing a file says.

/// The most characters of outside text that a message quotes.
pub const SHOWN_CHARS: usize = 120;

/// `text` in double quotes, its control characters, quotes and backslashes escaped as Rust
/// writes them (`\0`, `\u{1b}`), cut to [`SHOWN_CHARS`] characters with the count of the rest.
pub fn shown(text: &str) -> String {
    let (body, rest) = escaped_head(text);
    format!("\"{body}\"{}", more(rest))
}

/// [`shown`] without the quotes, for a list that is not one text (a header's names).
pub fn clipped(text: &str) -> String {
    let (body, rest) = escaped_head(text);
    format!("{body}{}", more(rest))
}

/// The first [`SHOWN_CHARS`] characters of `text`, escaped, and how many were left out.
fn escaped_head(text: &str) -> (String, usize) {
    let mut out = String::with_capacity(text.len().min(SHOWN_CHARS * 2));
    let mut chars = text.chars();
    for c in chars.by_ref().take(SHOWN_CHARS) {
        match c {
            '"' | '\\' => {
                out.push('\\');
                out.push(c);
            }
            c if c.is_control() => out.extend(c.escape_debug()),
            c => out.push(c),
        }
    }
    (out, chars.count())
}

fn more(rest: usize) -> String {
    if rest > 0 {
        format!(" (and {rest} more characters)")
    } else {
        String::new()
    }
}

/// [`shown`] for bytes that may not be UTF-8 (invalid sequences become U+FFFD).
pub fn shown_bytes(bytes: &[u8]) -> String {
    // Only the start is decoded: a long field costs no more than a short one.
    let head = &bytes[..bytes.len().min(SHOWN_CHARS * 4)];
    let mut s = shown(&String::from_utf8_lossy(head));
    if head.len() < bytes.len() && !s.ends_with("characters)") {
        s.push_str(&format!(" (and {} more bytes)", bytes.len() - head.len()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_and_long_text_is_cut() {
        assert_eq!(shown("gx"), "\"gx\"");
        assert_eq!(shown("a\0b\u{1b}[31m"), "\"a\\0b\\u{1b}[31m\"");
        let long = "x".repeat(SHOWN_CHARS + 5);
        let s = shown(&long);
        assert!(s.ends_with("(and 5 more characters)"), "{s}");
        assert_eq!(s.matches('x').count(), SHOWN_CHARS);
        // A 16 MB header is quoted in a few hundred bytes.
        assert!(shown_bytes(&vec![b'a'; 16 << 20]).len() < 400);
    }
}
