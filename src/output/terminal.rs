//! Lines for the terminal: stdout and stderr that never panic on a closed stream.

/// Writes to stdout; a closed pipe (`| head`) is not an error worth a panic.
/// Characters a terminal acts on or that reorder or hide text (C0/C1 controls, bidi
/// overrides and isolates such as U+202E, zero-width marks): never printed from a file or
/// an argument as they are.
pub fn hides_text(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

pub fn say(text: &str) -> bool {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .is_ok()
}

/// Writes a line to stderr, ignoring a closed stream.
pub fn say_err(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}
