//! # qpstack for Python
//!
//! A thin pyo3 layer over the Rust crates: every call converts its numpy
//! arguments, calls the same Rust function the `qpstack` program calls, and
//! converts the answer back (numpy arrays, dicts, Python exceptions carrying
//! the Rust messages). No control logic lives here.

use nalgebra::{DMatrix, DVector};
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use qpstack_core::QpProblem;
use qpstack_solvers::Backend;
use qpstack_specs::controller::ControllerError as RustError;
use qpstack_specs::load::{load_spec, LoadedSpec, SpecError as RustSpecError};
use std::collections::HashMap;
use std::path::PathBuf;
use task::{Failure, Shared};

mod controller;
mod description;
mod running;
mod spec;
mod task;
mod viewer;

use controller::Controller;
use running::run;

create_exception!(
    qpstack,
    QpstackError,
    PyException,
    "Base class of every qpstack error."
);
create_exception!(
    qpstack,
    SpecError,
    QpstackError,
    "A mistake in a spec: attributes `file`, `line`, `column` (1-based; 0 when the mistake has no place in the file), `help`."
);
create_exception!(
    qpstack,
    ControllerError,
    QpstackError,
    "A tick or a change between ticks failed (NaN input, failed solve, unknown task): send `stop_command()`."
);
create_exception!(
    qpstack,
    SolveError,
    QpstackError,
    "A QP solve failed: attribute `status` is `infeasible`, `unbounded` or `failed`."
);

fn spec_error(py: Python<'_>, e: &RustSpecError) -> PyErr {
    let err = SpecError::new_err(e.to_string());
    let value = err.value(py);
    // Setting attributes on a fresh exception instance only fails on memory
    // exhaustion; the exception is still raised with its message then.
    let _ = value.setattr("file", e.file.display().to_string());
    let _ = value.setattr("line", e.line);
    let _ = value.setattr("column", e.column);
    let _ = value.setattr("help", e.help.clone());
    err
}

fn controller_error(e: &RustError) -> PyErr {
    ControllerError::new_err(e.to_string())
}

/// A Python task's failure as the exception to raise: `ValueError` for a
/// wrong shape or dtype, else `ControllerError`; the exception the callable
/// raised, if any, is its `__cause__` (with its traceback).
///
/// A `KeyboardInterrupt` or `SystemExit` (a `BaseException` that is no
/// `Exception`) is raised as itself: Ctrl-C or `sys.exit()` inside a task
/// must end the caller's loop, not become an error it catches and goes on.
fn task_failure(py: Python<'_>, failure: Failure, message: String) -> PyErr {
    match failure.cause {
        Some(cause) if propagates(py, &cause) => cause,
        cause => {
            let err = if failure.shape {
                PyValueError::new_err(message)
            } else {
                ControllerError::new_err(message)
            };
            err.set_cause(py, cause);
            err
        }
    }
}

/// Whether `e` is a `BaseException` but no `Exception` (`KeyboardInterrupt`,
/// `SystemExit`, `GeneratorExit`): raised as itself, never wrapped.
fn propagates(py: Python<'_>, e: &PyErr) -> bool {
    !e.is_instance_of::<pyo3::exceptions::PyException>(py)
}

/// A spec error, caused by the exception a task factory raised, if any.
fn spec_failure(py: Python<'_>, e: RustSpecError, shared: &Shared) -> PyErr {
    let err = spec_error(py, &spec::relabel(e));
    match shared.take().and_then(|f| f.cause) {
        Some(cause) if propagates(py, &cause) => cause,
        cause => {
            err.set_cause(py, cause);
            err
        }
    }
}

/// The `tasks=` argument: `{name: factory}` or None.
fn tasks_dict<'a, 'py>(
    tasks: Option<&'a Bound<'py, PyAny>>,
) -> PyResult<Option<&'a Bound<'py, PyDict>>> {
    match tasks {
        Some(t) if !t.is_none() => t.downcast::<PyDict>().map(Some).map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err("tasks must be a dict {name: factory}")
        }),
        _ => Ok(None),
    }
}

/// A spec as given to `run`: a file (with its overrides) or a dict, read
/// while the GIL is held.
enum SpecSource {
    File(PathBuf),
    Dict(Box<LoadedSpec>),
}

