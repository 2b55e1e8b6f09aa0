//! Tasks written in Python: a factory registered under a name (the `tasks=`
//! argument) makes, from a spec's `Custom(name: ..., params: (...))`, an
//! object with `dim`, `value(ctx)`, `gradient(ctx)`, optionally
//! `time_derivative(ctx)` and `frames`. [`PyTask`] is the `qpstack_core::Task`
//! that calls it: each call takes the GIL (`Python::with_gil`, so it works
//! inside `run`'s GIL-free loop), hands the callable a [`TaskContext`] and
//! checks the array it returns (shape, dtype). A raised exception or a wrong
//! shape is a `TaskError` whose message carries the Python error; the first
//! one is also kept in [`Shared`], so the caller can raise it as a Python
//! exception (with the original as `__cause__`) and `run` can stop.

use crate::array;
use nalgebra::{DMatrix, DVector, Matrix6xX};
use numpy::PyArray1;
use pyo3::exceptions::{PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use qpstack_core::{Context, Frame, LinkId, Task, TaskError};
use qpstack_specs::registry::Registry;
use qpstack_specs::resolve::Resolver;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The most rows a Python task may have: far beyond any task's, and refused
/// before anything of that size is allocated (a `dim` of 2⁶² aborted the
/// interpreter).
pub(crate) const MAX_DIM: usize = 100_000;

/// The first failure of a Python task since [`Shared::clear`].
pub(crate) struct Failure {
    /// The `TaskError`'s message.
    pub message: String,
    /// The exception the callable raised, if it raised one.
    pub cause: Option<PyErr>,
    /// A wrong shape or dtype (raised as `ValueError`).
    pub shape: bool,
}

/// What the Python tasks of one controller or run share with their caller.
#[derive(Default)]
pub(crate) struct Shared {
    failure: Mutex<Option<Failure>>,
    /// Set on a Python task's failure: `run` stops at the end of the tick.
    pub stop: AtomicBool,
}

impl Shared {
    fn record(&self, failure: Failure) {
        // A poisoned lock means a thread panicked while holding it; the slot
        // is still a plain Option, so take it over.
        let mut slot = self.failure.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert(failure);
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Takes the first failure recorded.
    pub fn take(&self) -> Option<Failure> {
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
    }

    /// Forgets any failure (before a tick).
    pub fn clear(&self) {
        self.take();
        self.stop.store(false, Ordering::Relaxed);
    }
}

/// `TypeName: message` of a Python exception.
pub(crate) fn describe(py: Python<'_>, e: &PyErr) -> String {
    let name = e
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "exception".into());
    format!("{name}: {}", e.value(py))
}

/// The named frames of a task, resolved once through the spec's `Resolver`.
struct Frames {
    index: HashMap<String, usize>,
    links: Vec<LinkId>,
}

/// What a Python task's callables receive: the time, the world's positions
/// and, for each frame the task named in `frames`, its world pose and Jacobian.
#[pyclass(module = "qpstack", name = "TaskContext", frozen)]
pub(crate) struct TaskContext {
    t: f64,
    positions: Vec<f64>,
    wrench: [f64; 6],
    frames: Arc<Frames>,
    poses: Vec<[[f64; 4]; 4]>,
    jacobians: Vec<Matrix6xX<f64>>,
}

impl TaskContext {
    fn frame(&self, name: &str) -> PyResult<usize> {
        self.frames.index.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self.frames.index.keys().map(String::as_str).collect();
            known.sort_unstable();
            PyKeyError::new_err(format!(
                "frame `{name}` is not one of the task's `frames` ({})",
                known.join(", ")
            ))
        })
    }
}

#[pymethods]
impl TaskContext {
    /// The time of the tick (s).
    #[getter]
    fn t(&self) -> f64 {
        self.t
    }

