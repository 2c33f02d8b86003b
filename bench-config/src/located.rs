//! Where a configuration error is: a path into the TOML document (`runs[#3].disturbance.
//! amplitude_mm`, the third `[[runs]]`: entries count from 1), found again in the text to
//! give `file:line:col`. Validation works on typed values and names fields by path; only the
//! edge that read the file turns paths into places.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

/// One step of a path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    Key(String),
    Index(usize),
}

/// A path into a TOML document.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FieldPath(pub Vec<Seg>);

impl FieldPath {
    /// The document root.
    pub fn root() -> Self {
        Self::default()
    }

    /// This path with one more key (keys may contain dots: `plant."fluid.p_s_pa"`).
    pub fn key(&self, k: &str) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Key(k.to_string()));
        p
    }

    /// This path with one more array index.
    pub fn index(&self, i: usize) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Index(i));
        p
    }

    /// This path followed by a dotted path of plain keys (`"force_loop.kp"`).
    pub fn join(&self, dotted: &str) -> Self {
        let mut p = self.clone();
        p.0.extend(
            dotted
                .split('.')
                .filter(|s| !s.is_empty())
                .map(|s| Seg::Key(s.into())),
        );
        p
    }
}

impl From<&str> for FieldPath {
    fn from(dotted: &str) -> Self {
        FieldPath::root().join(dotted)
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Seg::Key(k) if k.contains('.') => {
                    write!(f, "{}\"{k}\"", if i > 0 { "." } else { "" })?
                }
                Seg::Key(k) => write!(f, "{}{k}", if i > 0 { "." } else { "" })?,
                // Entries count from 1, as runs, conditions and faults do everywhere else; the
                // `#` says it is a number, not a 0-based index.
                Seg::Index(n) => write!(f, "[#{}]", n + 1)?,
            }
        }
        Ok(())
    }
}

/// What is wrong with one field, before it is placed in a file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FieldError {
    pub path: FieldPath,
    pub message: String,
}

impl FieldError {
    /// An error at `path`.
    pub fn new(path: impl Into<FieldPath>, message: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// An error placed in its file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {reason}", file.display())]
    NotAFile { file: PathBuf, reason: String },
    #[error("{}:{line}:{col}: {message}", file.display())]
    At {
        file: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
}

/// Every error found in one file (validation reports them all, not just the first).
#[derive(Debug, thiserror::Error)]
pub struct ConfigErrors(pub Vec<ConfigError>);

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl From<ConfigError> for ConfigErrors {
    fn from(e: ConfigError) -> Self {
        ConfigErrors(vec![e])
    }
}

/// Line and column (1-based) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.chars().count(), |i| before[i + 1..].chars().count())
        + 1;
    (line, col)
}

/// The span of the value at `path`, or of the deepest part of it that the text has (a
/// missing key points at its table; an empty document at 1:1).
pub fn locate(text: &str, path: &FieldPath) -> Range<usize> {
    let Ok(doc) = DeTable::parse(text) else {
        return 0..0;
    };
    let root_span = doc.span();
    let root = DeValue::Table(doc.into_inner());
    let mut cur: &DeValue = &root;
    let mut span = if path.0.is_empty() { root_span } else { 0..0 };
    for seg in &path.0 {
        let next = match seg {
            Seg::Key(k) => cur.get(k.as_str()),
            Seg::Index(i) => cur.get(*i),
        };
        match next {
            Some(v) => {
                span = v.span();
                cur = v.get_ref();
            }
            None => break,
        }
    }
    span
}

/// Places field errors of `text` (read from `file`) at their line and column.
pub fn place(file: &Path, text: &str, errors: Vec<FieldError>) -> ConfigErrors {
    ConfigErrors(
        errors
            .into_iter()
            .map(|e| {
                let (line, col) = line_col(text, locate(text, &e.path).start);
                ConfigError::At {
                    file: file.to_path_buf(),
                    line,
                    col,
                    message: if e.path.0.is_empty() {
                        e.message
                    } else {
                        format!("{}: {}", e.path, e.message)
                    },
                }
            })
            .collect(),
    )
}

/// A serde/TOML error of `text` placed at its line and column, named by the key it is the
/// value of and said in plain words (`transient_s: invalid type: string "x", expected a
/// number`).
pub fn place_toml(file: &Path, text: &str, e: &toml::de::Error) -> ConfigErrors {
    let at = e.span().map_or(0, |s| {
        mismatched_value_at(text, s.clone(), e.message())
            .unwrap_or_else(|| unknown_key_at(text, s, e.message()))
    });
    let (line, col) = line_col(text, at);
    let message = plain_types(&with_suggestion(e.message().trim()));
    // named by its whole path, as range errors are (`runs[#2].mode`, `matrix[#1].
    // amplitude_mm[#2]`), else by the key the line says
    let named = path_at(text, at)
        .map(|p| p.to_string())
        .or_else(|| key_before(text, at));
    let message = match named {
        Some(k) if message.starts_with("invalid ") => format!("{k}: {message}"),
        _ => message,
    };
    ConfigError::At {
        file: file.to_path_buf(),
        line,
        col,
        message,
    }
    .into()
}

/// The path of the value that starts at `offset` in `text`, if one does.
fn path_at(text: &str, offset: usize) -> Option<FieldPath> {
    let doc = DeTable::parse(text).ok()?;
    let root = DeValue::Table(doc.into_inner());
    value_path_at(&root, offset, FieldPath::root()).filter(|p| !p.0.is_empty())
}

/// Depth first, as `take_out`: a `[table]`'s own span is its header only.
fn value_path_at(v: &DeValue, offset: usize, path: FieldPath) -> Option<FieldPath> {
    let children: Vec<(FieldPath, &Spanned<DeValue>)> = match v {
        DeValue::Table(t) => t.iter().map(|(k, x)| (path.key(k.get_ref()), x)).collect(),
        DeValue::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, x)| (path.index(i), x))
            .collect(),
        _ => return None,
    };
    for (p, x) in children {
        if x.span().start == offset && !matches!(x.get_ref(), DeValue::Table(_)) {
            return Some(p);
        }
        if let Some(found) = value_path_at(x.get_ref(), offset, p) {
            return Some(found);
        }
    }
    None
}

