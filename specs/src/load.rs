//! Reading a spec file: RON parsing, `--set PATH=VALUE` overrides, and
//! errors that point at the file, line and column with what to write instead.

use crate::spec::Spec;
use qpstack_core::error::closest_names;
use std::fmt;
use std::path::{Path, PathBuf};

/// A mistake in a spec, located in its file.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    /// The spec file.
    pub file: PathBuf,
    /// 1-based line (0 when the mistake has no place in the file).
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// What is wrong.
    pub message: String,
    /// What to write instead, when known.
    pub help: Option<String>,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(
                f,
                "{}:{}:{}: {}",
                self.file.display(),
                self.line,
                self.column,
                self.message
            )?;
        } else {
            write!(f, "{}: {}", self.file.display(), self.message)?;
        }
        if let Some(h) = &self.help {
            write!(f, "\n  help: {h}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecError {}

/// A parsed spec with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedSpec {
    /// The spec.
    pub spec: Spec,
    /// The file.
    pub path: PathBuf,
    /// Its text (to locate later mistakes).
    pub source: String,
    /// The `--set PATH=VALUE` overrides applied to it, in order.
    pub overrides: Vec<String>,
}

impl LoadedSpec {
    /// Each of `names` (of `what`s) once; the second of a pair is located.
    pub(crate) fn each_once<'a>(
        &self,
        what: &str,
        names: impl Iterator<Item = &'a String>,
    ) -> Result<(), SpecError> {
        let names: Vec<&String> = names.collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(self.error_at(
                    &format!("\"{n}\""),
                    1,
                    format!("two {what}s are called `{n}`"),
                    Some(format!("give each {what} its own name")),
                ));
            }
        }
        Ok(())
    }

    /// The folder relative paths in the spec resolve against.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }

    /// A path from the spec, resolved against its folder.
    pub fn resolve(&self, relative: &str) -> PathBuf {
        self.dir().join(relative)
    }

    /// Runs `check` on the spec. Mistakes are located by what the file
    /// says, so one that the file without some `--set` overrides does not
    /// make is blamed on the first override that brings it about, unlocated,
    /// instead of pointing at a line that does not hold the value.
    pub fn blame_overrides<T>(
        &self,
        check: impl Fn(&LoadedSpec) -> Result<T, SpecError>,
    ) -> Result<T, SpecError> {
        let error = match check(self) {
            Ok(value) => return Ok(value),
            Err(e) => e,
        };
        let fails_alike = |k: usize| {
            parse(&self.path, self.source.clone(), &self.overrides[..k])
                .is_ok_and(|l| check(&l).is_err_and(|e| e.message == error.message))
        };
        // With all `n` overrides it fails alike; find the fewest that do.
        let n = self.overrides.len();
        match (0..n).find(|&k| fails_alike(k)).unwrap_or(n) {
            0 => Err(error),
            k => Err(SpecError {
                line: 0,
                column: 0,
                message: format!("--set {}: {}", self.overrides[k - 1], error.message),
                ..error
            }),
        }
    }

    /// An error about `needle` (a name or a `field:` as written in the
    /// file), located at its first occurrence.
    pub fn error(&self, needle: &str, message: String, help: Option<String>) -> SpecError {
        self.error_at(needle, 0, message, help)
    }

    /// The text that locates what is named `name` (a stage or a task):
    /// `name: "NAME"` where the source has it, else `"NAME"` (never a frame
    /// alias or a link of the same name before it).
    pub fn name_needle(&self, name: &str) -> String {
        let field = format!("name: \"{name}\"");
        if self.source.contains(&field) {
            field
        } else {
            format!("\"{name}\"")
        }
    }

    /// [`error`](Self::error) located at the `nth` occurrence of `needle`
    /// (0 is the first; the first if there are fewer), e.g. a name given twice.
    pub fn error_at(
        &self,
        needle: &str,
        nth: usize,
        message: String,
        help: Option<String>,
    ) -> SpecError {
        let (line, column) = locate(&self.source, needle, nth);
        SpecError {
            file: self.path.clone(),
            line,
            column,
            message,
            help,
        }
    }

    /// An error about the misspelt name `name`, suggesting the closest of `valid`.
    pub fn unknown<'a>(
        &self,
        what: &str,
        name: &str,
        valid: impl IntoIterator<Item = &'a str> + Clone,
    ) -> SpecError {
        let closest = closest_names(name, valid.clone());
        let help = match closest.first() {
            Some(c) => Some(format!("write `\"{c}\"` instead")),
            None => {
                let all: Vec<String> = valid.into_iter().map(|v| format!("`\"{v}\"`")).collect();
                if all.is_empty() {
                    Some(format!("there is no {what} to name here"))
                } else {
                    Some(format!("valid names: {}", all.join(", ")))
                }
            }
        };
        self.error(
            &format!("\"{name}\""),
            format!("unknown {what} `{name}`"),
            help,
        )
    }
}