    /// The world's positions `[q; χ…]` (robot joints, then each virtual
    /// chain's), one per gradient column.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.positions)
    }

    /// The number of velocity columns (the gradient's width).
    #[getter]
    fn width(&self) -> usize {
        self.positions.len()
    }

    /// The measured wrench `[f; τ]` of the tick (zero when none is given).
    #[getter]
    fn wrench<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.wrench)
    }

    /// The world pose (4×4 homogeneous) of `frame`, one of the task's `frames`.
    fn pose<'py>(&self, py: Python<'py>, frame: &str) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<Vec<f64>> = self.poses[self.frame(frame)?]
            .iter()
            .map(|r| r.to_vec())
            .collect();
        Ok(numpy::PyArray2::from_vec2(py, &rows)?.into_any())
    }

    /// The world-aligned Jacobian (6 × width: the linear velocity of the
    /// frame's origin, then the angular velocity) of `frame` over `[q̇; χ̇…]`.
    fn jacobian<'py>(&self, py: Python<'py>, frame: &str) -> PyResult<Bound<'py, PyAny>> {
        let j = &self.jacobians[self.frame(frame)?];
        let rows: Vec<Vec<f64>> = (0..6).map(|r| j.row(r).iter().copied().collect()).collect();
        Ok(numpy::PyArray2::from_vec2(py, &rows)?.into_any())
    }
}

/// A task whose value, gradient and time derivative are Python callables.
pub(crate) struct PyTask {
    name: String,
    dim: usize,
    value: Py<PyAny>,
    gradient: Py<PyAny>,
    time_derivative: Option<Py<PyAny>>,
    frames: Arc<Frames>,
    shared: Arc<Shared>,
}

impl PyTask {
    fn context(&self, ctx: &Context) -> Result<TaskContext, TaskError> {
        let world = ctx.world;
        let root = world.state.tree().root();
        let mut poses = Vec::with_capacity(self.frames.links.len());
        let mut jacobians = Vec::with_capacity(self.frames.links.len());
        for &link in &self.frames.links {
            let frame = Frame::link(link);
            let p = world.pose(&frame, root)?;
            let (r, t) = (p.rotation.matrix(), p.translation);
            poses.push([
                [r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z],
                [0.0, 0.0, 0.0, 1.0],
            ]);
            jacobians.push(world.jacobian(&frame, root)?);
        }
        let w = &ctx.inputs.wrench;
        Ok(TaskContext {
            t: ctx.inputs.time,
            positions: world.positions().as_slice().to_vec(),
            wrench: [w[0], w[1], w[2], w[3], w[4], w[5]],
            frames: self.frames.clone(),
            poses,
            jacobians,
        })
    }

    fn fail(&self, what: &str, message: String, cause: Option<PyErr>, shape: bool) -> TaskError {
        let message = format!("python task `{}`: {what}: {message}", self.name);
        self.shared.record(Failure {
            message: message.clone(),
            cause,
            shape,
        });
        TaskError::Invalid(message)
    }

    /// Calls `f(ctx)` with the GIL and reads back a float64 array of `shape`.
    fn call(
        &self,
        what: &str,
        f: &Py<PyAny>,
        ctx: &Context,
        shape: &[Option<usize>],
    ) -> Result<Vec<f64>, TaskError> {
        let context = self.context(ctx)?;
        Python::with_gil(|py| {
            let got = f.call1(py, (context,)).map_err(|e| {
                self.fail(what, format!("raised {}", describe(py, &e)), Some(e), false)
            })?;
            let (_, values) = array(got.bind(py), what, shape)
                .map_err(|e| self.fail(what, e.value(py).to_string(), None, true))?;
            Ok(values)
        })
    }
}

impl Task for PyTask {
    fn dim(&self) -> usize {
        self.dim
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let v = self.call("value", &self.value, ctx, &[Some(self.dim)])?;
        out.as_mut_slice().copy_from_slice(&v);
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let width = ctx.world.width();
        let g = self.call(
            "gradient",
            &self.gradient,
            ctx,
            &[Some(self.dim), Some(width)],
        )?;
        // `g` is row-major, dim × width (checked by `call`); `out` has that shape.
        for (r, row) in g.chunks_exact(width.max(1)).enumerate() {
            for (c, x) in row.iter().enumerate() {
                out[(r, c)] = *x;
            }
        }
        Ok(())
    }

    fn time_derivative(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        if let Some(f) = &self.time_derivative {
            let v = self.call("time_derivative", f, ctx, &[Some(self.dim)])?;
            out.as_mut_slice().copy_from_slice(&v);
        }
        Ok(())
    }
}