/// An inline table's opening brace (a constant: brace literals confuse the function-length
/// tool that keeps functions short).
const OPEN_BRACE: char = 0x7b as char;

/// A double quote (a quoted key), for the same reason.
const QUOTE: char = 0x22 as char;

/// Where an unknown field's key is inside `span` (toml points at the whole inline table:
/// `{ type = "sine", …, frequncy_hz = 2.0 }` is one span), else the span's start.
fn unknown_key_at(text: &str, span: Range<usize>, message: &str) -> usize {
    let key = message
        .strip_prefix("unknown field `")
        .and_then(|r| r.split('`').next());
    let (Some(key), Some(inner)) = (key, text.get(span.clone())) else {
        return span.start;
    };
    let mut from = 0;
    while let Some(i) = inner[from..].find(key) {
        let k = from + i;
        let before = inner[..k].chars().next_back();
        let after = inner[k + key.len()..].trim_start();
        let starts = before.is_none_or(|c| c == OPEN_BRACE || c == ',' || c.is_whitespace());
        if starts && after.starts_with('=') {
            return span.start + k;
        }
        from = k + key.len();
    }
    span.start
}

/// Where the value a type error is about is, when serde points at the whole inline table
/// around it (an internally tagged `disturbance = { type = "sine", amplitude_mm = "x" }` is
/// buffered and loses its fields' places): the one field of that table whose value is what
/// the message says was found (`string "x"`, `integer `5``, `boolean `true``).
fn mismatched_value_at(text: &str, span: Range<usize>, message: &str) -> Option<usize> {
    let found = ["invalid type: ", "invalid value: "]
        .iter()
        .find_map(|p| message.strip_prefix(p))?
        .split(", expected")
        .next()?;
    let inner = text.get(span.clone())?;
    if !inner.starts_with(OPEN_BRACE) {
        return None;
    }
    let table = DeValue::parse(inner).ok()?;
    let DeValue::Table(t) = table.get_ref() else {
        return None;
    };
    let matching: Vec<usize> = t
        .iter()
        .filter(|(_, v)| serde_unexpected(v.get_ref()).is_some_and(|d| d == found))
        .map(|(_, v)| span.start + v.span().start)
        .collect();
    match matching.as_slice() {
        [one] => Some(*one),
        _ => None,
    }
}