/// 1-based line and column of the `nth` `needle` in `source` (the first if
/// there are fewer; (0, 0) if absent).
fn locate(source: &str, needle: &str, nth: usize) -> (usize, usize) {
    let mut found = source.match_indices(needle).map(|(i, _)| i);
    let first = found.clone().next();
    let Some(at) = found.nth(nth).or(first) else {
        return (0, 0);
    };
    let before = &source[..at];
    let line = before.matches('\n').count() + 1;
    let column = before.chars().rev().take_while(|c| *c != '\n').count() + 1;
    (line, column)
}

/// Reads and parses `path`, then applies `overrides` (`PATH=VALUE`, e.g.
/// `scenario.duration=5` or `stages.vkc.tasks.admittance.weight=10`).
pub fn load_spec(path: &Path, overrides: &[String]) -> Result<LoadedSpec, SpecError> {
    let source = std::fs::read_to_string(path).map_err(|e| SpecError {
        file: path.to_path_buf(),
        line: 0,
        column: 0,
        message: format!("cannot read the spec: {e}"),
        help: None,
    })?;
    parse(path, source, overrides)
}

/// Parses the text `source` of the spec file `path`, then applies `overrides`.
fn parse(path: &Path, source: String, overrides: &[String]) -> Result<LoadedSpec, SpecError> {
    let plain = |message: String, help: Option<String>| SpecError {
        file: path.to_path_buf(),
        line: 0,
        column: 0,
        message,
        help,
    };
    // `implicit_some`: an optional field is written as its value, `weight: 1e4`.
    let options =
        ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let mut spec: Spec = options.from_str(&source).map_err(|e| {
        let (message, help) = explain(&e.code);
        // RON stands past a map entry given twice: point at the second one.
        let (line, column) = crate::spec::unique::repeated_key(&message)
            .map(|key| locate(&source, &format!("\"{key}\""), 1))
            .filter(|(line, _)| *line > 0)
            .unwrap_or((e.position.line, e.position.col));
        SpecError {
            file: path.to_path_buf(),
            line,
            column,
            message,
            help,
        }
    })?;
    for o in overrides {
        spec = apply_override(spec, o).map_err(|(m, h)| plain(format!("--set {o}: {m}"), h))?;
    }
    let loaded = LoadedSpec {
        spec,
        path: path.to_path_buf(),
        source,
        overrides: overrides.to_vec(),
    };
    check_name(&loaded)?;
    Ok(loaded)
}

/// The spec's name becomes a folder: letters, digits, `_`, `-` and `.`
/// only, not starting with `.`, so it can neither escape `out/` nor be empty.
fn check_name(loaded: &LoadedSpec) -> Result<(), SpecError> {
    let name = &loaded.spec.name;
    let fine = |c: char| c.is_ascii_alphanumeric() || "_-.".contains(c);
    if name.is_empty() || name.len() > 100 || name.starts_with('.') || !name.chars().all(fine) {
        return Err(loaded.error(
            "name:",
            format!("the spec's name `{name}` cannot be a folder name"),
            Some("use 1 to 100 letters, digits, `_`, `-` or `.` (not first)".into()),
        ));
    }
    Ok(())
}

