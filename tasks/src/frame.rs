//! Frame tracking: a frame's pose, position or orientation follows a target
//! that moves along a [`Trajectory`] (its velocity fed forward as `∂γ/∂t`,
//! Sec. IV-D.2), or is another frame of the world. A program moves the
//! target between ticks with [`Task::set_target`].
//!
//! Rows, in the reference frame's axes: position `p − p*`, orientation the
//! vector part `ε` of the quaternion of `R*ᵀR`, with the exact gradient
//! `ε̇ = ½(ηI − S(ε)) R*ᵀ (ω − ω*)` (the propagation of (2)).

use crate::buffer::JacobianBuffer;
use crate::trajectory::Trajectory;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6xX, Vector6};
use qpstack_core::spatial::{Pose, Twist};
use qpstack_core::task::{orientation_error, Context, Task, TaskError};
use qpstack_core::tree::LinkId;
use qpstack_core::world::{Frame, World};
use std::ops::Range;

/// Which rows of the pose error a task keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// Position then orientation (6 rows).
    Pose,
    /// Position (3 rows).
    Position,
    /// Orientation (3 rows).
    Orientation,
}

impl Part {
    /// The rows of the 6-row error this part keeps.
    pub fn rows(self) -> Range<usize> {
        match self {
            Part::Pose => 0..6,
            Part::Position => 0..3,
            Part::Orientation => 3..6,
        }
    }
}

/// What a tracked frame follows.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A pose that follows a trajectory in the reference frame (fixed,
    /// constant twist, waypoints, circle); its velocity is fed forward.
    Trajectory(Trajectory),
    /// Another frame of the world (its motion enters the gradient).
    Frame(Frame),
}

/// The 6-row error of `actual` against `desired` and the orientation map `E`.
pub(crate) fn pose_error(actual: &Pose, desired: &Pose) -> (Vector6<f64>, Matrix3<f64>) {
    let (eps, e) = orientation_error(&actual.rotation, &desired.rotation);
    let mut value = Vector6::zeros();
    value
        .fixed_rows_mut::<3>(0)
        .copy_from(&(actual.translation - desired.translation));
    value.fixed_rows_mut::<3>(3).copy_from(&eps);
    (value, e)
}

/// Writes the rows `part` of `∂γ/∂t = −[v*; E ω*]` into `out`, for a target
/// moving with the twist `velocity = [v*; ω*]` (reference axes).
pub(crate) fn write_time_derivative(
    part: Part,
    e: &Matrix3<f64>,
    velocity: &Twist,
    out: &mut DVector<f64>,
) {
    let mut d = Vector6::zeros();
    d.fixed_rows_mut::<3>(0)
        .copy_from(&(-velocity.fixed_rows::<3>(0)));
    d.fixed_rows_mut::<3>(3)
        .copy_from(&(-(e * velocity.fixed_rows::<3>(3))));
    write_value(part, &d, out);
}

/// Writes the rows `part` of `[J_lin; E J_ang]` into `out`.
pub(crate) fn write_gradient(
    part: Part,
    j: &Matrix6xX<f64>,
    e: &Matrix3<f64>,
    out: &mut DMatrix<f64>,
) {
    for c in 0..j.ncols() {
        let ang = e * j.fixed_view::<3, 1>(3, c);
        for (o, r) in part.rows().enumerate() {
            out[(o, c)] = if r < 3 { j[(r, c)] } else { ang[r - 3] };
        }
    }
}

/// Writes the rows `part` of a 6-row error into `out`.
pub(crate) fn write_value(part: Part, value: &Vector6<f64>, out: &mut DVector<f64>) {
    for (o, r) in part.rows().enumerate() {
        out[o] = value[r];
    }
}

/// `γ` = pose error of `frame` against `target`, both in `reference`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTracking {
    frame: Frame,
    reference: LinkId,
    target: Target,
    part: Part,
    /// A target set by [`Task::set_target`], taken up at the next update.
    pending: Option<(Pose, Twist)>,
    /// The trajectory it was made with, which [`Task::release_target`]
    /// returns to.
    planned: Option<Trajectory>,
    /// The frame's Jacobian and the target frame's.
    jacobian: JacobianBuffer,
    target_jacobian: JacobianBuffer,
}

impl FrameTracking {
    /// `frame` follows `target`, rows `part`, in `reference`'s coordinates.
    pub fn new(frame: Frame, reference: LinkId, target: Target, part: Part) -> Self {
        let planned = match &target {
            Target::Trajectory(t) => Some(t.clone()),
            Target::Frame(_) => None,
        };
        Self {
            frame,
            reference,
            target,
            part,
            pending: None,
            planned,
            jacobian: JacobianBuffer::default(),
            target_jacobian: JacobianBuffer::default(),
        }
    }

