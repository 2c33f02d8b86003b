//! Lines for the terminal: stdout and stderr that never panic on a closed stream.

/// Writes to stdout; a closed pipe (`| head`) is not an error worth a panic.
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
