//! The closed-loop constraints of a fixed grasp (Sec. III-A): the relative
//! orientation (2) and translation (3) of the grippers stay as they were
//! when the task was made, in the reference (torso) frame.

use crate::buffer::JacobianBuffer;
use crate::frame::{FrameTracking, Part, Target};
use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::spatial::{skew, Pose};
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::tree::LinkId;
use qpstack_core::world::{Frame, World};

/// (2): `Δε`, the vector part of the quaternion of `R_dᵀ R_e1ᵀ R_e2`, with
/// the propagation `ε̇ = ½(ηI − S(ε)) (R_e1 R_d)ᵀ (ω₂ − ω₁)` (the rotation-log
/// and quaternion forms of the relative orientation error agree to first order).
pub fn closed_loop_orientation(
    world: &World,
    e1: LinkId,
    e2: LinkId,
    reference: LinkId,
) -> FrameTracking {
    let relative = world.state.relative_pose(e1, e2);
    let offset = Pose::from_rotation(relative.rotation);
    FrameTracking::new(
        Frame::link(e2),
        reference,
        Target::Frame(Frame::Link { link: e1, offset }),
        Part::Orientation,
    )
}

/// (3), differentiated exactly (as printed, its `S(·)` term multiplies the
/// wrong Jacobian and `t_e1e2` reads `t₁ − t₂`; this is `R₁ᵀ(t₂ − t₁)`'s derivative):
/// `γ = R₁ᵀ(t₂ − t₁) − t_d` with
/// `∂γ/∂x = R₁ᵀ(J₂,lin − J₁,lin + S(t₂ − t₁) J₁,ang)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopTranslation {
    e1: LinkId,
    e2: LinkId,
    reference: LinkId,
    desired: Vector3<f64>,
    j1: JacobianBuffer,
    j2: JacobianBuffer,
}

impl ClosedLoopTranslation {
    /// Holds `e2`'s position in `e1` at its current value.
    pub fn new(world: &World, e1: LinkId, e2: LinkId, reference: LinkId) -> Self {
        Self {
            e1,
            e2,
            reference,
            desired: world.state.relative_pose(e1, e2).translation,
            j1: JacobianBuffer::default(),
            j2: JacobianBuffer::default(),
        }
    }

    /// `e1`'s and `e2`'s poses in the reference frame.
    fn poses(&self, ctx: &Context) -> (Pose, Pose) {
        let s = &ctx.world.state;
        (
            s.relative_pose(self.reference, self.e1),
            s.relative_pose(self.reference, self.e2),
        )
    }

    /// `γ = R₁ᵀ(p₂ − p₁) − p*` from the two poses.
    fn write_value(p1: &Pose, p2: &Pose, desired: &Vector3<f64>, out: &mut DVector<f64>) {
        let t = p1.rotation.inverse() * (p2.translation - p1.translation) - desired;
        out.copy_from(&t);
    }

    /// `∂γ/∂x = R₁ᵀ(J₂,v − J₁,v + S(p₂ − p₁) J₁,ω)` from the two poses.
    fn write_gradient(
        &self,
        ctx: &Context,
        (p1, p2): (&Pose, &Pose),
        out: &mut DMatrix<f64>,
    ) -> Result<(), TaskError> {
        let rt = p1.rotation.matrix().transpose();
        let s = skew(&(p2.translation - p1.translation));
        self.j1
            .with(ctx, &Frame::link(self.e1), self.reference, |j1| {
                self.j2
                    .with(ctx, &Frame::link(self.e2), self.reference, |j2| {
                        for c in 0..j1.ncols() {
                            let g = rt
                                * (j2.fixed_view::<3, 1>(0, c) - j1.fixed_view::<3, 1>(0, c)
                                    + s * j1.fixed_view::<3, 1>(3, c));
                            out.fixed_view_mut::<3, 1>(0, c).copy_from(&g);
                        }
                    })
            })?
    }
}

impl Task for ClosedLoopTranslation {
    fn dim(&self) -> usize {
        3
    }

    /// The grasp closes anew: `e2`'s position in `e1` held as it is now.
    fn restart(&mut self, ctx: &Context) -> Result<(), TaskError> {
        self.desired = ctx.world.state.relative_pose(self.e1, self.e2).translation;
        Ok(())
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let (p1, p2) = self.poses(ctx);
        Self::write_value(&p1, &p2, &self.desired, out);
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let (p1, p2) = self.poses(ctx);
        self.write_gradient(ctx, (&p1, &p2), out)
    }

    /// Value and gradient from one pair of poses (`∂γ/∂t = 0`).
    fn evaluate(
        &self,
        ctx: &Context,
        value: &mut DVector<f64>,
        gradient: &mut DMatrix<f64>,
        _time_derivative: &mut DVector<f64>,
    ) -> Result<(), TaskError> {
        let (p1, p2) = self.poses(ctx);
        Self::write_value(&p1, &p2, &self.desired, value);
        self.write_gradient(ctx, (&p1, &p2), gradient)
    }
}