/// A TOML value as serde's `Unexpected` says it (`string "x"`, `integer `5``).
fn serde_unexpected(v: &DeValue) -> Option<String> {
    let tick = |kind: &str, raw: &str| format!("{kind} `{raw}`");
    Some(match v {
        DeValue::String(s) => format!("string {:?}", s.as_ref()),
        DeValue::Integer(i) => tick("integer", &i.as_str().replace('_', "")),
        DeValue::Float(x) => {
            let v: f64 = x.as_str().replace('_', "").parse().ok()?;
            let shown = v.to_string();
            let point = !v.is_finite() || shown.contains('.');
            tick(
                "floating point",
                &format!("{shown}{}", if point { "" } else { ".0" }),
            )
        }
        DeValue::Boolean(b) => tick("boolean", &b.to_string()),
        DeValue::Array(_) => "sequence".into(),
        DeValue::Table(_) => "map".into(),
        DeValue::Datetime(_) => return None,
    })
}

/// serde's Rust type names in a person's words.
fn plain_types(message: &str) -> String {
    [
        ("expected f64", "expected a number"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected u8", "expected a whole number from 0 to 255"),
        ("expected u16", "expected a whole number from 0 to 65535"),
        ("expected i64", "expected a whole number"),
        ("expected usize", "expected a whole number ≥ 0"),
    ]
    .iter()
    .fold(message.to_string(), |m, (from, to)| m.replace(from, to))
}

/// The key whose value starts at `offset` (`transient_s` in `transient_s = "x"`, `b` in
/// `{ a = 1, b = "x" }`), when the line says it.
fn key_before(text: &str, offset: usize) -> Option<String> {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let line = text[..end].rsplit('\n').next()?;
    let (left, value) = line.rsplit_once('=')?;
    if !value.trim().is_empty() {
        return None;
    }
    let key = left
        .rsplit([OPEN_BRACE, ',', ' '])
        .find(|k| !k.trim().is_empty())?
        .trim();
    let name_char = |c: char| c.is_ascii_alphanumeric() || ['_', '-', '.', QUOTE].contains(&c);
    let ok = !key.is_empty() && key.chars().all(name_char);
    ok.then(|| key.to_string())
}

/// `errors` in the order of the file (line, then column; errors without a place first).
pub fn sort_by_place(errors: &mut [ConfigError]) {
    errors.sort_by_key(|e| match e {
        ConfigError::At { line, col, .. } => (*line, *col),
        _ => (0, 0),
    });
}

/// serde's "unknown field `x`, expected one of `a`, `b`" (or "unknown variant …") with
/// "; did you mean `b`?" when one expected name is within two edits of the given one (and
/// closer than any other).
fn with_suggestion(message: &str) -> String {
    let given = ["unknown field `", "unknown variant `"]
        .iter()
        .find_map(|p| message.strip_prefix(p))
        .and_then(|rest| rest.split('`').next());
    let Some(given) = given else {
        return message.to_string();
    };
    let Some((_, expected)) = message.split_once("expected ") else {
        return message.to_string();
    };
    let best = expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|name| (edit_distance(given, name), name))
        .filter(|(d, _)| *d <= 2)
        .min_by_key(|(d, _)| *d);
    match best {
        Some((_, name)) => format!("{message}; did you mean `{name}`?"),
        None => message.to_string(),
    }
}

/// Levenshtein distance (insertions, deletions, substitutions) between two short names.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

/// Largest configuration or trajectory file read.
pub use crate::fsio::MAX_CONFIG_BYTES as MAX_FILE_BYTES;

/// Reads a regular file of at most `MAX_FILE_BYTES` as UTF-8 (through the file module).
pub fn read_text(file: &Path) -> Result<String, ConfigError> {
    use crate::fsio::{FileError, Kind};
    crate::fsio::read_text(file, Kind::Config).map_err(|e| match e {
        FileError::Io { source, .. } => ConfigError::Read {
            file: file.into(),
            source,
        },
        e @ FileError::TooBig { .. } => ConfigError::NotAFile {
            file: file.into(),
            reason: format!(
                "more than the {} MiB a configuration or trajectory may have ({e})",
                MAX_FILE_BYTES >> 20
            ),
        },
        e => ConfigError::NotAFile {
            file: file.into(),
            reason: e.reason(),
        },
    })
}

/// A number as a message shows it: plain when it reads well, in exponent form when it is
/// very large or very small (1e300 is not printed with 300 digits).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

thread_local! {
    /// The ranges checked while `record_checks` runs on this thread.
    static CHECKED: std::cell::RefCell<Option<Vec<(FieldPath, String)>>> =
        const { std::cell::RefCell::new(None) };
}

