//! # qpstack for Python
//!
//! A thin pyo3 layer over the Rust crates: every call converts its numpy
//! arguments, calls the same Rust function the `qpstack` program calls, and
//! converts the answer back (numpy arrays, dicts, Python exceptions carrying
//! the Rust messages). No control logic lives here.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use qpstack_core::{Pose, QpProblem, Twist, Wrench};
use qpstack_solvers::Backend;
use qpstack_specs::controller::TaskHandle;
use qpstack_specs::controller::{Controller as RustController, ControllerError as RustError};
use qpstack_specs::load::{load_spec, LoadedSpec, SpecError as RustSpecError};
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run as run_spec, RunError, RunOptions, States};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex, PoisonError};
use std::time::Duration;
use task::{Failure, Shared};

mod description;
mod spec;
mod task;
mod viewer;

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

/// The controller of a spec, driven tick by tick from Python: hand it the
/// measured joint positions and the time, get the joint-velocity command.
/// Usable from any thread, one call at a time (a Mutex makes it `Sync`, as
/// a Python object shared between threads must be; `&mut self` calls take
/// it without locking, pyo3 already holds them exclusive).
#[pyclass(module = "qpstack")]
struct Controller {
    inner: Mutex<RustController>,
    handles: HashMap<String, TaskHandle>,
    /// Where its Python tasks leave their failures.
    shared: Arc<Shared>,
    /// The last tick, for a viewer to show its residuals.
    last: Option<qpstack_specs::controller::Tick>,
}

impl Controller {
    fn build(
        py: Python<'_>,
        loaded: &LoadedSpec,
        tasks: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let shared = Arc::new(Shared::default());
        let registry = task::registry(tasks_dict(tasks)?, &shared)?;
        let inner = RustController::from_spec(loaded, &registry)
            .map_err(|e| spec_failure(py, e, &shared))?;
        shared.clear();
        Ok(Self {
            inner: Mutex::new(inner),
            handles: HashMap::new(),
            shared,
            last: None,
        })
    }
}

#[pymethods]
impl Controller {
    /// The controller of the RON spec at `path`, with `overrides` applied
    /// (a dict `{"stages.arms.tasks.x.weight": 50.0}` or a list of
    /// `"PATH=VALUE"` strings, as `qpstack run --set`). `tasks`: Python
    /// tasks `{name: factory}` for the spec's `Custom(name: ..., params:
    /// ...)` (see `TaskContext`). Raises SpecError (its `__cause__` the
    /// exception a factory raised, if one did).
    #[staticmethod]
    #[pyo3(signature = (path, overrides = None, tasks = None))]
    fn from_spec(
        py: Python<'_>,
        path: PathBuf,
        overrides: Option<&Bound<'_, PyAny>>,
        tasks: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let overrides = override_strings(overrides)?;
        let loaded = load_spec(&path, &overrides).map_err(|e| spec_error(py, &e))?;
        Self::build(py, &loaded, tasks)
    }

    /// The controller of a spec given as a dict shaped as the RON file
    /// (structs as dicts, `Custom(...)` as `{"Custom": {...}}`, a variant
    /// without fields as its name), read by the same schema: every field
    /// works, and a mistake is a SpecError naming the dict path or, past
    /// reading, the loader's message located in `to_ron(spec)`'s text.
    /// Relative paths (a URDF) resolve against the current directory.
    /// `tasks` as for `from_spec`.
    #[staticmethod]
    #[pyo3(signature = (spec, tasks = None))]
    fn from_dict(
        py: Python<'_>,
        spec: &Bound<'_, PyAny>,
        tasks: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        match SpecSource::new(py, spec, &[])? {
            SpecSource::Dict(loaded) => Self::build(py, &loaded, tasks),
            SpecSource::File(_) => Err(pyo3::exceptions::PyTypeError::new_err(
                "from_dict takes a dict (a spec file: from_spec)",
            )),
        }
    }

