//! What a physics engine needs of a spec's robot and world, beside the
//! controller: the robot's URDF (its masses and inertias, which the
//! kinematics do not read), whether it stands on qpstack's planar base, and
//! the collision bodies of the robot and of the world, as the spec resolves
//! them. The MuJoCo loop of the Python package builds its model from this.

use crate::build::{collision_bodies, robot};
use crate::load::{LoadedSpec, SpecError};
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
    /// The world's bodies: their names (if any), whether they move on their
    /// own (a `motion`), and the bodies, posed in the world at the start.
    pub world_bodies: Vec<(Option<String>, bool, Body)>,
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
        let world_bodies = loaded
            .spec
            .collision
            .world
            .iter()
            .zip(world)
            .map(|(spec, body)| (spec.name.clone(), spec.motion.is_some(), body))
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
