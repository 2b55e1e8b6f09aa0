//! What a physics engine needs of a spec's robot and world, beside the
//! controller: the robot's URDF (its masses and inertias, which the
//! kinematics do not read), whether it stands on qpstack's planar base, and
//! the collision bodies of the robot and of the world, as the spec resolves
//! them. The MuJoCo loop of the Python package builds its model from this.

use crate::build::{collision_bodies, robot};
use crate::load::{LoadedSpec, SpecError};
use crate::spec::TaskKind;
use qpstack_core::collision::Body;
use qpstack_core::KinematicTree;
use qpstack_robots::{PR2_URDF, UR5E_URDF};

/// A spec's robot and world for a physics engine ([`describe`]).
#[derive(Debug, Clone)]
pub struct Description {
    /// The robot's URDF text: the shipped model's or the `urdf:` file's.
    pub urdf: String,
    /// The robot as the controller loads it (its variables, links and locked joints).
    pub tree: KinematicTree,
    /// Whether the robot stands on qpstack's planar base (`base_x`, `base_y`,
    /// `base_yaw`, which its URDF does not have).
    pub mobile_base: bool,
    /// The joints the spec locks, at their values (absent from the tree's variables).
    pub locked: Vec<(String, f64)>,
    /// The robot's collision bodies, each on a link.
    pub robot_bodies: Vec<Body>,
    /// The world's bodies, posed in the world at the start.
    pub world_bodies: Vec<WorldBody>,
}

/// One body fixed in (or moving through) the world.
#[derive(Debug, Clone)]
pub struct WorldBody {
    /// Its name, if it has one.
    pub name: Option<String>,
    /// Whether it moves on its own (a `motion`).
    pub moving: bool,
    /// Whether a `Collision` task keeps the robot out of it (one without
    /// `bodies`, or one that names it); the others are markers (a part to
    /// pick, a place), which the robot may reach.
    pub kept_out: bool,
    /// The body.
    pub body: Body,
}

/// The spec's robot and world as a physics engine needs them.
pub fn describe(loaded: &LoadedSpec) -> Result<Description, SpecError> {
    loaded.blame_overrides(|loaded| {
        let tree = robot(loaded)?;
        let r = &loaded.spec.robot;
        let (urdf, own_base) = match (r.model.as_deref(), &r.urdf) {
            (Some("pr2"), _) => (PR2_URDF.to_string(), true),
            (Some("ur5e"), _) => (UR5E_URDF.to_string(), false),
            (_, Some(u)) => {
                let path = loaded.resolve(u);
                let text = std::fs::read_to_string(&path).map_err(|e| {
                    loaded.error(
                        &format!("\"{u}\""),
                        format!("cannot read {}: {e}", path.display()),
                        None,
                    )
                })?;
                (text, false)
            }
            // `robot` refused every other case already.
            _ => return Err(loaded.error("robot", "the robot has no URDF".into(), None)),
        };
        let (robot_bodies, world) = collision_bodies(loaded, &tree)?;
        let kept_out = |name: Option<&String>| {
            let tasks = loaded.spec.stages.iter().flat_map(|s| &s.tasks);
            tasks.into_iter().any(|t| match &t.kind {
                TaskKind::Collision { bodies: None, .. } => true,
                TaskKind::Collision {
                    bodies: Some(named),
                    ..
                } => name.is_some_and(|n| named.contains(n)),
                _ => false,
            })
        };
        let world_bodies = loaded
            .spec
            .collision
            .world
            .iter()
            .zip(world)
            .map(|(spec, body)| WorldBody {
                name: spec.name.clone(),
                moving: spec.motion.is_some(),
                kept_out: kept_out(spec.name.as_ref()),
                body,
            })
            .collect();
        Ok(Description {
            urdf,
            mobile_base: r.mobile_base.unwrap_or(own_base),
            locked: r.locked.iter().map(|(k, v)| (k.clone(), *v)).collect(),
            tree,
            robot_bodies,
            world_bodies,
        })
    })
}
