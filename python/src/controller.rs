//! `qpstack.Controller`: a spec's controller driven tick by tick.

use crate::task::{self, Shared};
use crate::{
    backend, controller_error, matrix, override_strings, spec_error, spec_failure, task_failure,
    tasks_dict, vector, ControllerError, SpecSource,
};
use nalgebra::{Matrix3, Rotation3, Vector3};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use qpstack_core::{Pose, Twist, Wrench};
use qpstack_specs::controller::Controller as RustController;
use qpstack_specs::controller::TaskHandle;
use qpstack_specs::load::{load_spec, LoadedSpec};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};

/// The controller of a spec, driven tick by tick from Python: hand it the
/// measured joint positions and the time, get the joint-velocity command.
/// Usable from any thread, one call at a time (a Mutex makes it `Sync`, as
/// a Python object shared between threads must be; `&mut self` calls take
/// it without locking, pyo3 already holds them exclusive).
#[pyclass(module = "qpstack")]
pub(crate) struct Controller {
    pub(crate) inner: Mutex<RustController>,
    pub(crate) handles: HashMap<String, TaskHandle>,
    /// Where its Python tasks leave their failures.
    pub(crate) shared: Arc<Shared>,
    /// The last tick, for a viewer to show its residuals; none before the
    /// first and after a failed one.
    pub(crate) last: Option<qpstack_specs::controller::Tick>,
    /// Whether `step` has been called.
    pub(crate) stepped: bool,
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
            stepped: false,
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
        self.stepped = true;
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
pub(crate) fn exclusive(m: &mut Mutex<RustController>) -> &mut RustController {
    m.get_mut().unwrap_or_else(PoisonError::into_inner)
}
