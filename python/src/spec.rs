//! A spec given as a Python dict, shaped as serde reads the RON spec: a
//! struct is a dict of its fields, an enum variant a one-key dict
//! (`{"Custom": {"name": ..., "params": {...}}}`) or, without fields, its
//! name (`"Dense"`), an optional field its value or None. The dict is read
//! by the same serde schema as a file (`pythonize`), every field included;
//! a mistake there is a `SpecError` naming the dict path
//! (`stages.0.tasks.1.kind`). The spec is then written as RON text (what
//! `to_ron` returns) and that text is the `LoadedSpec`'s source, so later
//! mistakes (an unknown frame, a bad gain) are the loader's own messages,
//! located in that text.

use pyo3::prelude::*;
use qpstack_specs::load::{LoadedSpec, SpecError};
use qpstack_specs::spec::Spec;
use std::path::{Path, PathBuf};

/// The name a spec from a dict has in its errors.
pub(crate) const DICT: &str = "<dict>";

fn plain(message: String) -> SpecError {
    SpecError {
        file: PathBuf::from(DICT),
        line: 0,
        column: 0,
        message,
        help: None,
    }
}

/// The dict path of a serde error, as `--set` writes it (`stages.0.kind`).
fn dotted(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let parts: Vec<String> = path
        .iter()
        .filter_map(|s| match s {
            Segment::Seq { index } => Some(index.to_string()),
            Segment::Map { key } => Some(key.clone()),
            Segment::Enum { .. } | Segment::Unknown => None,
        })
        .collect();
    parts.join(".")
}

/// The deepest a spec dict may nest: a spec nests a few levels (stages,
/// tasks, kinds, params), and the reader recurses once per level (a dict
/// nested 10⁵ deep overflowed the stack and crashed the interpreter).
pub(crate) const MAX_DEPTH: usize = 64;

/// Where `obj` nests deeper than `MAX_DEPTH - depth`, if it does, as a dict
/// path; a walk that stops at the limit, so it cannot overflow itself (a
/// list that holds itself is deep too).
fn too_deep(obj: &Bound<'_, PyAny>, depth: usize) -> Option<String> {
    use pyo3::types::{PyDict, PyList, PyTuple};
    if depth > MAX_DEPTH {
        return Some(String::new());
    }
    let below = |key: String, v: &Bound<'_, PyAny>| {
        too_deep(v, depth + 1).map(|rest| {
            if rest.is_empty() {
                key
            } else {
                format!("{key}.{rest}")
            }
        })
    };
    if let Ok(d) = obj.downcast::<PyDict>() {
        return d.iter().find_map(|(k, v)| below(k.to_string(), &v));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        return obj
            .try_iter()
            .ok()?
            .enumerate()
            .find_map(|(i, v)| below(i.to_string(), &v.ok()?));
    }
    None
}

/// The dict `obj` read as a spec.
pub(crate) fn spec_from_dict(obj: &Bound<'_, PyAny>) -> Result<Spec, SpecError> {
    if let Some(at) = too_deep(obj, 0) {
        return Err(plain(format!(
            "{at}: the dict is nested more than {MAX_DEPTH} deep"
        )));
    }
    let mut de = pythonize::Depythonizer::from_object(obj);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let at = dotted(e.path());
        let inner = e.into_inner();
        plain(if at.is_empty() || at == "?" {
            inner.to_string()
        } else {
            format!("{at}: {inner}")
        })
    })
}

/// The spec as RON text, where located errors point (not read back: ron
/// writes `[f64; 3]` as a tuple, which the spec's fixed-array reader refuses).
pub(crate) fn to_ron(spec: &Spec) -> Result<String, SpecError> {
    let config = ron::ser::PrettyConfig::default().struct_names(true);
    ron::ser::to_string_pretty(spec, config)
        .map_err(|e| plain(format!("cannot write the spec as RON: {e}")))
}

/// The dict `obj` as a loaded spec whose relative paths (a URDF, CSV
/// tables) resolve against `base`.
pub(crate) fn loaded_from_dict(
    obj: &Bound<'_, PyAny>,
    base: &Path,
) -> Result<LoadedSpec, SpecError> {
    let spec = spec_from_dict(obj)?;
    let source = to_ron(&spec)?;
    Ok(LoadedSpec {
        spec,
        path: base.join(DICT),
        source,
        overrides: Vec::new(),
    })
}

/// A `SpecError` of a dict spec names the dict, not `base/<dict>`.
pub(crate) fn relabel(mut e: SpecError) -> SpecError {
    if e.file.file_name().is_some_and(|n| n == DICT) {
        e.file = PathBuf::from(DICT);
    }
    e
}