/// Runs `f` and returns, beside its result, every range a `Checker` checked meanwhile (the
/// configuration reference takes its ranges from the validation itself).
pub fn record_checks<T>(f: impl FnOnce() -> T) -> (T, Vec<(FieldPath, String)>) {
    CHECKED.with(|c| *c.borrow_mut() = Some(Vec::new()));
    let out = f();
    let checked = CHECKED.with(|c| c.borrow_mut().take()).unwrap_or_default();
    (out, checked)
}

thread_local! {
    /// The kind of a tagged value being checked (`disturbance{type = "step"}`): the length of
    /// its path and its tag, so that a range is recorded for that kind's row.
    static VARIANT: std::cell::RefCell<Option<(usize, String)>> =
        const { std::cell::RefCell::new(None) };
}

/// Runs `f`, the checks of a value at `at` of kind `tag`: the ranges it records belong to
/// that kind's fields (a step's `hold_s` is > 0, a ramp's may be 0; one row each).
pub fn in_variant<T>(at: &FieldPath, tag: &str, f: impl FnOnce() -> T) -> T {
    let prev = VARIANT.with(|v| v.replace(Some((at.0.len(), tag.to_string()))));
    let out = f();
    VARIANT.with(|v| *v.borrow_mut() = prev);
    out
}

fn note(path: &FieldPath, range: impl FnOnce() -> String) {
    CHECKED.with(|c| {
        if let Some(v) = c.borrow_mut().as_mut() {
            let mut p = path.clone();
            VARIANT.with(|t| {
                if let Some((n, tag)) = t.borrow().as_ref()
                    && *n > 0
                    && p.0.len() > *n
                    && let Some(Seg::Key(k)) = p.0.get_mut(*n - 1)
                {
                    *k = format!("{k}{{type = \"{tag}\"}}");
                }
            });
            v.push((p, range()));
        }
    });
}

/// Collects field errors while validating; each check returns the value it checked.
#[derive(Debug, Default)]
pub struct Checker {
    pub errors: Vec<FieldError>,
    pub warnings: Vec<String>,
}

impl Checker {
    /// A finite number in `[lo, hi]`.
    pub fn range(&mut self, path: impl Into<FieldPath>, v: f64, lo: f64, hi: f64) -> f64 {
        let path = path.into();
        note(&path, || format!("{} … {}", num(lo), num(hi)));
        if !(v.is_finite() && v >= lo && v <= hi) {
            self.errors.push(FieldError::new(
                path,
                format!(
                    "{} is outside [{}, {}] (a finite number is needed)",
                    num(v),
                    num(lo),
                    num(hi)
                ),
            ));
        }
        v
    }

    /// A finite number in `(0, hi]`.
    pub fn positive(&mut self, path: impl Into<FieldPath>, v: f64, hi: f64) -> f64 {
        let path = path.into();
        note(&path, || format!("> 0, ≤ {}", num(hi)));
        if !(v.is_finite() && v > 0.0 && v <= hi) {
            self.errors.push(FieldError::new(
                path,
                format!("{} must be positive and at most {}", num(v), num(hi)),
            ));
        }
        v
    }

    /// An integer in `[lo, hi]`.
    pub fn int<T: Copy + PartialOrd + fmt::Display>(
        &mut self,
        path: impl Into<FieldPath>,
        v: T,
        lo: T,
        hi: T,
    ) -> T {
        let path = path.into();
        note(&path, || format!("{lo} … {hi}"));
        if v < lo || v > hi {
            self.errors
                .push(FieldError::new(path, format!("{v} is outside {lo}..={hi}")));
        }
        v
    }

    /// A cross-field rule: when `ok` is false, the error `message` at `path`.
    pub fn rule(&mut self, path: impl Into<FieldPath>, ok: bool, message: impl FnOnce() -> String) {
        if !ok {
            self.errors.push(FieldError::new(path, message()));
        }
    }

    /// Adds every error of a nested validation.
    pub fn extend(&mut self, errors: Vec<FieldError>) {
        self.errors.extend(errors);
    }

    /// Whether no error was found yet.
    pub fn ok(&self) -> bool {
        self.errors.is_empty()
    }

    /// `v` when nothing was wrong, else every error.
    pub fn finish<T>(self, v: T) -> Result<T, Vec<FieldError>> {
        if self.errors.is_empty() {
            Ok(v)
        } else {
            Err(self.errors)
        }
    }
}