/// A RON error's message and, for a misspelt name, the closest valid one.
fn explain(code: &ron::Error) -> (String, Option<String>) {
    let suggest = |found: &str, expected: &[&str], what: &str| {
        let closest = closest_names(found, expected.iter().copied());
        let help = match closest.first() {
            Some(c) => format!("write `{c}` instead"),
            None => format!("expected one of: {}", expected.join(", ")),
        };
        (format!("unknown {what} `{found}`"), Some(help))
    };
    match code {
        ron::Error::NoSuchStructField {
            expected, found, ..
        } => suggest(found, expected, "field"),
        ron::Error::NoSuchEnumVariant {
            expected, found, ..
        } => suggest(found, expected, "kind"),
        ron::Error::MissingStructField { field, outer } => (
            format!(
                "missing field `{field}`{}",
                outer
                    .as_ref()
                    .map(|o| format!(" in `{o}`"))
                    .unwrap_or_default()
            ),
            Some(format!("add `{field}: ...`")),
        ),
        ron::Error::ExceededRecursionLimit => (
            "values nested too deep (more than 128 levels)".into(),
            Some("a spec nests a few levels: flatten the value".into()),
        ),
        other => (other.to_string(), None),
    }
}

type OverrideError = (String, Option<String>);

fn apply_override(spec: Spec, assignment: &str) -> Result<Spec, OverrideError> {
    let (path, value_text) = assignment
        .split_once('=')
        .ok_or(("expected PATH=VALUE".to_string(), None))?;
    // A kind written as in the file, `Name` or `Name(...)`: RON's values
    // drop the name, so it is kept here, as serde's tag of the variant.
    // (`Some(x)`, `None` and `NaN` are RON's own words, which it reads itself.)
    if let Some((name, inner)) =
        variant_text(value_text).filter(|(name, _)| !matches!(*name, "Some" | "None" | "NaN"))
    {
        let json = match inner {
            None => serde_json::Value::String(name.to_string()),
            Some(inner) => {
                let fields = parse_value(inner)?;
                let fields = match serde_json::to_value(&fields)
                    .map_err(|e| (e.to_string(), None))?
                {
                    // `Name()`: every field at its default; `Name(x)`: a newtype.
                    serde_json::Value::Null => serde_json::json!({}),
                    serde_json::Value::Array(items) if items.is_empty() => serde_json::json!({}),
                    serde_json::Value::Array(mut items) if items.len() == 1 => items.remove(0),
                    other => other,
                };
                serde_json::json!({ name: fields })
            }
        };
        return replace_at(spec, path, json);
    }
    let value = parse_value(value_text)?;
    // RON reads a bare word as `()`, which would clear an optional field.
    if value == ron::Value::Unit && value_text.trim() != "()" {
        return Err((
            format!("`{value_text}` is not a value"),
            Some(format!(
                "write a number, `true`/`false`, or a string in quotes: `\"{value_text}\"`"
            )),
        ));
    }
    let value = serde_json::to_value(value).map_err(|e| (e.to_string(), None))?;
    replace_at(spec, path, value)
}

/// `text` as a RON value, or why not (JSON, the overrides' go-between,
/// has no NaN or infinity).
fn parse_value(text: &str) -> Result<ron::Value, OverrideError> {
    let value: ron::Value = ron::from_str(text)
        .map_err(|e| (format!("`{text}` is not a RON value: {}", e.code), None))?;
    if let Some(x) = non_finite(&value) {
        return Err((
            format!("`{x}` is not a finite number"),
            Some("every number in a spec must be finite".into()),
        ));
    }
    Ok(value)
}

