//! The whole-body admittance law (4): the table frame moves with the body
//! twist `V^v = D⁻¹ h^v` (so `V_bv = Ad_{g_bv} D⁻¹ h^v` in the base frame).
//!
//! As a task it is "follow a moving target": each tick the target restarts
//! at the frame's current pose and moves with that twist, so `γ = 0` at the
//! tick, `∂γ/∂t = −[R v; E R ω]`, and with any gain the rule gives exactly
//! `J x = V_bv`. Which frame moves makes the formulation:
//! - (7): the end frame of the virtual chain (the extended chain's `C`);
//! - (6): `F_v` carried by the master gripper (its chain `B₁`);
//! - (5): `F_v` carried by each gripper, one task per arm (the naive one).
//!
//! `F_v` carried by a gripper keeps the two frames' velocities
//! rigid-body consistent: (5)–(8) equate velocities of frames on one rigid
//! body, which holds for the twist of one common point (`F_v`'s, carried by
//! each gripper), not for each frame's own origin velocity (those differ by
//! `ω × (p₂ − p₁)` whenever the table turns).

use crate::buffer::JacobianBuffer;
use crate::frame::{pose_error, write_gradient, write_time_derivative, write_value, Part};
use nalgebra::{DMatrix, DVector, Matrix3, Vector6};
use qpstack_core::spatial::{Pose, Twist};
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::tree::LinkId;
use qpstack_core::world::Frame;

/// The admittance task; see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct Admittance {
    frame: Frame,
    reference: LinkId,
    damping: Vector6<f64>,
    start: Option<(Pose, f64)>,
    jacobian: JacobianBuffer,
}

impl Admittance {
    /// `frame` (in `reference`, the base frame `F_b`) follows `D⁻¹ h^v` with
    /// the diagonal damping `D = diag(damping)`, each entry finite and > 0
    /// (N·s/m for forces, N·m·s/rad for torques). The wrench is the
    /// context's, expressed in `frame`.
    pub fn new(frame: Frame, reference: LinkId, damping: [f64; 6]) -> Result<Self, TaskError> {
        if let Some(d) = damping.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
            return Err(TaskError::Invalid(format!(
                "every damping entry must be a finite number > 0, got {d}"
            )));
        }
        Ok(Self {
            frame,
            reference,
            damping: Vector6::from_row_slice(&damping),
            start: None,
            jacobian: JacobianBuffer::default(),
        })
    }

    /// The body twist `V^v = D⁻¹ h^v` for wrench `h`.
    pub fn twist(&self, wrench: &Vector6<f64>) -> Twist {
        wrench.component_div(&self.damping)
    }

    /// The target pose and its velocity `[R v; R ω]` at time `t`.
    fn target(&self, ctx: &Context) -> Result<(Pose, Twist), TaskError> {
        let (g0, t0) = self
            .start
            .ok_or_else(|| TaskError::Invalid("evaluated before its first update".into()))?;
        let v = self.twist(&ctx.inputs.wrench);
        let g = g0 * Pose::exp(&(v * (ctx.inputs.time - t0)));
        let r = g.rotation;
        let mut vel = Twist::zeros();
        vel.fixed_rows_mut::<3>(0)
            .copy_from(&(r * v.fixed_rows::<3>(0)));
        vel.fixed_rows_mut::<3>(3)
            .copy_from(&(r * v.fixed_rows::<3>(3)));
        Ok((g, vel))
    }

    /// The 6-row error against the target, its orientation map `E` and the
    /// target's velocity.
    fn error(&self, ctx: &Context) -> Result<(Vector6<f64>, Matrix3<f64>, Twist), TaskError> {
        let actual = ctx.world.pose(&self.frame, self.reference)?;
        let (target, velocity) = self.target(ctx)?;
        let (error, e) = pose_error(&actual, &target);
        Ok((error, e, velocity))
    }

    /// `∂γ/∂x`: the frame's Jacobian with the orientation rows mapped by `e`.
    fn write_jacobian(
        &self,
        ctx: &Context,
        e: &Matrix3<f64>,
        out: &mut DMatrix<f64>,
    ) -> Result<(), TaskError> {
        self.jacobian.with(ctx, &self.frame, self.reference, |j| {
            write_gradient(Part::Pose, j, e, out)
        })
    }
}

impl Task for Admittance {
    fn dim(&self) -> usize {
        6
    }

    fn update(&mut self, ctx: &Context) -> Result<(), TaskError> {
        if ctx.inputs.wrench.iter().any(|v| !v.is_finite()) {
            return Err(TaskError::Invalid(
                "the measured wrench is not finite".into(),
            ));
        }
        self.start = Some((
            ctx.world.pose(&self.frame, self.reference)?,
            ctx.inputs.time,
        ));
        Ok(())
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let (error, _, _) = self.error(ctx)?;
        write_value(Part::Pose, &error, out);
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let (_, e, _) = self.error(ctx)?;
        self.write_jacobian(ctx, &e, out)
    }

    fn time_derivative(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let (_, e, velocity) = self.error(ctx)?;
        write_time_derivative(Part::Pose, &e, &velocity, out);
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
        write_value(Part::Pose, &error, value);
        self.write_jacobian(ctx, &e, gradient)?;
        write_time_derivative(Part::Pose, &e, &velocity, time_derivative);
        Ok(())
    }
}