    fn target_pose(&self, world: &World, t: f64) -> Result<(Pose, Twist), TaskError> {
        match &self.target {
            Target::Frame(f) => Ok((world.pose(f, self.reference)?, Twist::zeros())),
            Target::Trajectory(trajectory) => Ok(trajectory.at(t)),
        }
    }

    /// The 6-row error, its orientation map `E` and the target's twist.
    fn error(&self, ctx: &Context) -> Result<(Vector6<f64>, Matrix3<f64>, Twist), TaskError> {
        let actual = ctx.world.pose(&self.frame, self.reference)?;
        let (desired, velocity) = self.target_pose(ctx.world, ctx.inputs.time)?;
        let (error, e) = pose_error(&actual, &desired);
        Ok((error, e, velocity))
    }

    /// `∂γ/∂x` from the orientation map `e`: the frame's Jacobian, less the
    /// target frame's when the target is a frame.
    fn write_jacobian(
        &self,
        ctx: &Context,
        e: &Matrix3<f64>,
        out: &mut DMatrix<f64>,
    ) -> Result<(), TaskError> {
        self.jacobian.with(ctx, &self.frame, self.reference, |j| {
            if let Target::Frame(f) = &self.target {
                self.target_jacobian.with(ctx, f, self.reference, |jt| {
                    for (a, b) in j.as_mut_slice().iter_mut().zip(jt.as_slice()) {
                        *a -= b;
                    }
                })?;
            }
            write_gradient(self.part, j, e, out);
            Ok::<_, TaskError>(())
        })?
    }
}

impl Task for FrameTracking {
    fn update(&mut self, ctx: &Context) -> Result<(), TaskError> {
        if let Some((start, velocity)) = self.pending.take() {
            let from = ctx.inputs.time;
            self.target = Target::Trajectory(Trajectory::Constant {
                start,
                velocity,
                from,
            });
        }
        Ok(())
    }

    /// Following another frame, the relation is taken anew: the target's
    /// offset on its link, or else the frame's own, so the error is zero now.
    fn restart(&mut self, ctx: &Context) -> Result<(), TaskError> {
        let Target::Frame(target) = &mut self.target else {
            return Ok(());
        };
        let world = ctx.world;
        let root = world.state.tree().root();
        let frame = world.pose(&self.frame, root)?;
        if let Frame::Link { link, offset } = target {
            *offset = world.state.relative_pose(root, *link).inverse() * frame;
        } else if let Frame::Link { link, offset } = &mut self.frame {
            *offset =
                world.state.relative_pose(root, *link).inverse() * world.pose(target, root)?;
        }
        Ok(())
    }

    fn set_target(&mut self, pose: &Pose, twist: &Twist) -> Result<(), TaskError> {
        if matches!(self.target, Target::Frame(_)) {
            return Err(TaskError::NoTarget);
        }
        Trajectory::validate_pose(pose).map_err(|e| TaskError::Invalid(e.to_string()))?;
        if twist.iter().any(|v| !v.is_finite()) {
            return Err(TaskError::Invalid(format!(
                "the target's twist must be 6 finite numbers, got {:?}",
                twist.as_slice()
            )));
        }
        self.pending = Some((*pose, *twist));
        Ok(())
    }

    fn target(&self, world: &World, time: f64) -> Option<(LinkId, Pose)> {
        let pose = match &self.pending {
            Some((pose, _)) => *pose,
            None => self.target_pose(world, time).ok()?.0,
        };
        Some((self.reference, pose))
    }

    fn release_target(&mut self) -> Result<(), TaskError> {
        let planned = self.planned.clone().ok_or(TaskError::NoTarget)?;
        self.pending = None;
        self.target = Target::Trajectory(planned);
        Ok(())
    }

    fn dim(&self) -> usize {
        self.part.rows().len()
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let (error, _, _) = self.error(ctx)?;
        write_value(self.part, &error, out);
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let (_, e, _) = self.error(ctx)?;
        self.write_jacobian(ctx, &e, out)
    }

    fn time_derivative(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let (_, e, velocity) = self.error(ctx)?;
        write_time_derivative(self.part, &e, &velocity, out);
        Ok(())
    }

    /// The three from one pose, target and error.
    fn evaluate(
        &self,
        ctx: &Context,
        value: &mut DVector<f64>,
        gradient: &mut DMatrix<f64>,
        time_derivative: &mut DVector<f64>,
    ) -> Result<(), TaskError> {
        let (error, e, velocity) = self.error(ctx)?;
        write_value(self.part, &error, value);
        self.write_jacobian(ctx, &e, gradient)?;
        write_time_derivative(self.part, &e, &velocity, time_derivative);
        Ok(())
    }
}
