//! `qpstack.run`: a spec's scenario, as `qpstack run`, without the GIL.

use crate::task::{self, Shared};
use crate::{
    backend, json_to_py, override_strings, spec_failure, task_failure, tasks_dict, ControllerError,
    SpecSource,
};
use pyo3::prelude::*;
use qpstack_solvers::Backend;
use qpstack_specs::controller::Controller as RustController;
use qpstack_specs::load::{load_spec, SpecError as RustSpecError};
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run as run_spec, RunError, RunOptions, States};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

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
pub(crate) fn run(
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