impl SpecSource {
    fn new(py: Python<'_>, spec: &Bound<'_, PyAny>, overrides: &[String]) -> PyResult<Self> {
        if spec.downcast::<PyDict>().is_ok() {
            if !overrides.is_empty() {
                return Err(PyValueError::new_err(
                    "overrides apply to spec files; change the dict instead",
                ));
            }
            let base = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
            let loaded = spec::loaded_from_dict(spec, &base)
                .map_err(|e| spec_error(py, &spec::relabel(e)))?;
            return Ok(Self::Dict(Box::new(loaded)));
        }
        let path: PathBuf = spec.extract().map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err("spec must be a path to a RON file or a dict")
        })?;
        Ok(Self::File(path))
    }
}

fn solve_error(py: Python<'_>, e: &qpstack_core::SolveError) -> PyErr {
    let err = SolveError::new_err(e.to_string());
    // See `spec_error`: only fails on memory exhaustion.
    let _ = err.value(py).setattr("status", e.status());
    err
}

/// A float64 array of `shape` (`None`: any length on that axis) from a
/// numpy array, or from a list of floats for a vector. Anything else, a
/// non-float64 array included, is a `ValueError` naming `what`.
fn array(
    obj: &Bound<'_, PyAny>,
    what: &str,
    shape: &[Option<usize>],
) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let want = || {
        let dims: Vec<String> = shape
            .iter()
            .map(|d| d.map_or("n".to_string(), |n| n.to_string()))
            .collect();
        format!("({})", dims.join(", "))
    };
    if let Ok(untyped) = obj.downcast::<PyUntypedArray>() {
        if !untyped.dtype().is_equiv_to(&numpy::dtype::<f64>(obj.py())) {
            return Err(PyValueError::new_err(format!(
                "{what} must be a float64 array of shape {}, got dtype {}",
                want(),
                untyped.dtype()
            )));
        }
        let found = untyped.shape().to_vec();
        let fits = found.len() == shape.len()
            && found
                .iter()
                .zip(shape)
                .all(|(f, s)| s.is_none_or(|s| s == *f));
        if !fits {
            return Err(PyValueError::new_err(format!(
                "{what} must have shape {}, got {found:?}",
                want()
            )));
        }
        let a: PyReadonlyArrayDyn<'_, f64> = obj.downcast::<PyArrayDyn<f64>>()?.readonly();
        // Row-major order whatever the strides.
        let values = a.as_array().iter().copied().collect();
        return Ok((found, values));
    }
    if shape.len() == 1 && (obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>()) {
        let values: Vec<f64> = obj
            .extract()
            .map_err(|_| PyValueError::new_err(format!("{what} must be a sequence of floats")))?;
        if shape[0].is_some_and(|n| n != values.len()) {
            return Err(PyValueError::new_err(format!(
                "{what} must have shape {}, got ({},)",
                want(),
                values.len()
            )));
        }
        return Ok((vec![values.len()], values));
    }
    Err(PyValueError::new_err(format!(
        "{what} must be a float64 numpy array of shape {}, got {}",
        want(),
        obj.get_type().name()?
    )))
}

fn vector(obj: &Bound<'_, PyAny>, what: &str, len: Option<usize>) -> PyResult<Vec<f64>> {
    Ok(array(obj, what, &[len])?.1)
}

fn matrix(obj: &Bound<'_, PyAny>, what: &str, shape: [Option<usize>; 2]) -> PyResult<DMatrix<f64>> {
    let (s, v) = array(obj, what, &shape)?;
    Ok(DMatrix::from_row_slice(s[0], s[1], &v))
}

/// A spec value as RON text: numbers, booleans, strings (quoted), lists and
/// dicts, nested at most [`spec::MAX_DEPTH`] deep.
fn ron_value(v: &Bound<'_, PyAny>) -> PyResult<String> {
    ron_value_at(v, 0)
}