#[cfg(test)]
mod suggestion_tests {
    use super::*;

    #[test]
    fn a_misspelt_name_gets_the_nearest_expected_one() {
        assert_eq!(edit_distance("naem", "name"), 2);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(
            with_suggestion("unknown field `naem`, expected one of `name`, `seed`"),
            "unknown field `naem`, expected one of `name`, `seed`; did you mean `name`?"
        );
        assert_eq!(
            with_suggestion("unknown variant `sinus`, expected one of `sine`, `step`"),
            "unknown variant `sinus`, expected one of `sine`, `step`; did you mean `sine`?"
        );
        // nothing near: the message as it was
        let far = "unknown field `colour`, expected one of `name`, `seed`";
        assert_eq!(with_suggestion(far), far);
        assert_eq!(
            with_suggestion("missing field `name`"),
            "missing field `name`"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_found_in_the_text() {
        let text = "a = 1\n[force_loop]\nkp = 0.25\n[[runs]]\nx = { y = 2 }\n[[runs]]\nx = { y = 3, z = 4 }\n";
        let at = |p: &FieldPath| line_col(text, locate(text, p).start);
        assert_eq!(at(&"force_loop.kp".into()), (3, 6));
        assert_eq!(
            at(&FieldPath::root().key("runs").index(1).join("x.z")),
            (7, 18)
        );
        // a missing key points at its table, a missing table at the document
        assert_eq!(at(&"force_loop.ki".into()).0, 2);
        assert_eq!(at(&"nothing.here".into()), (1, 1));
        assert_eq!(
            FieldPath::root()
                .key("runs")
                .index(2)
                .key("plant")
                .key("fluid.p_s_pa")
                .to_string(),
            "runs[#3].plant.\"fluid.p_s_pa\""
        );
    }

    #[test]
    fn the_checker_refuses_nan_inf_and_out_of_range() {
        let mut c = Checker::default();
        c.range("a", f64::NAN, 0.0, 1.0);
        c.range("b", f64::INFINITY, 0.0, f64::MAX);
        c.positive("c", 0.0, 1.0);
        c.int("d", 0u8, 1, 127);
        c.range("ok", 0.5, 0.0, 1.0);
        let e = c.finish(()).unwrap_err();
        assert_eq!(e.len(), 4);
        assert_eq!(
            e[0].to_string(),
            "a: NaN is outside [0, 1] (a finite number is needed)"
        );
    }

    #[test]
    fn special_files_are_refused_before_reading() {
        let e = read_text(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: a device, not a regular file; a configuration or trajectory file must be one"
        );
        let e = read_text(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/x.toml: cannot read: "),
            "{e}"
        );
    }
}

/// `text` deserialized as `T`, or every error of it, not only serde's first (see
/// `from_toml_lenient`).
pub fn from_toml_all<T: serde::de::DeserializeOwned>(
    file: &Path,
    text: &str,
) -> Result<T, ConfigErrors> {
    let read = from_toml_lenient(file, text);
    match read.value {
        Some(v) if read.errors.is_empty() => Ok(v),
        _ => Err(ConfigErrors(read.errors)),
    }
}

/// What `from_toml_lenient` read: the value once the bad parts were out, every error, and
/// the array elements it took out (array path, place at the time), in order, so that the
/// caller's later errors can be named at the elements' places in the file (`remap`).
pub struct Lenient<T> {
    pub value: Option<T>,
    pub errors: Vec<ConfigError>,
    pub taken_out: Vec<(FieldPath, usize)>,
    /// Every value taken out, in the order taken (each path as the document was then).
    pub removed: Vec<FieldPath>,
}

/// `path` (of the value read after elements were taken out) as the file numbers it: an
/// index at or after a taken-out element moves up by one, undone in reverse order.
pub fn remap(path: &FieldPath, taken_out: &[(FieldPath, usize)]) -> FieldPath {
    let mut p = path.clone();
    for (array, i) in taken_out.iter().rev() {
        let n = array.0.len();
        if p.0.len() > n
            && p.0[..n] == array.0[..]
            && let Seg::Index(j) = &mut p.0[n]
            && *j >= *i
        {
            *j += 1;
        }
    }
    p
}

/// `text` deserialized as `T` with every error of it, not only serde's first: after each
/// error the smallest value it points at (a key of a table, an element of an array) is taken
/// out and the rest deserialized again, so that a misspelt field in one run no longer hides
/// a wrong type in the next (at most `MAX_ERRORS`). A "missing field" that only the taking
/// out caused is not said; the value that lost it is taken out whole.
pub fn from_toml_lenient<T: serde::de::DeserializeOwned>(file: &Path, text: &str) -> Lenient<T> {
    from_toml_lenient_with(file, text, None)
}

/// `from_toml_lenient` where a key taken out for its type gets `fallback`'s value at the
/// same place (the shipped file's): a required field no longer takes its whole table with
/// it, so the rest of the file is still read and checked.
pub fn from_toml_lenient_with<T: serde::de::DeserializeOwned>(
    file: &Path,
    text: &str,
    fallback: Option<&str>,
) -> Lenient<T> {
    let fallback = fallback.and_then(|f| DeTable::parse(f).ok());
    let first = match toml::from_str::<T>(text) {
        Ok(v) => {
            return Lenient {
                value: Some(v),
                errors: Vec::new(),
                taken_out: Vec::new(),
                removed: Vec::new(),
            };
        }
        Err(e) => e,
    };
    let Ok(root) = toml::de::DeTable::parse(text) else {
        return Lenient {
            value: None,
            errors: place_toml(file, text, &first).0,
            taken_out: Vec::new(),
            removed: Vec::new(),
        };
    };
    let mut doc = Spanned::new(root.span(), DeValue::Table(root.into_inner()));
    let mut removed: Vec<FieldPath> = Vec::new();
    let mut found: Vec<toml::de::Error> = Vec::new();
    let mut value = None;
    for _ in 0..MAX_ERRORS {
        let e = match T::deserialize(toml::de::ValueDeserializer::from(doc.clone())) {
            Ok(v) => {
                value = Some(v);
                break;
            }
            Err(e) => e,
        };
        let ours = missing_field(e.message()).is_some_and(|k| {
            removed
                .iter()
                .any(|r| r.0.last() == Some(&Seg::Key(k.to_string())))
        });
        if !ours {
            found.push(e.clone());
        }
        let taken = match (ours, e.span()) {
            // the value that lost a required field: its parent goes whole
            (true, _) => removed.last().and_then(|last| {
                let parent = FieldPath(last.0[..last.0.len().saturating_sub(1)].to_vec());
                remove_at(&mut doc, &parent.0).then_some(parent)
            }),
            (false, Some(span)) => take_out(&mut doc, &span, FieldPath::root()),
            (false, None) => None,
        };
        if let (Some(p), Some(f)) = (&taken, &fallback) {
            put_back(&mut doc, f, &p.0);
        }
        match taken {
            Some(p) if !p.0.is_empty() => removed.push(p),
            _ => break,
        }
    }
    if found.is_empty() {
        found.push(first);
    }
    lenient_result(file, text, value, found, removed)
}

/// What `from_toml_lenient_with` found, placed in the file, in its order, each said once.
fn lenient_result<T>(
    file: &Path,
    text: &str,
    value: Option<T>,
    mut found: Vec<toml::de::Error>,
    removed: Vec<FieldPath>,
) -> Lenient<T> {
    found.sort_by_key(|e| e.span().map_or(0, |s| s.start));
    found.dedup_by(|a, b| a.span() == b.span() && a.message() == b.message());
    let errors = found
        .iter()
        .flat_map(|e| place_toml(file, text, e).0)
        .collect();
    let taken_out = removed
        .iter()
        .filter_map(|p| match p.0.last() {
            Some(Seg::Index(i)) => Some((FieldPath(p.0[..p.0.len() - 1].to_vec()), *i)),
            _ => None,
        })
        .collect();
    Lenient {
        value,
        errors,
        taken_out,
        removed,
    }
}

/// `text` read as `T` with every type error and, when the rest could be read, `check`ed:
/// range and cross-check errors are said with the type errors, not once those are fixed.
/// A key taken out for its type has its default (or `fallback`'s value) standing in; an
/// error there is not said.
pub fn from_toml_checked<T: serde::de::DeserializeOwned, U>(
    file: &Path,
    text: &str,
    fallback: Option<&str>,
    check: impl FnOnce(T) -> Result<U, Vec<FieldError>>,
) -> Result<U, ConfigErrors> {
    let read = from_toml_lenient_with::<T>(file, text, fallback);
    let mut errors = read.errors;
    let Some(value) = read.value else {
        return Err(ConfigErrors(errors));
    };
    match check(value) {
        Ok(u) if errors.is_empty() => Ok(u),
        Ok(_) => Err(ConfigErrors(errors)),
        Err(found) => {
            let defaulted = |e: &FieldError| {
                read.removed
                    .iter()
                    .any(|r| matches!(r.0.last(), Some(Seg::Key(_))) && e.path.0.starts_with(&r.0))
            };
            let found = found
                .into_iter()
                .filter(|e| !defaulted(e))
                .map(|mut e| {
                    e.path = remap(&e.path, &read.taken_out);
                    e
                })
                .collect();
            errors.extend(place(file, text, found).0);
            sort_by_place(&mut errors);
            Err(ConfigErrors(errors))
        }
    }
}

/// Most errors `from_toml_all` collects from one file.
pub const MAX_ERRORS: usize = 64;

use toml::Spanned;

/// The field serde says is missing (`missing field `k``), if that is the error.
fn missing_field(message: &str) -> Option<&str> {
    message.strip_prefix("missing field `")?.split('`').next()
}

/// Removes the value at `path` (keys and places) from `v`; whether there was one.
fn remove_at(v: &mut Spanned<DeValue>, path: &[Seg]) -> bool {
    use std::ops::DerefMut;
    let Some((last, rest)) = path.split_last() else {
        return false;
    };
    let mut at = v;
    for seg in rest {
        at = match (at.get_mut(), seg) {
            (DeValue::Table(t), Seg::Key(k)) => match t.get_mut(k.as_str()) {
                Some(x) => x,
                None => return false,
            },
            (DeValue::Array(a), Seg::Index(i)) if *i < a.len() => &mut a.deref_mut()[*i],
            _ => return false,
        };
    }
    match (at.get_mut(), last) {
        (DeValue::Table(t), Seg::Key(k)) => t.remove(k.as_str()).is_some(),
        (DeValue::Array(a), Seg::Index(i)) if *i < a.len() => {
            drop_element(a, *i);
            true
        }
        _ => false,
    }
}

/// `fallback`'s value at `path` (a key's) put at `path` in `doc`, when both have the table.
fn put_back<'i>(doc: &mut Spanned<DeValue<'i>>, fallback: &Spanned<DeTable<'i>>, path: &[Seg]) {
    let Some((Seg::Key(key), parent)) = path.split_last() else {
        return;
    };
    let Some(value) = value_at(fallback.get_ref(), path) else {
        return;
    };
    let value = Spanned::new(0..0, value);
    let mut at = doc;
    for seg in parent {
        let Seg::Key(k) = seg else { return };
        at = match at.get_mut() {
            DeValue::Table(t) => match t.get_mut(k.as_str()) {
                Some(x) => x,
                None => return,
            },
            _ => return,
        };
    }
    if let DeValue::Table(t) = at.get_mut() {
        t.insert(Spanned::new(0..0, key.clone().into()), value);
    }
}

/// A copy of the value at `path` (keys only) in `t`.
fn value_at<'i>(t: &DeTable<'i>, path: &[Seg]) -> Option<DeValue<'i>> {
    let (Seg::Key(k), rest) = path.split_first()? else {
        return None;
    };
    let v = t.get(k.as_str())?;
    match (rest.is_empty(), v.get_ref()) {
        (true, x) => Some(x.clone()),
        (false, DeValue::Table(inner)) => value_at(inner, rest),
        _ => None,
    }
}