/// `Name` or `Name(...)` (a capitalised identifier, as a spec writes a
/// kind): the name and what is in the parentheses, with them.
fn variant_text(text: &str) -> Option<(&str, Option<&str>)> {
    let text = text.trim();
    let end = text
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(text.len());
    let (name, rest) = text.split_at(end);
    if !name.starts_with(|c: char| c.is_ascii_uppercase()) {
        return None;
    }
    let rest = rest.trim_start();
    if rest.is_empty() {
        Some((name, None))
    } else if rest.starts_with('(') && rest.ends_with(')') {
        Some((name, Some(rest)))
    } else {
        None
    }
}

/// `spec` with the value at `path` replaced by `value`.
fn replace_at(spec: Spec, path: &str, value: serde_json::Value) -> Result<Spec, OverrideError> {
    let mut tree = serde_json::to_value(&spec).map_err(|e| (e.to_string(), None))?;
    let mut at = &mut tree;
    for key in path.split('.') {
        at = step(at, key)?;
    }
    *at = value;
    serde_json::from_value(tree).map_err(|e| {
        (
            format!("the new value does not fit: {e}"),
            Some("write it as in a spec file: a kind as `Name(field: value, ...)`".into()),
        )
    })
}

/// The first NaN or infinity in `value`, lists and maps included.
fn non_finite(value: &ron::Value) -> Option<f64> {
    match value {
        ron::Value::Number(n) => Some(n.into_f64()).filter(|x| !x.is_finite()),
        ron::Value::Seq(items) => items.iter().find_map(non_finite),
        ron::Value::Map(map) => map.iter().find_map(|(_, v)| non_finite(v)),
        ron::Value::Option(Some(v)) => non_finite(v),
        _ => None,
    }
}

/// One path step: an object key (descending through enum variants on the
/// way), an array index, or the `name` of an array element.
fn step<'a>(
    at: &'a mut serde_json::Value,
    key: &str,
) -> Result<&'a mut serde_json::Value, OverrideError> {
    use serde_json::Value;
    // An externally tagged enum variant, {"Variant": {...}}, is passed through.
    let variant = matches!(&*at, Value::Object(m)
        if m.len() == 1 && !m.contains_key(key) && m.values().all(Value::is_object));
    if variant {
        if let Value::Object(m) = at {
            if let Some(inner) = m.values_mut().next() {
                return step(inner, key);
            }
        }
        return Err((format!("no field `{key}`"), None));
    }
    match at {
        Value::Object(map) => {
            let keys: Vec<String> = map.keys().cloned().collect();
            map.get_mut(key).ok_or_else(|| {
                let c = closest_names(key, keys.iter().map(String::as_str));
                (
                    format!("no field `{key}`"),
                    Some(c.first().map_or_else(
                        || format!("fields here: {}", keys.join(", ")),
                        |c| format!("write `{c}` instead"),
                    )),
                )
            })
        }
        Value::Array(items) => {
            if let Ok(i) = key.parse::<usize>() {
                let n = items.len();
                return items
                    .get_mut(i)
                    .ok_or((format!("index {i} is past the end ({n} entries)"), None));
            }
            let names: Vec<String> = items
                .iter()
                .filter_map(|v| v.get("name").and_then(Value::as_str).map(String::from))
                .collect();
            let pos = names.iter().position(|n| n == key);
            match pos {
                Some(p) => Ok(&mut items[p]),
                None => {
                    let c = closest_names(key, names.iter().map(String::as_str));
                    Err((
                        format!("no entry named `{key}`"),
                        Some(c.first().map_or_else(
                            || format!("names here: {}", names.join(", ")),
                            |c| format!("write `{c}` instead"),
                        )),
                    ))
                }
            }
        }
        _ => Err((format!("`{key}`: this value has no fields"), None)),
    }
}