    /// One control tick at time `t` (s) with the measured joint positions
    /// `q` (float64, one per robot joint) and, where a task uses it, the
    /// measured wrench (6 floats; None: zero). Returns a dict:
    /// `joint_velocities` (ndarray), `chain_velocities` ({chain: ndarray})
    /// and `tasks` ({"stage/task": {"value", "score", "residual"}}).
    /// Raises ValueError for a wrong shape or dtype and ControllerError when
    /// the tick fails (NaN input, time not increasing, failed solve).
    #[pyo3(signature = (q, t, wrench = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        t: f64,
        wrench: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let inner = exclusive(&mut self.inner);
        let n = inner.world().robot_columns().len();
        let q = vector(q, "q", Some(n))?;
        let wrench = match wrench {
            Some(w) if !w.is_none() => {
                Some(Wrench::from_column_slice(&vector(w, "wrench", Some(6))?))
            }
            _ => None,
        };
        self.shared.clear();
        self.last = None;
        let tick = inner
            .step(&q, t, wrench.as_ref())
            .map_err(|e| match self.shared.take() {
                Some(f) => task_failure(py, f, e.to_string()),
                None => controller_error(&e),
            })?;
        let out = PyDict::new(py);
        out.set_item(
            "joint_velocities",
            PyArray1::from_slice(py, tick.joint_velocities().as_slice()),
        )?;
        let chains = PyDict::new(py);
        let world = inner.world();
        for id in world.chain_ids() {
            let name = world
                .chain(id)
                .map_err(|e| ControllerError::new_err(e.to_string()))?
                .chain
                .name()
                .to_string();
            let v = inner
                .chain_velocities(&tick, id)
                .map_err(|e| controller_error(&e))?;
            chains.set_item(name, PyArray1::from_slice(py, v.as_slice()))?;
        }
        out.set_item("chain_velocities", chains)?;
        let tasks = PyDict::new(py);
        for stage in &tick.stack.stages {
            for task in &stage.tasks {
                let r = PyDict::new(py);
                r.set_item("value", PyArray1::from_slice(py, task.value.as_slice()))?;
                // None for a hard constraint, which has no score.
                r.set_item("score", task.score)?;
                r.set_item("residual", task.residual)?;
                tasks.set_item(format!("{}/{}", stage.name, task.name), r)?;
            }
        }
        out.set_item("tasks", tasks)?;
        // The program's phase this tick ran in (None without a program).
        let phase = tick
            .phase
            .and_then(|i| inner.program()?.phases().nth(i).map(String::from));
        out.set_item("phase", phase)?;
        self.last = Some(tick);
        Ok(out)
    }

    /// The program's current phase (None without a program).
    #[getter]
    fn phase(&self) -> Option<String> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner.phase().map(String::from)
    }

    /// The program's phases, in the spec's order (empty without a program).
    #[getter]
    fn phases(&self) -> Vec<String> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner
            .program()
            .map_or_else(Vec::new, |p| p.phases().map(String::from).collect())
    }

    /// The transitions taken so far, each a dict `time`, `from`, `to`, `why`.
    #[getter]
    fn transitions<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner
            .transitions()
            .iter()
            .map(|t| {
                let d = PyDict::new(py);
                d.set_item("time", t.time)?;
                d.set_item("from", &t.from)?;
                d.set_item("to", &t.to)?;
                d.set_item("why", &t.why)?;
                Ok(d)
            })
            .collect()
    }

    /// Enters phase `to` at the next tick, whatever the current phase's
    /// transitions say. Raises ControllerError without a program or for an
    /// unknown phase.
    fn request_transition(&mut self, to: &str) -> PyResult<()> {
        let inner = exclusive(&mut self.inner);
        inner
            .request_transition(to)
            .map_err(|e| controller_error(&e))
    }

    /// Sets the target of `task` (`"stage/task"`, or the task alone when
    /// unique): `pose` as a 4×4 homogeneous float64 array or a tuple
    /// (position (3,), rotation (3, 3)), moving on with `twist` = [v; ω]
    /// (6 floats), fed forward. Raises ControllerError for an unknown task,
    /// a NaN or a non-rotation, which change nothing.
    fn set_target(
        &mut self,
        task: &str,
        pose: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let inner = exclusive(&mut self.inner);
        let (pose, twist) = (pose_arg(pose)?, twist_arg(twist)?);
        let handle = match self.handles.get(task) {
            Some(h) => *h,
            None => {
                let h = inner.target(task).map_err(|e| controller_error(&e))?;
                self.handles.insert(task.to_string(), h);
                h
            }
        };
        inner
            .set_target(handle, &pose, &twist)
            .map_err(|e| controller_error(&e))
    }

    /// Moves the named world body `name`: `pose` (as for `set_target`) in
    /// the world at the next tick, moving on with `twist` = [v; ω] (world
    /// axes), which the collision dampers feed forward; it replaces the
    /// body's own `motion`. Raises ControllerError for an unknown body, a
    /// NaN or a non-rotation, which change nothing.
    fn set_body_pose(
        &mut self,
        name: &str,
        pose: &Bound<'_, PyAny>,
        twist: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let inner = exclusive(&mut self.inner);
        let (pose, twist) = (pose_arg(pose)?, twist_arg(twist)?);
        inner
            .set_body_pose(name, &pose, &twist)
            .map_err(|e| controller_error(&e))
    }

    /// Zero velocity for every joint: what to send when a tick fails.
    fn stop_command<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        PyArray1::from_slice(py, inner.stop_command().as_slice())
    }

    /// The spec's initial joint positions.
    fn initial_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        PyArray1::from_slice(py, inner.initial_positions().as_slice())
    }

    /// The world pose (4×4 homogeneous) of the robot link `link` as of the
    /// last tick (the initial configuration before the first).
    fn frame_pose<'py>(&self, py: Python<'py>, link: &str) -> PyResult<Bound<'py, PyAny>> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        let state = &inner.world().state;
        let id = state
            .tree()
            .link(link)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let pose = state.world_from(id);
        let r = pose.rotation.matrix();
        let t = pose.translation;
        let rows: Vec<Vec<f64>> = vec![
            vec![r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x],
            vec![r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y],
            vec![r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z],
            vec![0.0, 0.0, 0.0, 1.0],
        ];
        Ok(numpy::PyArray2::from_vec2(py, &rows)?.into_any())
    }

    /// The robot's joint names, in `q` order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        let w = inner.world();
        w.robot_columns().map(|c| w.column_name(c)).collect()
    }

    /// Every task as `"stage/task"`, in stack order.
    #[getter]
    fn task_names(&self) -> Vec<String> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner
            .stack()
            .stages()
            .iter()
            .flat_map(|s| {
                s.constraints()
                    .iter()
                    .map(move |c| format!("{}/{}", s.name(), c.name))
            })
            .collect()
    }

    /// The QP backend's name.
    #[getter]
    fn backend(&self) -> &'static str {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner.backend_name()
    }

    /// Solves every stage with the backend `name` from the next tick on.
    fn set_backend(&mut self, name: &str) -> PyResult<()> {
        let inner = exclusive(&mut self.inner);
        let b = backend(name)?;
        inner.set_backend(b).map_err(|e| controller_error(&e))
    }
}