/// `a` without its element `i`.
fn drop_element(a: &mut toml::de::DeArray, i: usize) {
    let mut rest = toml::de::DeArray::new();
    for (k, x) in a.iter().enumerate() {
        if k != i {
            rest.push(x.clone());
        }
    }
    *a = rest;
}

/// Takes the smallest value containing `span` out of `v` (found at `path`): returns the
/// path of what it took, none when nothing in `v` holds `span`. Searched depth first: a
/// `[table]`'s own span is its header only, so every child is looked into.
fn take_out(
    v: &mut Spanned<DeValue>,
    span: &std::ops::Range<usize>,
    path: FieldPath,
) -> Option<FieldPath> {
    let inside = |s: std::ops::Range<usize>| s.start <= span.start && span.end <= s.end;
    let container = |x: &DeValue| matches!(x, DeValue::Table(_) | DeValue::Array(_));
    match v.get_mut() {
        DeValue::Table(t) => {
            let keys: Vec<_> = t.iter().map(|(k, _)| k.clone()).collect();
            for key in keys {
                let name = key.get_ref().to_string();
                let Some(val) = t.get_mut(&key) else { continue };
                let here = inside(val.span());
                let whole = inside(key.span())
                    || val.span() == *span
                    || (here && !container(val.get_ref()));
                if !whole {
                    if let Some(found) = take_out(val, span, path.key(&name)) {
                        return Some(found);
                    }
                    if !here {
                        continue;
                    }
                }
                t.remove(&key);
                return Some(path.key(&name));
            }
            None
        }
        DeValue::Array(a) => {
            use std::ops::DerefMut;
            for i in 0..a.len() {
                let x = &mut a.deref_mut()[i];
                let here = inside(x.span());
                let whole = x.span() == *span || (here && !container(x.get_ref()));
                if !whole {
                    if let Some(found) = take_out(x, span, path.index(i)) {
                        return Some(found);
                    }
                    if !here {
                        continue;
                    }
                }
                drop_element(a, i);
                return Some(path.index(i));
            }
            None
        }
        _ => None,
    }
}

