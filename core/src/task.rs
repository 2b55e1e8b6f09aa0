//! Task functions and objectives: the paper's triple — value `γ`, gradient
//! `∂γ/∂x` and time derivative `∂γ/∂t` (Sec. IV-D) — evaluated on a
//! [`World`] at one instant. The gradient always spans the world's whole
//! velocity vector `[q̇; χ̇…]`; a stage keeps its own columns and moves the
//! rest, multiplied by what earlier stages solved, to the right-hand side.
//!
//! # Writing a task
//!
//! A task implements its dimension, value and gradient; the time derivative
//! defaults to zero, the relation it is held to to `=` and its desired value
//! to zero. A stage asks for all three at once ([`Task::evaluate`]): a task
//! whose three share one evaluation (a pose and its error, the proximities
//! of its pairs) overrides that to compute it once. Its name is given where
//! it is used, by the [`Constraint`](crate::stage::Constraint) that holds
//! it. This one keeps a joint at a set angle:
//!
//! ```
//! use nalgebra::{DMatrix, DVector};
//! use qpstack_core::task::{Context, Task, TaskError};
//!
//! /// `γ = q_j`: the value of one joint.
//! struct JointValue(usize);
//!
//! impl Task for JointValue {
//!     fn dim(&self) -> usize { 1 }
//!     fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
//!         out[0] = ctx.world.state.q()[self.0];
//!         Ok(())
//!     }
//!     fn gradient(&self, _ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
//!         out[(0, self.0)] = 1.0; // `out` arrives zeroed, one column per velocity
//!         Ok(())
//!     }
//! }
//!
//! # use qpstack_core::{tree::{JointKind, JointSpec, KinematicTree}, spatial::Pose,
//! #     state::KinematicState, world::World, task::Inputs, fd};
//! # use std::sync::Arc;
//! # let links = ["base".to_string(), "tip".to_string()];
//! # let j = JointSpec::new("j", JointKind::Revolute, "base", "tip", Pose::identity(), nalgebra::Vector3::z());
//! # let tree = Arc::new(KinematicTree::new(&links, vec![j]).unwrap());
//! let world = World::new(KinematicState::new(tree, &[0.3]).unwrap(), vec![]).unwrap();
//! let mut task = JointValue(0);
//! let worst = fd::check_task(&mut task, &world, &Inputs::at(0.0), fd::FdSettings::default()).unwrap();
//! assert!(worst < 1e-9);
//! ```

use crate::constraint::Relation;
use crate::error::KinematicsError;
use crate::spatial::{skew, Pose, Twist, Wrench};
use crate::tree::LinkId;
use crate::world::World;
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, UnitQuaternion, Vector3};
use thiserror::Error;

/// What the controller is told at a tick besides the joint positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Time `t` in seconds.
    pub time: f64,
    /// The measured external wrench `h = [f; τ]`; each task that uses it
    /// states the frame it is expressed in (the admittance law: `F_v`).
    pub wrench: Wrench,
}

impl Inputs {
    /// Time `time` and no wrench.
    pub fn at(time: f64) -> Self {
        Self {
            time,
            wrench: Wrench::zeros(),
        }
    }
}

/// Everything a task sees at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// Robot and virtual-chain states.
    pub world: &'a World,
    /// Time and sensor inputs.
    pub inputs: &'a Inputs,
}

/// Why a task or objective could not be evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TaskError {
    /// A kinematics error (unknown frame, NaN state, …).
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A task parameter or input that makes no sense; says which and why.
    #[error("{0}")]
    Invalid(String),
    /// [`Task::set_target`] on a task that follows no target.
    #[error("this task has no target to set")]
    NoTarget,
}

