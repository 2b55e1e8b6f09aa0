//! # qpstack-robots
//!
//! URDF loading into [`qpstack_core::KinematicTree`] ([`urdf`]) and the robot
//! models shipped with qpstack ([`mod@pr2`]), loadable by name ([`by_name`]).
#![deny(missing_docs)]

pub mod pr2;
pub mod urdf;

pub use pr2::{pr2, pr2_with, PR2_GRIPPERS, PR2_TORSO, PR2_TORSO_HEIGHT};
pub use urdf::{load_urdf, parse_urdf, UrdfError, UrdfOptions};

use qpstack_core::KinematicTree;

/// Names of the shipped robots.
pub const SHIPPED: &[&str] = &["pr2"];

/// A shipped robot by name (with its mobile base where it has one).
pub fn by_name(name: &str) -> Result<KinematicTree, UrdfError> {
    by_name_with(
        name,
        &UrdfOptions {
            mobile_base: true,
            locked: Vec::new(),
        },
    )
}

/// A shipped robot by name, with these options.
pub fn by_name_with(name: &str, options: &UrdfOptions) -> Result<KinematicTree, UrdfError> {
    match name {
        "pr2" => pr2_with(options),
        other => Err(UrdfError::UnknownRobot {
            name: other.to_string(),
            shipped: SHIPPED.join(", "),
        }),
    }
}
