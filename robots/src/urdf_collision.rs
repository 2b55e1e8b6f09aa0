//! A URDF's `<collision>` elements as collision [`Body`]s, each in its
//! link's frame at the element's `<origin>`:
//! - `<sphere radius>` → a sphere;
//! - `<cylinder radius length>` → a capsule along the cylinder's `z` axis,
//!   its segment the cylinder's length (`±length/2`), its radius the
//!   cylinder's: it covers the cylinder, with half-balls past each end;
//! - `<capsule radius length>` (the urdf-rs extension) → the same capsule;
//! - `<box size>` → a box of half that size;
//! - `<mesh>` → skipped (no convex primitive to read), and listed in
//!   [`UrdfCollision::skipped`] so a caller can say so.

use crate::urdf::UrdfError;
use nalgebra::Vector3;
use qpstack_core::collision::{Body, Shape};
use qpstack_core::{KinematicTree, Pose};
use std::path::Path;

/// The bodies read from a URDF and the elements left out.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfCollision {
    /// One body per primitive `<collision>`, in file order.
    pub bodies: Vec<Body>,
    /// `link: what` of each element skipped (meshes).
    pub skipped: Vec<String>,
}

/// The `<collision>` primitives of the URDF file at `path`, on `tree`'s links.
pub fn load_urdf_collision(path: &Path, tree: &KinematicTree) -> Result<UrdfCollision, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_urdf_collision(&text, &path.display().to_string(), tree)
}

/// The `<collision>` primitives of URDF text (`origin` names it in errors),
/// on `tree`'s links. A link missing from `tree` or a degenerate shape (a
/// radius, length or size ≤ 0) is an error naming the link.
pub fn parse_urdf_collision(
    text: &str,
    origin: &str,
    tree: &KinematicTree,
) -> Result<UrdfCollision, UrdfError> {
    use urdf_rs::Geometry;
    let robot = crate::urdf::read_urdf(text, origin)?;
    let mut out = UrdfCollision {
        bodies: Vec::new(),
        skipped: Vec::new(),
    };
    for link in &robot.links {
        for c in &link.collision {
            let capsule = |radius: f64, length: f64| Shape::Capsule {
                a: Vector3::new(0.0, 0.0, -length / 2.0),
                b: Vector3::new(0.0, 0.0, length / 2.0),
                radius,
            };
            let shape = match &c.geometry {
                Geometry::Sphere { radius } => Shape::Sphere {
                    centre: Vector3::zeros(),
                    radius: *radius,
                },
                Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                    capsule(*radius, *length)
                }
                Geometry::Box { size } => Shape::Box {
                    half_extents: Vector3::from(**size) / 2.0,
                },
                Geometry::Mesh { filename, .. } => {
                    out.skipped
                        .push(format!("{}: mesh `{filename}`", link.name));
                    continue;
                }
            };
            let invalid = |message: String| UrdfError::Parse {
                origin: origin.to_string(),
                message: format!("link `{}`, <collision>: {message}", link.name),
            };
            let id = tree.link(&link.name).map_err(|e| invalid(e.to_string()))?;
            let offset = Pose::from_xyz_rpy(*c.origin.xyz, *c.origin.rpy);
            let body = Body::new(tree, id, offset, shape).map_err(|e| invalid(e.to_string()))?;
            out.bodies.push(body);
        }
    }
    Ok(out)
}
