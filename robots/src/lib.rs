//! # qpstack-robots
//!
//! URDF loading into [`qpstack_core::KinematicTree`] ([`urdf`]) and the robot
//! models shipped with qpstack, loadable by name ([`by_name`]):
//! - [`mod@pr2`]: the PR2 (mobile base, torso and both 7-DOF arms; 18 variables);
//! - [`mod@ur5e`]: the Universal Robots UR5e (a fixed-base 6-DOF arm; 6 variables).
//!
//! Both come with conservative collision capsules ([`mod@collision`]); a
//! URDF's own `<collision>` primitives are read by [`urdf_collision`].
//! [`synthetic`] writes serial chains of any length, for scaling benchmarks.
//!
//! Each shipped robot has its own default options ([`default_options`]): the
//! PR2 comes with its mobile base, the UR5e without one.
#![deny(missing_docs)]

pub mod collision;
pub mod pr2;
pub mod synthetic;
pub mod ur5e;
pub mod urdf;
pub mod urdf_collision;
#[cfg(feature = "meshes")]
pub mod visual;

pub use collision::{pr2_collision_bodies, ur5e_collision_bodies};
pub use pr2::{pr2, pr2_with, PR2_GRIPPERS, PR2_TORSO, PR2_TORSO_HEIGHT, PR2_URDF};
pub use ur5e::{ur5e, ur5e_options, ur5e_with, UR5E_JOINTS, UR5E_TOOL, UR5E_URDF};
pub use urdf::{load_urdf, parse_urdf, UrdfError, UrdfOptions};
pub use urdf_collision::{load_urdf_collision, parse_urdf_collision, UrdfCollision};
#[cfg(feature = "meshes")]
pub use visual::{load_urdf_visuals, UrdfVisuals, VisualMesh};

use qpstack_core::KinematicTree;

/// Names of the shipped robots.
pub const SHIPPED: &[&str] = &["pr2", "ur5e"];

/// The options [`by_name`] loads a shipped robot with: `pr2` with its mobile
/// base, `ur5e` on a fixed base; nothing locked.
pub fn default_options(name: &str) -> Result<UrdfOptions, UrdfError> {
    match name {
        "pr2" => Ok(UrdfOptions {
            mobile_base: true,
            locked: Vec::new(),
        }),
        "ur5e" => Ok(ur5e_options()),
        other => Err(unknown(other)),
    }
}

/// A shipped robot by name, with its default options ([`default_options`]):
/// `pr2` gives 18 variables (mobile base included), `ur5e` gives 6 (fixed base).
pub fn by_name(name: &str) -> Result<KinematicTree, UrdfError> {
    by_name_with(name, &default_options(name)?)
}

/// A shipped robot by name, with these options (which replace its defaults:
/// `mobile_base: true` puts even the UR5e on a planar base).
pub fn by_name_with(name: &str, options: &UrdfOptions) -> Result<KinematicTree, UrdfError> {
    match name {
        "pr2" => pr2_with(options),
        "ur5e" => ur5e_with(options),
        other => Err(unknown(other)),
    }
}

fn unknown(name: &str) -> UrdfError {
    UrdfError::UnknownRobot {
        name: name.to_string(),
        shipped: SHIPPED.join(", "),
    }
}
