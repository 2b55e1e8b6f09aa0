//! The coordination constraint (8): each gripper follows the virtual
//! chain's end frame, `J_i q̇_i = J_tv χ̇`, in the torso frame.
//!
//! Rigid-body consistent (velocities of one point, not of two frames'
//! origins on a turning body, which differ by `ω × (p₂ − p₁)`): the frame that
//! follows the VKC is `F_v` carried by the gripper (the grasp offset taken
//! when the task is made), so both sides are velocities of the same point.
//! The VKC's `χ̇` is a known velocity in the second stage and moves to the
//! right-hand side; with gain `k > 0` the rule also corrects drift.

use crate::frame::{FrameTracking, Part, Target};
use qpstack_core::task::TaskError;
use qpstack_core::tree::LinkId;
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::world::{ChainId, Frame, World};

/// `F_v` of Sec. II-B (the grippers' midpoint, orientation `R_be1 R_½`) as
/// carried by each gripper: `[e₁ · g_{e₁v}, e₂ · g_{e₂v}]` at the current state.
pub fn carried_midpoints(world: &World, e1: LinkId, e2: LinkId) -> [Frame; 2] {
    let root = world.state.tree().root();
    let p1 = world.state.relative_pose(root, e1);
    let p2 = world.state.relative_pose(root, e2);
    let (v, _) = virtual_end_effector(&p1, &p2, None);
    [
        Frame::Link {
            link: e1,
            offset: p1.inverse() * v,
        },
        Frame::Link {
            link: e2,
            offset: p2.inverse() * v,
        },
    ]
}

/// (8) for one gripper: the gripper-carried copy of the VKC's current end
/// frame follows that end frame, in the chain's attach frame.
pub fn coordination(
    world: &World,
    gripper: LinkId,
    chain: ChainId,
) -> Result<FrameTracking, TaskError> {
    let c = world.chain(chain)?;
    let tip = Frame::VirtualTip { chain };
    let offset =
        world.state.relative_pose(c.attach, gripper).inverse() * world.pose(&tip, c.attach)?;
    Ok(FrameTracking::new(
        Frame::Link {
            link: gripper,
            offset,
        },
        c.attach,
        Target::Frame(tip),
        Part::Pose,
    ))
}
