//! `qpstack.robot_description`: a spec's robot and world as a physics
//! engine needs them (the Rust `description::describe`), as plain Python
//! data for `qpstack.mujoco`.

use crate::{override_strings, spec_error, SpecSource};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use qpstack_core::collision::{Body, Shape};
use qpstack_core::Pose;
use qpstack_specs::description::describe;
use qpstack_specs::load::load_spec;
use serde_json::{json, Value};

/// A pose as its 4×4 homogeneous matrix, rows.
fn matrix(pose: &Pose) -> Value {
    let m = pose.to_homogeneous();
    Value::from(
        (0..4)
            .map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<f64>>())
            .collect::<Vec<_>>(),
    )
}

/// A shape as `{"sphere": {...}}`, `{"capsule": {...}}` or `{"box": {...}}`.
fn shape(s: &Shape) -> Value {
    let v = |x: &nalgebra::Vector3<f64>| json!([x.x, x.y, x.z]);
    match s {
        Shape::Sphere { centre, radius } => {
            json!({"sphere": {"centre": v(centre), "radius": radius}})
        }
        Shape::Capsule { a, b, radius } => {
            json!({"capsule": {"a": v(a), "b": v(b), "radius": radius}})
        }
        Shape::Box { half_extents } => json!({"box": {"half_extents": v(half_extents)}}),
    }
}

fn body(b: &Body) -> serde_json::Map<String, Value> {
    let mut m = serde_json::Map::new();
    m.insert("pose".into(), matrix(&b.offset));
    m.insert("shape".into(), shape(&b.shape));
    m
}

/// The spec's robot and world for a physics engine, as a dict: `urdf` (the
/// robot's URDF text), `joints` (the controller's `q` order), `mobile_base`
/// (whether it stands on qpstack's planar base, which the URDF lacks),
/// `locked` ({joint: value}), `robot_bodies` (each `link`, `pose` in the
/// link's frame, `shape`) and `world_bodies` (each `name` or None, `moving`,
/// `kept_out` (a collision task keeps the robot out of it), `pose` in the
/// world at the start, `shape`); a shape is `{"sphere":
/// {"centre", "radius"}}`, `{"capsule": {"a", "b", "radius"}}` or `{"box":
/// {"half_extents"}}`, in metres. `spec`: a RON file (with `overrides`) or
/// a dict. Raises SpecError.
#[pyfunction]
#[pyo3(signature = (spec, overrides = None))]
pub fn robot_description<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    overrides: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let overrides = override_strings(overrides)?;
    let from_file;
    let loaded = match SpecSource::new(py, spec, &overrides)? {
        SpecSource::File(path) => {
            from_file = load_spec(&path, &overrides).map_err(|e| spec_error(py, &e))?;
            from_file
        }
        SpecSource::Dict(loaded) => *loaded,
    };
    let d = describe(&loaded).map_err(|e| spec_error(py, &e))?;
    let tree = &d.tree;
    let robot_bodies: Vec<Value> = d
        .robot_bodies
        .iter()
        .map(|b| {
            let mut m = body(b);
            m.insert("link".into(), Value::from(tree.link_name(b.link)));
            Value::Object(m)
        })
        .collect();
    let world_bodies: Vec<Value> = d
        .world_bodies
        .iter()
        .map(|w| {
            let mut m = body(&w.body);
            m.insert("name".into(), json!(w.name));
            m.insert("moving".into(), json!(w.moving));
            m.insert("kept_out".into(), json!(w.kept_out));
            Value::Object(m)
        })
        .collect();
    let out = json!({
        "urdf": d.urdf,
        "joints": tree.variable_names(),
        "mobile_base": d.mobile_base,
        "locked": d.locked.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "robot_bodies": robot_bodies,
        "world_bodies": world_bodies,
    });
    pythonize::pythonize(py, &out).map_err(|e| PyValueError::new_err(e.to_string()))
}