/// The task `factory` makes from a spec's `params`, its frames resolved.
fn make(
    name: &str,
    factory: &Py<PyAny>,
    params: serde_json::Value,
    res: &Resolver,
    shared: &Arc<Shared>,
) -> Result<Box<dyn Task>, String> {
    Python::with_gil(|py| {
        let keep = |e: PyErr, message: String| {
            let message = format!("python task `{name}`: {message}");
            shared.record(Failure {
                message: message.clone(),
                cause: Some(e),
                shape: false,
            });
            message
        };
        let params = match params {
            serde_json::Value::Null => PyDict::new(py).into_any(),
            p => pythonize::pythonize(py, &p)
                .map_err(|e| format!("python task `{name}`: its params: {e}"))?,
        };
        let task = factory
            .call1(py, (params,))
            .map_err(|e| {
                let m = format!("the factory raised {}", describe(py, &e));
                keep(e, m)
            })?
            .into_bound(py);
        let attr = |attr: &str| -> Result<Option<Bound<'_, PyAny>>, String> {
            match task.getattr(attr) {
                Ok(v) if v.is_none() => Ok(None),
                Ok(v) => Ok(Some(v)),
                Err(e) if e.is_instance_of::<pyo3::exceptions::PyAttributeError>(py) => Ok(None),
                Err(e) => {
                    let m = format!("reading `{attr}` raised {}", describe(py, &e));
                    Err(keep(e, m))
                }
            }
        };
        let callable = |attr_name: &str, required: bool| -> Result<Option<Py<PyAny>>, String> {
            match attr(attr_name)? {
                Some(f) if f.is_callable() => Ok(Some(f.unbind())),
                Some(_) => Err(format!(
                    "python task `{name}`: `{attr_name}` is not callable"
                )),
                None if required => Err(format!(
                    "python task `{name}`: the factory's task has no `{attr_name}(ctx)`"
                )),
                None => Ok(None),
            }
        };
        let dim = attr("dim")?
            .ok_or_else(|| format!("python task `{name}`: the factory's task has no `dim`"))?
            .extract::<usize>()
            .ok()
            .filter(|&d| d <= MAX_DIM)
            .ok_or_else(|| {
                format!("python task `{name}`: `dim` must be an int from 0 to {MAX_DIM}")
            })?;
        let missing = || format!("python task `{name}`: a required callable is missing");
        let value = callable("value", true)?.ok_or_else(missing)?;
        let gradient = callable("gradient", true)?.ok_or_else(missing)?;
        let time_derivative = callable("time_derivative", false)?;
        let names: Vec<String> = match attr("frames")? {
            Some(f) => f.extract().map_err(|_| {
                format!("python task `{name}`: `frames` must be a list of frame names")
            })?,
            None => Vec::new(),
        };
        let mut index = HashMap::new();
        let mut links = Vec::new();
        for n in names {
            let link = res.link(&n).map_err(|e| {
                let help = e.help.map(|h| format!(" ({h})")).unwrap_or_default();
                format!("python task `{name}`: {}{help}", e.message)
            })?;
            index.insert(n, links.len());
            links.push(link);
        }
        Ok(Box::new(PyTask {
            name: name.to_string(),
            dim,
            value,
            gradient,
            time_derivative,
            frames: Arc::new(Frames { index, links }),
            shared: shared.clone(),
        }) as Box<dyn Task>)
    })
}

/// A registry of the `tasks` dict's factories (`{name: factory}`).
pub(crate) fn registry(
    tasks: Option<&Bound<'_, PyDict>>,
    shared: &Arc<Shared>,
) -> PyResult<Registry> {
    let mut registry = Registry::new();
    for (name, factory) in tasks.into_iter().flat_map(|d| d.iter()) {
        let name: String = name
            .extract()
            .map_err(|_| PyTypeError::new_err("the keys of tasks= must be task names (str)"))?;
        if !factory.is_callable() {
            return Err(PyTypeError::new_err(format!(
                "tasks[\"{name}\"] must be a callable taking the spec's params"
            )));
        }
        let factory = factory.unbind();
        let shared = shared.clone();
        let label = name.clone();
        registry.register(&name, move |params: serde_json::Value, res| {
            make(&label, &factory, params, res, &shared)
        });
    }
    Ok(registry)
}
