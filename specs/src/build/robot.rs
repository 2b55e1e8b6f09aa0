//! The robot's kinematic tree (a shipped model or a URDF, its base and
//! locked joints) and the collision bodies of robot and world.

use crate::load::{LoadedSpec, SpecError};
use crate::resolve::link_in;
use crate::spec::*;
use nalgebra::Vector3;
use qpstack_core::spatial::Pose;
use qpstack_core::{Body, KinematicTree, Shape};
use qpstack_robots::{by_name_with, default_options, load_urdf, UrdfOptions, SHIPPED};

pub(crate) fn robot(loaded: &LoadedSpec) -> Result<KinematicTree, SpecError> {
    let r = &loaded.spec.robot;
    let locked = r.locked.iter().map(|(k, v)| (k.clone(), *v)).collect();
    let tree = match (&r.model, &r.urdf) {
        (Some(m), None) => default_options(m)
            .and_then(|own| {
                let options = UrdfOptions {
                    mobile_base: r.mobile_base.unwrap_or(own.mobile_base),
                    locked,
                };
                by_name_with(m, &options)
            })
            .map_err(|e| match e {
                qpstack_robots::UrdfError::UnknownRobot { .. } => {
                    loaded.unknown("robot", m, SHIPPED.iter().copied())
                }
                other => loaded.error("locked", other.to_string(), None),
            }),
        (None, Some(u)) => {
            let options = UrdfOptions {
                mobile_base: r.mobile_base.unwrap_or(false),
                locked,
            };
            load_urdf(&loaded.resolve(u), &options)
                .map_err(|e| loaded.error(&format!("\"{u}\""), e.to_string(), None))
        }
        _ => Err(loaded.error(
            "robot",
            "the robot needs exactly one of `model` and `urdf`".into(),
            Some("write `model: \"pr2\"` or `urdf: \"path/to/robot.urdf\"`".into()),
        )),
    }?;
    Ok(tree)
}

/// The spec's collision bodies: the robot's (the shipped set if asked for,
/// then `bodies`) and the world's.
pub(crate) fn collision_bodies(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
) -> Result<(Vec<Body>, Vec<Body>), SpecError> {
    let c = &loaded.spec.collision;
    let mut robot = Vec::new();
    if c.shipped {
        let model = loaded.spec.robot.model.as_deref().unwrap_or("");
        let shipped = match model {
            "pr2" => qpstack_robots::pr2_collision_bodies(tree),
            "ur5e" => qpstack_robots::ur5e_collision_bodies(tree),
            _ => {
                return Err(loaded.error(
                    "shipped:",
                    "`shipped: true` needs a shipped `model` (pr2, ur5e)".into(),
                    Some("list the robot's `bodies` instead".into()),
                ))
            }
        };
        robot = shipped.map_err(|e| loaded.error("shipped:", e.to_string(), None))?;
    }
    if c.from_urdf {
        let Some(urdf) = &loaded.spec.robot.urdf else {
            return Err(loaded.error(
                "from_urdf:",
                "`from_urdf: true` reads the `urdf:` robot's <collision> elements, and this robot is a shipped model (whose URDF has none)".into(),
                Some("write `shipped: true` for the model's capsules".into()),
            ));
        };
        let read = qpstack_robots::load_urdf_collision(&loaded.resolve(urdf), tree)
            .map_err(|e| loaded.error("from_urdf:", e.to_string(), None))?;
        // A link the spec gives bodies keeps only the spec's.
        let mut named = Vec::new();
        for b in &c.bodies {
            if let Some(l) = &b.link {
                named.push(link_in(loaded, tree, l)?);
            }
        }
        robot.extend(read.bodies.into_iter().filter(|b| !named.contains(&b.link)));
    }
    for b in &c.bodies {
        let link = b.link.as_ref().ok_or_else(|| {
            loaded.error(
                "bodies:",
                "a robot body needs its `link`".into(),
                Some("add `link: \"...\"`, or put the body under `world`".into()),
            )
        })?;
        let link = link_in(loaded, tree, link)?;
        let what = format!("body {} (on `{}`)", robot.len() + 1, tree.link_name(link));
        robot.push(body(loaded, tree, link, b, (&what, "bodies:"))?);
    }
    let mut world = Vec::new();
    for b in &c.world {
        if b.link.is_some() {
            return Err(loaded.error(
                "world:",
                "a world body is fixed in the world: it has no `link`".into(),
                Some("put it under `bodies`, or remove `link`".into()),
            ));
        }
        let what = format!("world body {}", world.len() + 1);
        world.push(body(loaded, tree, tree.root(), b, (&what, "world:"))?);
    }
    Ok((robot, world))
}

/// One body of the spec on `link`.
pub(super) fn body(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
    link: qpstack_core::LinkId,
    b: &BodySpec,
    (what, here): (&str, &str),
) -> Result<Body, SpecError> {
    let v = |x: &Xyz| Vector3::from(x.0);
    let shape = match (&b.sphere, &b.capsule, &b.cuboid) {
        (Some(s), None, None) => Shape::Sphere {
            centre: s.centre.as_ref().map_or_else(Vector3::zeros, v),
            radius: s.radius,
        },
        (None, Some(c), None) => Shape::Capsule {
            a: v(&c.a),
            b: v(&c.b),
            radius: c.radius,
        },
        (None, None, Some(x)) => Shape::Box {
            half_extents: v(&x.half_extents),
        },
        _ => {
            return Err(loaded.error(
                "collision:",
                "a body is one `sphere`, `capsule` or `box`".into(),
                Some("give each body exactly one shape".into()),
            ))
        }
    };
    let offset = Pose::from_xyz_rpy(
        b.position.map_or([0.0; 3], |p| p.0),
        b.rpy.map_or([0.0; 3], |r| r.0),
    );
    Body::new(tree, link, offset, shape)
        .map_err(|e| loaded.error(here, format!("collision {what}: {e}"), None))
}