#[cfg(test)]
mod every_error {
    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Part {
        a: f64,
        b: Vec<f64>,
        c: Option<u32>,
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        top: Part,
        parts: Vec<Part>,
    }

    /// Every type error of a file, not serde's first: in a table, in an array, in each
    /// element of an array of tables, a misspelt key; a field only the taking out left
    /// missing is not said.
    #[test]
    fn every_error_of_a_file_is_found_each_at_its_place() {
        let text = "[top]\na = \"x\"\nb = [1.0, \"y\"]\nd = 3\n[[parts]]\na = 1.0\nb = []\nc = -1\n[[parts]]\na = true\nb = [2.0]\n";
        let e = super::from_toml_all::<Doc>(std::path::Path::new("x.toml"), text).unwrap_err();
        let got = e.to_string();
        let want = [
            "x.toml:2:5: top.a: invalid type: string \"x\", expected a number",
            "x.toml:3:11: top.b[#2]: invalid type: string \"y\", expected a number",
            "x.toml:4:1: unknown field `d`, expected one of `a`, `b`, `c`; did you mean `a`?",
            "x.toml:8:5: parts[#1].c: invalid value: integer `-1`, expected a whole number ≥ 0",
            "x.toml:10:5: parts[#2].a: invalid type: boolean `true`, expected a number",
        ];
        assert_eq!(got.lines().collect::<Vec<_>>(), want, "{got}");
        assert!(
            super::from_toml_all::<Doc>(
                std::path::Path::new("x.toml"),
                "parts = []\n[top]\na = 1.0\nb = []\n"
            )
            .is_ok()
        );
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
    #[allow(dead_code)]
    enum Tagged {
        Sine {
            amplitude_mm: f64,
            cycles: u32,
            on: bool,
        },
    }

    #[derive(serde::Deserialize, Debug)]
    #[allow(dead_code)]
    struct Holder {
        d: Tagged,
    }

    /// serde points at the whole inline table of an internally tagged value; the error is
    /// said at the field whose value is wrong, by its name, whatever the wrong kind.
    #[test]
    fn a_type_error_inside_a_tagged_table_names_its_field() {
        let cases = [
            (
                r#"d = { type = "sine", amplitude_mm = "x", cycles = 2, on = true }"#,
                "1:37: d.amplitude_mm: invalid type: string \"x\", expected a number",
            ),
            (
                r#"d = { type = "sine", amplitude_mm = 1.0, cycles = 2.0, on = true }"#,
                "1:51: d.cycles: invalid type: floating point `2.0`, expected a whole number ≥ 0",
            ),
            (
                r#"d = { type = "sine", amplitude_mm = 1.0, cycles = -3, on = true }"#,
                "1:51: d.cycles: invalid value: integer `-3`, expected a whole number ≥ 0",
            ),
            (
                r#"d = { type = "sine", amplitude_mm = 1.0, cycles = 3, on = 1 }"#,
                "1:59: d.on: invalid type: integer `1`, expected a boolean",
            ),
            (
                r#"d = { type = "sine", amplitude_mm = [1], cycles = 3, on = true }"#,
                "1:37: d.amplitude_mm: invalid type: sequence, expected a number",
            ),
        ];
        for (text, want) in cases {
            let e =
                super::from_toml_all::<Holder>(std::path::Path::new("x.toml"), text).unwrap_err();
            assert_eq!(e.to_string(), format!("x.toml:{want}"), "{text}");
        }
    }
}