/// A pose argument: a 4×4 homogeneous array or a tuple (position (3,),
/// rotation (3, 3)). Its rotation is checked by the controller.
fn pose_arg(pose: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let (p, r) = if pose.is_instance_of::<PyTuple>() {
        let (p, r): (Bound<'_, PyAny>, Bound<'_, PyAny>) = pose.extract()?;
        let p = vector(&p, "pose position", Some(3))?;
        let r = matrix(&r, "pose rotation", [Some(3), Some(3)])?;
        (Vector3::from_column_slice(&p), r)
    } else {
        let m = matrix(pose, "pose", [Some(4), Some(4)])?;
        let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        if bottom != [0.0, 0.0, 0.0, 1.0] {
            return Err(ControllerError::new_err(format!(
                "a 4x4 pose's bottom row must be [0, 0, 0, 1], got {bottom:?}"
            )));
        }
        (
            Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
            m.view((0, 0), (3, 3)).into_owned(),
        )
    };
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_iterator(r.iter().copied()));
    Ok(Pose::new(rotation, p))
}

/// A twist argument: 6 floats `[v; ω]`.
fn twist_arg(twist: &Bound<'_, PyAny>) -> PyResult<Twist> {
    Ok(Twist::from_column_slice(&vector(twist, "twist", Some(6))?))
}

/// The controller of a `&mut self` call: pyo3 holds the call exclusive, so
/// no lock is needed (a poisoned one is taken over: the controller is in
/// the state its last call left, as after any error).
fn exclusive(m: &mut Mutex<RustController>) -> &mut RustController {
    m.get_mut().unwrap_or_else(PoisonError::into_inner)
}

/// The errors `run` can end with, carried out of the GIL-free section.
enum RunFailure {
    Spec(RustSpecError),
    Other(String),
}

/// How often `run` looks for a signal (Ctrl-C) while the loop runs.
const SIGNAL_POLL: Duration = Duration::from_millis(5);

/// The loop of `run`, on a thread of its own without the GIL.
fn run_loop(
    source: &SpecSource,
    overrides: &[String],
    registry: &Registry,
    backend: Option<Backend>,
    out: Option<&Path>,
    states_from: Option<&Path>,
    stop: &AtomicBool,
) -> Result<String, RunFailure> {
    let from_file;
    let loaded = match source {
        SpecSource::File(path) => {
            from_file = load_spec(path, overrides).map_err(RunFailure::Spec)?;
            &from_file
        }
        SpecSource::Dict(loaded) => loaded,
    };
    let other = |e: &dyn std::fmt::Display| RunFailure::Other(e.to_string());
    let states = match states_from {
        Some(path) => {
            let c = RustController::from_spec(loaded, registry).map_err(|e| other(&e))?;
            let w = c.world();
            let joints: Vec<String> = w.robot_columns().map(|i| w.column_name(i)).collect();
            Some(States::read(path, &joints).map_err(|e| other(&e))?)
        }
        None => None,
    };
    let mut recorded = overrides.to_vec();
    // As `qpstack run --states` records it.
    recorded.extend(states_from.map(|p| format!("--states {}", p.display())));
    let options = RunOptions {
        backend,
        out,
        overrides: recorded,
        stop: Some(stop),
        states: states.as_ref(),
        ..RunOptions::default()
    };
    let output = run_spec(loaded, registry, &options).map_err(|e| match e {
        RunError::Spec(s) => RunFailure::Spec(s),
        other => RunFailure::Other(other.to_string()),
    })?;
    serde_json::to_string(&output.summary).map_err(|e| RunFailure::Other(e.to_string()))
}

