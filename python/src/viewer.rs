//! `qpstack.Viewer`: the live page for a Python robot loop, the MeshCat
//! habit — `viewer.update(q)` after each tick draws the robot and applies
//! what was done in the page since (targets dropped or released, weights,
//! gains, phases); `viewer.targets()` says which targets were dropped.

use crate::controller::{exclusive, Controller};
use crate::{vector, ControllerError};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use qpstack_specs::viewer::{Request, Viewer as RustViewer, ViewerOptions};

/// A live viewer of a controller; see the module docs.
#[pyclass(module = "qpstack", unsendable)]
pub struct Viewer {
    inner: RustViewer,
    controller: Py<Controller>,
    /// Targets dropped since `targets()` was last called.
    dropped: Vec<(String, [f64; 3])>,
}

#[pymethods]
impl Viewer {
    /// Serves the live page of `controller` on `host:port` (port 0: a free
    /// one); the address is `url`. Another host than 127.0.0.1 warns
    /// (RuntimeWarning): the page can move the robot's targets. Raises
    /// ControllerError when the address cannot be bound.
    #[new]
    #[pyo3(signature = (controller, port = 0, host = "127.0.0.1", title = "qpstack"))]
    fn new(
        py: Python<'_>,
        controller: Bound<'_, Controller>,
        port: u16,
        host: &str,
        title: &str,
    ) -> PyResult<Self> {
        let host = host.parse().map_err(|_| {
            pyo3::exceptions::PyValueError::new_err(format!("`{host}` is not an IP address"))
        })?;
        let options = ViewerOptions {
            host,
            port,
            title: title.to_string(),
            ..ViewerOptions::default()
        };
        let inner = {
            let c = controller.borrow();
            let rust = c
                .inner
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            RustViewer::serve(&rust, options)
                .map_err(|e| ControllerError::new_err(e.to_string()))?
        };
        if let Some(w) = inner.warning() {
            PyErr::warn(
                py,
                &py.get_type::<pyo3::exceptions::PyRuntimeWarning>(),
                &std::ffi::CString::new(w).unwrap_or_default(),
                1,
            )?;
        }
        Ok(Self {
            inner,
            controller: controller.unbind(),
            dropped: Vec::new(),
        })
    }

    /// The page's address.
    #[getter]
    fn url(&self) -> &str {
        self.inner.url()
    }

    /// Pages connected now.
    #[getter]
    fn clients(&self) -> usize {
        self.inner.clients()
    }

    /// Draws the robot at joint positions `q` (one per joint, as `step`
    /// takes them) with the last tick's residuals (before any `step`, the
    /// robot alone, nothing failed), and applies what was done
    /// in the page since the last call. Never waits for a page: at most 60
    /// frames a second are sent, the rest dropped. Raises ValueError for a
    /// wrong shape, ControllerError for a NaN.
    fn update(&mut self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut c = self.controller.borrow_mut(py);
        let c = &mut *c;
        let rust = exclusive(&mut c.inner);
        let q = vector(q, "q", Some(rust.world().robot_columns().len()))?;
        self.inner.reports();
        for (request, outcome) in self.inner.apply_requests(rust) {
            if let (Request::Target { task, position }, Ok(())) = (request, outcome) {
                self.dropped.push((task, position));
            }
        }
        let drawn = if c.stepped {
            self.inner.update(rust, &q, c.last.as_ref())
        } else {
            self.inner.show(rust, &q)
        };
        drawn.map_err(|e| ControllerError::new_err(e.to_string()))
    }

    /// The targets dropped in the page since the last call, as
    /// `{"stage/task": position}` (world, m; the last drop of each). The
    /// controller already follows them.
    fn targets<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        for (task, position) in self.dropped.drain(..) {
            out.set_item(task, PyArray1::from_slice(py, &position))?;
        }
        Ok(out)
    }
}