fn ron_value_at(v: &Bound<'_, PyAny>, depth: usize) -> PyResult<String> {
    if depth > spec::MAX_DEPTH {
        return Err(PyValueError::new_err(format!(
            "an override value nested more than {} deep",
            spec::MAX_DEPTH
        )));
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(if v.extract::<bool>()? {
            "true"
        } else {
            "false"
        }
        .into());
    }
    if v.is_instance_of::<PyInt>() {
        // Beyond i64 an int is a number all the same (10**30 as 1e30).
        return Ok(match v.extract::<i64>() {
            Ok(i) => i.to_string(),
            Err(_) => format!("{:?}", v.extract::<f64>()?),
        });
    }
    if v.is_instance_of::<PyFloat>() {
        // `{:?}` keeps a decimal point (50.0) and every digit.
        return Ok(format!("{:?}", v.extract::<f64>()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(format!("{:?}", v.extract::<String>()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<String>> = v
            .try_iter()?
            .map(|i| ron_value_at(&i?, depth + 1))
            .collect();
        return Ok(format!("[{}]", items?.join(", ")));
    }
    if let Ok(d) = v.downcast::<PyDict>() {
        let items: PyResult<Vec<String>> = d
            .iter()
            .map(|(k, v)| {
                Ok(format!(
                    "{}: {}",
                    ron_value_at(&k, depth + 1)?,
                    ron_value_at(&v, depth + 1)?
                ))
            })
            .collect();
        return Ok(format!("{{{}}}", items?.join(", ")));
    }
    if let Ok(f) = v.extract::<f64>() {
        // numpy scalars and other numbers.
        return Ok(format!("{f:?}"));
    }
    Err(PyValueError::new_err(format!(
        "cannot write a {} as a spec value",
        v.get_type().name()?
    )))
}

/// `{"a.b": 1.0}` or `["a.b=1.0"]` as the `PATH=VALUE` strings of `--set`.
fn override_strings(overrides: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(o) = overrides else {
        return Ok(Vec::new());
    };
    if o.is_none() {
        return Ok(Vec::new());
    }
    if let Ok(d) = o.downcast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| Ok(format!("{}={}", k.extract::<String>()?, ron_value(&v)?)))
            .collect();
    }
    o.extract::<Vec<String>>().map_err(|_| {
        PyValueError::new_err(
            "overrides must be a dict {\"path\": value} or a list of \"PATH=VALUE\"",
        )
    })
}

fn backend(name: &str) -> PyResult<Backend> {
    let b = Backend::from_name(name).map_err(|e| PyValueError::new_err(e.to_string()))?;
    b.solver()
        .map(|_| b)
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

fn json_to_py(py: Python<'_>, json: &str) -> PyResult<PyObject> {
    Ok(py.import("json")?.call_method1("loads", (json,))?.unbind())
}

/// The spec file at `path` (with `overrides`) as the dict
/// `Controller.from_dict` reads: load a spec, change it in code, build it.
/// Raises SpecError.
#[pyfunction]
#[pyo3(signature = (path, overrides = None))]
fn spec_dict<'py>(
    py: Python<'py>,
    path: PathBuf,
    overrides: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let overrides = override_strings(overrides)?;
    let loaded = load_spec(&path, &overrides).map_err(|e| spec_error(py, &e))?;
    pythonize::pythonize(py, &loaded.spec).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The spec dict as RON text: the text the line and column of a
/// `from_dict` SpecError refer to, and a spec file `from_spec` loads again.
/// Raises SpecError.
#[pyfunction]
fn to_ron(py: Python<'_>, spec: &Bound<'_, PyAny>) -> PyResult<String> {
    spec::spec_from_dict(spec)
        .and_then(|s| spec::to_ron(&s))
        .map_err(|e| spec_error(py, &e))
}

/// The `qpstack kinematics` report as a dict: `joints` (Jacobian column
/// order) and per frame its world `position`, `rotation` (rows) and
/// world-aligned `jacobian` (6 rows). `robot`: a shipped robot ("pr2",
/// "ur5e"), or `urdf`: a URDF file; `config`: {joint: value} (others 0);
/// `frames`: the links to report (every link when None).
#[pyfunction]
#[pyo3(signature = (robot = None, urdf = None, config = None, frames = None, mobile_base = false))]
fn kinematics(
    py: Python<'_>,
    robot: Option<&str>,
    urdf: Option<PathBuf>,
    config: Option<HashMap<String, f64>>,
    frames: Option<Vec<String>>,
    mobile_base: bool,
) -> PyResult<PyObject> {
    // As the command line: one model, and `mobile_base` only with a URDF
    // (a shipped robot comes with its own base).
    let tree = match (robot, urdf) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "give robot=NAME or urdf=PATH, not both",
            ))
        }
        (Some(_), None) if mobile_base => {
            return Err(PyValueError::new_err(
                "mobile_base=True goes with urdf=PATH: a shipped robot comes with its own base",
            ))
        }
        (Some(name), None) => qpstack_robots::by_name(name),
        (None, Some(path)) => qpstack_robots::load_urdf(
            &path,
            &qpstack_robots::UrdfOptions {
                mobile_base,
                locked: Vec::new(),
            },
        ),
        (None, None) => return Err(PyValueError::new_err("give robot=NAME or urdf=PATH")),
    }
    .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let report = qpstack_specs::kinematics_report::report(
        tree,
        &config.unwrap_or_default(),
        frames.as_deref(),
    )
    .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let json = serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &json)
}