/// Runs the spec's simulated scenario, as `qpstack run` does, and returns
/// its summary as a dict (the content of `summary.json`). `spec`: a RON
/// file or a dict (as `Controller.from_dict`; no `overrides` then). `out`:
/// write the outputs (summary.json, timeseries.csv, figures, replay.html)
/// into this folder. `solver`: a backend instead of the spec's. `tasks`:
/// Python tasks, as `Controller.from_spec`. `states`: a CSV of measured
/// states (`t` and `q/<joint>` columns, as a run's `timeseries.csv`) that
/// the controller is fed instead of its integrated command, as
/// `qpstack run --states` (how `qpstack.mujoco` records a physics run).
///
/// The loop runs on its own thread without the GIL (Python tasks take it
/// per call) while this thread checks for signals every 5 ms. Ctrl-C
/// (SIGINT) stops the run at the end of a tick: what ran is written with
/// `"complete": false` and the KeyboardInterrupt is raised, the partial
/// summary as its attribute `summary`. A Python task that raises or returns
/// a wrong shape stops the run the same way and its exception is raised
/// (ControllerError or ValueError, `__cause__` the task's exception,
/// `summary` the partial summary). Raises SpecError, ControllerError.
#[pyfunction]
#[pyo3(signature = (spec, out = None, overrides = None, solver = None, tasks = None, states = None))]
fn run(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    out: Option<PathBuf>,
    overrides: Option<&Bound<'_, PyAny>>,
    solver: Option<&str>,
    tasks: Option<&Bound<'_, PyAny>>,
    states: Option<PathBuf>,
) -> PyResult<PyObject> {
    let overrides = override_strings(overrides)?;
    let backend = solver.map(backend).transpose()?;
    let shared = Arc::new(Shared::default());
    let registry = task::registry(tasks_dict(tasks)?, &shared)?;
    let source = SpecSource::new(py, spec, &overrides)?;
    let (source, overrides, registry, out, states, stop) = (
        &source,
        &overrides[..],
        &registry,
        out.as_deref(),
        states.as_deref(),
        &shared.stop,
    );
    let (done, finished) = mpsc::channel::<()>();
    let (result, interrupt) = py.allow_threads(move || {
        std::thread::scope(|s| {
            let worker = s.spawn(move || {
                // Dropped when the loop ends, however it ends: wakes the poll.
                let _done = done;
                run_loop(source, overrides, registry, backend, out, states, stop)
            });
            let mut interrupt = None;
            while let Err(mpsc::RecvTimeoutError::Timeout) = finished.recv_timeout(SIGNAL_POLL) {
                if interrupt.is_none() {
                    // Signal handlers run on the main thread only; elsewhere this is Ok.
                    if let Err(e) = Python::with_gil(|py| py.check_signals()) {
                        stop.store(true, Ordering::Relaxed);
                        interrupt = Some(e);
                    }
                }
            }
            let result = worker
                .join()
                .unwrap_or_else(|_| Err(RunFailure::Other("the run panicked".into())));
            (result, interrupt)
        })
    });
    let summary = match &result {
        Ok(json) => Some(json_to_py(py, json)?),
        Err(_) => None,
    };
    let with_summary = |err: PyErr| {
        if let Some(s) = &summary {
            // See `spec_error`: only fails on memory exhaustion.
            let _ = err.value(py).setattr("summary", s.clone_ref(py));
        }
        err
    };
    if let Some(e) = interrupt {
        return Err(with_summary(e));
    }
    match result {
        Err(RunFailure::Spec(e)) => Err(spec_failure(py, e, &shared)),
        Err(RunFailure::Other(m)) => Err(ControllerError::new_err(m)),
        Ok(_) => match shared.take() {
            Some(f) => {
                let message = f.message.clone();
                Err(with_summary(task_failure(py, f, message)))
            }
            None => summary.ok_or_else(|| ControllerError::new_err("the run gave no summary")),
        },
    }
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
