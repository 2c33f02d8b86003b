//! The INI layer of CiA 306: `[section]` lines, `key=value` lines, `;` comment lines (and
//! `#` ones, as some tools write them), blank lines. Section and key names are
//! case-insensitive (CiA 306 keywords are); a section or a key given twice, a line that is
//! none of these, or a key before the first section makes the file unusable (where
//! another tool would keep the first or the last, a bench must not guess).

use std::collections::BTreeMap;

/// One `key=value` line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// As written.
    pub key: String,
    /// Without the whitespace around it.
    pub value: String,
    pub line: usize,
}

/// One section.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Section {
    /// As written, between the brackets.
    pub name: String,
    pub line: usize,
    /// By lower-case key.
    pub entries: BTreeMap<String, Entry>,
}

impl Section {
    /// The value of `key` (any case).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries
            .get(&key.to_ascii_lowercase())
            .map(|e| e.value.as_str())
    }
}

/// A file's sections by lower-case name.
pub type Sections = BTreeMap<String, Section>;

/// Why the text is no INI file: the line and what is wrong with it.
pub type SyntaxError = (usize, String);

/// Reads the sections of `text`.
pub fn read(text: &str) -> Result<Sections, SyntaxError> {
    let mut out = Sections::new();
    let mut current: Option<String> = None;
    let text = text.strip_prefix('\u{FEFF}').unwrap_or(text);
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with(';') || s.starts_with('#') {
            continue;
        }
        if s.starts_with('[') {
            let name = section_name(s).map_err(|m| (line, m))?;
            let key = name.to_ascii_lowercase();
            if let Some(first) = out.get(&key) {
                return Err((
                    line,
                    format!("[{name}] again (first at line {})", first.line),
                ));
            }
            let entries = BTreeMap::new();
            out.insert(
                key.clone(),
                Section {
                    name,
                    line,
                    entries,
                },
            );
            current = Some(key);
            continue;
        }
        let Some((k, v)) = s.split_once('=') else {
            return Err((
                line,
                format!("`{s}` is neither [section], key=value nor a ; comment"),
            ));
        };
        let Some(sec) = current.as_ref().and_then(|c| out.get_mut(c)) else {
            return Err((line, format!("`{s}` is before the first [section]")));
        };
        let key = k.trim().to_string();
        if key.is_empty() {
            return Err((line, format!("`{s}` has no key before `=`")));
        }
        let lower = key.to_ascii_lowercase();
        if let Some(first) = sec.entries.get(&lower) {
            return Err((
                line,
                format!("[{}] {key} again (first at line {})", sec.name, first.line),
            ));
        }
        let value = v.trim().to_string();
        sec.entries.insert(lower, Entry { key, value, line });
    }
    Ok(out)
}

/// `[name]`, optionally followed by whitespace and a `;` comment.
fn section_name(s: &str) -> Result<String, String> {
    let Some((name, rest)) = s[1..].split_once(']') else {
        return Err(format!("`{s}` has no closing ]"));
    };
    let rest = rest.trim();
    if !(rest.is_empty() || rest.starts_with(';')) {
        return Err(format!("`{s}` has text after ]"));
    }
    let name = name.trim();
    if name.is_empty() || name.contains('[') {
        return Err(format!("`{s}` is no section name"));
    }
    Ok(name.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_keys_comments_and_case() {
        let t = "\u{FEFF}; banner\r\n\r\n[FileInfo]\r\nFileName = a.eds \r\n# note\r\n[1a00sub1]  ; c\nDefaultValue=\nParameterName=Mapped object #1\n";
        let s = read(t).unwrap();
        assert_eq!(s["fileinfo"].get("FILENAME"), Some("a.eds"));
        let sub = &s["1a00sub1"];
        assert_eq!((sub.name.as_str(), sub.line), ("1a00sub1", 6));
        assert_eq!(sub.get("defaultvalue"), Some(""));
        assert_eq!(sub.get("ParameterName"), Some("Mapped object #1"));
        assert_eq!(sub.entries["parametername"].line, 8);
    }

    #[test]
    fn what_is_no_ini_is_refused_with_its_line() {
        let e = |t: &str| read(t).unwrap_err();
        assert_eq!(
            e("[A]\nx=1\n<<<<<<< HEAD\n"),
            (
                3,
                "`<<<<<<< HEAD` is neither [section], key=value nor a ; comment".into()
            )
        );
        assert_eq!(
            e("[A]\nx=1\nX=2\n"),
            (3, "[A] X again (first at line 2)".into())
        );
        assert_eq!(e("[A]\n[a]\n"), (2, "[a] again (first at line 1)".into()));
        assert_eq!(
            e("x=1\n[A]\n"),
            (1, "`x=1` is before the first [section]".into())
        );
        assert_eq!(e("[A\n"), (1, "`[A` has no closing ]".into()));
        assert_eq!(
            e("[1FD0] # repeat\n"),
            (1, "`[1FD0] # repeat` has text after ]".into())
        );
        assert_eq!(e("[]\n"), (1, "`[]` is no section name".into()));
        assert_eq!(e("[A]\n=1\n"), (2, "`=1` has no key before `=`".into()));
    }
}