/// Solves min ½xᵀPx + qᵀx subject to l ≤ Ax ≤ u (±inf for no bound), as
/// `qpstack solve-qp` does. Returns a dict: `x` (ndarray), `status`,
/// `objective`, `iterations`. Raises ValueError for a malformed problem and
/// SolveError (with `status`: infeasible, unbounded, failed).
#[pyfunction]
#[pyo3(name = "solve_qp", signature = (P, q, A = None, l = None, u = None, solver = "dense"))]
#[allow(non_snake_case)]
fn solve_qp<'py>(
    py: Python<'py>,
    P: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    A: Option<&Bound<'py, PyAny>>,
    l: Option<&Bound<'py, PyAny>>,
    u: Option<&Bound<'py, PyAny>>,
    solver: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let q = vector(q, "q", None)?;
    let n = q.len();
    let p = matrix(P, "P", [Some(n), Some(n)])?;
    let a = match A {
        Some(a) if !a.is_none() => matrix(a, "A", [None, Some(n)])?,
        _ => DMatrix::zeros(0, n),
    };
    let m = a.nrows();
    let bound = |b: Option<&Bound<'py, PyAny>>, what: &str, infinity: f64| -> PyResult<_> {
        Ok(match b {
            Some(b) if !b.is_none() => DVector::from_vec(vector(b, what, Some(m))?),
            _ => DVector::from_element(m, infinity),
        })
    };
    let (l, u) = (
        bound(l, "l", f64::NEG_INFINITY)?,
        bound(u, "u", f64::INFINITY)?,
    );
    let problem = QpProblem::new(p, DVector::from_vec(q), a, l, u)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let mut s = backend(solver)?
        .solver()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let solution = s.solve(&problem).map_err(|e| solve_error(py, &e))?;
    let out = PyDict::new(py);
    out.set_item("x", PyArray1::from_slice(py, solution.x.as_slice()))?;
    out.set_item("status", solution.status.as_str())?;
    out.set_item("objective", solution.objective)?;
    out.set_item("iterations", solution.iterations)?;
    Ok(out)
}

/// The backends built into this module.
#[pyfunction]
fn backends() -> Vec<&'static str> {
    Backend::built().map(Backend::name).collect()
}

/// The compiled part of the `qpstack` package.
#[pymodule]
fn _qpstack(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Controller>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(solve_qp, m)?)?;
    m.add_function(wrap_pyfunction!(backends, m)?)?;
    m.add_function(wrap_pyfunction!(to_ron, m)?)?;
    m.add_function(wrap_pyfunction!(spec_dict, m)?)?;
    m.add_function(wrap_pyfunction!(description::robot_description, m)?)?;
    m.add_class::<task::TaskContext>()?;
    m.add_class::<viewer::Viewer>()?;
    m.add("QpstackError", py.get_type::<QpstackError>())?;
    m.add("SpecError", py.get_type::<SpecError>())?;
    m.add("ControllerError", py.get_type::<ControllerError>())?;
    m.add("SolveError", py.get_type::<SolveError>())?;
    Ok(())
}
