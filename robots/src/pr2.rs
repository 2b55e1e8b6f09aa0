//! The PR2 shipped with qpstack: base, torso and both 7-DOF arms.

use crate::urdf::{parse_urdf, UrdfError, UrdfOptions};
use qpstack_core::KinematicTree;

/// The project's own PR2 URDF (written from the PR2's kinematic facts).
pub const PR2_URDF: &str = include_str!("../pr2/pr2.urdf");

/// The left and right end-effector (tool) frames.
pub const PR2_GRIPPERS: [&str; 2] = ["l_gripper_tool_frame", "r_gripper_tool_frame"];

/// The torso frame `F_t` of the paper.
pub const PR2_TORSO: &str = "torso_lift_link";

/// The torso height used by the paper reproduction (m), inside the soft limits.
pub const PR2_TORSO_HEIGHT: f64 = 0.2;

/// The PR2 with its mobile base: 18 variables `base_x, base_y, base_yaw,
/// torso_lift_joint`, then the left and the right arm (7 each), in that order.
pub fn pr2() -> Result<KinematicTree, UrdfError> {
    pr2_with(&UrdfOptions {
        mobile_base: true,
        locked: Vec::new(),
    })
}

/// The shipped PR2 with other options (e.g. the torso locked for the 17-DOF model).
pub fn pr2_with(options: &UrdfOptions) -> Result<KinematicTree, UrdfError> {
    parse_urdf(PR2_URDF, "shipped pr2.urdf", options)
}