/// A task function `γ(x, t)` of dimension [`dim`](Task::dim). Object safe:
/// stages hold `Box<dyn Task>`.
pub trait Task: Send {
    /// The number of rows of `γ`.
    fn dim(&self) -> usize;
    /// The relation `⋈` the task is meant to be held to (an obstacle is a
    /// keep-out: `≥`). Default: `=`.
    fn relation(&self) -> Relation {
        Relation::Equal
    }
    /// Writes the desired value `γ_d` it is meant to be held to into `out`
    /// (length `dim`, zeroed on entry; an obstacle's `r²`). Default: zero.
    fn desired(&self, _out: &mut DVector<f64>) {}
    /// Sets the target a tracking task follows: `pose` at the next tick,
    /// moving on with `twist = [v; ω]` (origin velocity and angular
    /// velocity in the task's reference axes), fed forward as `∂γ/∂t`.
    /// Default: [`TaskError::NoTarget`].
    fn set_target(&mut self, _pose: &Pose, _twist: &Twist) -> Result<(), TaskError> {
        Err(TaskError::NoTarget)
    }
    /// The target a tracking task follows at `time`: its reference link
    /// and the target's pose in it (a target set since the last tick
    /// included). Default: none.
    fn target(&self, _world: &World, _time: f64) -> Option<(LinkId, Pose)> {
        None
    }
    /// Returns a tracking task that was given a target by
    /// [`set_target`](Self::set_target) to the trajectory it was made with,
    /// from the next tick on. Default: [`TaskError::NoTarget`].
    fn release_target(&mut self) -> Result<(), TaskError> {
        Err(TaskError::NoTarget)
    }
    /// Called when a program switches the task on: a task that holds a
    /// relation as it was when made (a grasp's closed loop, a gripper's
    /// place on the virtual chain) takes it as it is now. Default: nothing.
    fn restart(&mut self, _ctx: &Context) -> Result<(), TaskError> {
        Ok(())
    }
    /// Called once per tick before evaluation, for tasks that keep state
    /// (a grasp offset taken at the start, a reference restarted at the
    /// current pose). Default: nothing.
    fn update(&mut self, _ctx: &Context) -> Result<(), TaskError> {
        Ok(())
    }
    /// Writes `γ` into `out` (length `dim`).
    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError>;
    /// Writes `∂γ/∂x` into `out` (`dim` × world width, zeroed on entry).
    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError>;
    /// `Some((column, sign))` when row `row` is the velocity damper of one
    /// variable's position limit, held `≤`: its gradient is `sign` (±1) at
    /// world column `column` and zero elsewhere, and `γ − γ_d` is minus the
    /// distance to the limit. A stage with acceleration limits makes such
    /// rows braking-consistent (`stage::acceleration`, (A2)). Default: none.
    fn limit_row(&self, _row: usize) -> Option<(usize, f64)> {
        None
    }
    /// Writes `∂γ/∂t` into `out` (length `dim`, zeroed on entry). Default: zero.
    fn time_derivative(&self, _ctx: &Context, _out: &mut DVector<f64>) -> Result<(), TaskError> {
        Ok(())
    }
    /// Writes `γ`, `∂γ/∂x` and `∂γ/∂t` at once, into buffers as
    /// [`value`](Task::value), [`gradient`](Task::gradient) and
    /// [`time_derivative`](Task::time_derivative) get them: what a stage
    /// calls each tick. A task whose three share one evaluation (a pose and
    /// its error) overrides it to compute that once, writing what the three
    /// write ([`fd::check_task`](crate::fd::check_task) checks that).
    /// Default: the three in turn.
    fn evaluate(
        &self,
        ctx: &Context,
        value: &mut DVector<f64>,
        gradient: &mut DMatrix<f64>,
        time_derivative: &mut DVector<f64>,
    ) -> Result<(), TaskError> {
        self.value(ctx, value)?;
        self.gradient(ctx, gradient)?;
        self.time_derivative(ctx, time_derivative)
    }
}

/// A cost term `½ vᵀHv + gᵀv` over the world's velocity vector `v`; `H` must be
/// symmetric positive semidefinite (a stage's level QPs are refreshed in
/// place without an eigenvalue check: a non-convex `H` is caught, if at all,
/// only by the backend).
pub trait Objective: Send {
    /// A name for reports.
    fn name(&self) -> &str;
    /// Adds this objective's `H` and `g` to `hessian` and `linear`.
    fn accumulate(
        &self,
        ctx: &Context,
        hessian: &mut DMatrix<f64>,
        linear: &mut DVector<f64>,
    ) -> Result<(), TaskError>;
}

/// The orientation error of `actual` against `desired`: the vector part `ε`
/// of the unit quaternion of `R_desiredᵀ R_actual` (on `η ≥ 0`), and the map
/// `E = ½(ηI − S(ε)) R_desiredᵀ` with `ε̇ = E (ω_actual − ω_desired)` for
/// angular velocities in the common reference axes (the propagation used in (2)).
pub fn orientation_error(
    actual: &Rotation3<f64>,
    desired: &Rotation3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let mut q = UnitQuaternion::from_rotation_matrix(&(desired.inverse() * actual)).into_inner();
    if q.w < 0.0 {
        q = -q;
    }
    let eps = q.imag();
    let e = (Matrix3::identity() * q.w - skew(&eps)) * 0.5 * desired.matrix().transpose();
    (eps, e)
}
