//! What a tick gives back ([`Tick`]), the handle of a task, and why a tick
//! or a change between ticks failed.

use crate::program::ProgramError;
use nalgebra::DVector;
use qpstack_core::stage::{StackResult, StageError, TaskReport};
use qpstack_core::{KinematicsError, TaskError};
use qpstack_solvers::BackendError;
use std::time::Duration;
use thiserror::Error;

/// Why a tick, or a change between ticks, failed. After a failed tick the
/// command to send is [`Controller::stop_command`](super::Controller::stop_command).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    /// The measured positions are NaN or of the wrong length.
    #[error("bad joint positions: {0}")]
    Positions(KinematicsError),
    /// The wrench is NaN or infinite.
    #[error("the measured wrench is not finite")]
    Wrench,
    /// The time is not a finite number.
    #[error("time {0} s is not a finite number")]
    NonFiniteTime(f64),
    /// The time does not go forward.
    #[error("time {time} s is not after the previous tick's {previous} s")]
    Time {
        /// This tick's time.
        time: f64,
        /// The previous tick's.
        previous: f64,
    },
    /// A stage failed (its solver, or a task).
    #[error(transparent)]
    Stage(#[from] StageError),
    /// No task has this name, or it names several (give `stage/task`).
    #[error("{0}")]
    UnknownTask(String),
    /// No named world body has this name, or its pose was refused.
    #[error("{0}")]
    UnknownBody(String),
    /// The task refused the target (a NaN, a non-rotation, a task without a target).
    #[error("task `{task}`: {source}")]
    Target {
        /// The task, as `stage/task`.
        task: String,
        /// Why.
        source: TaskError,
    },
    /// The backend is not built into this program.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// The program refused a request, or failed (a phase timed out).
    #[error(transparent)]
    Program(#[from] ProgramError),
}

/// A task of the controller, found once by name ([`Controller::target`](super::Controller::target)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TaskHandle {
    pub(super) stage: usize,
    pub(super) constraint: usize,
}

/// One tick's result. [`Controller::step_into`](super::Controller::step_into) rewrites one in place (no
/// allocation once the first tick has sized it); [`Controller::step`](super::Controller::step)
/// returns a fresh one.
#[derive(Debug, Clone)]
pub struct Tick {
    /// The stack's solution (per-stage velocities and task reports).
    pub stack: StackResult,
    /// Time to update kinematics and virtual chains.
    pub kinematics_time: Duration,
    /// Time of the whole tick.
    pub tick_time: Duration,
    /// The index of the program's phase this tick ran (none without a program).
    pub phase: Option<usize>,
    pub(super) robot: std::ops::Range<usize>,
}

impl Default for Tick {
    /// An empty tick, to be filled by [`Controller::step_into`](super::Controller::step_into).
    fn default() -> Self {
        Self {
            stack: StackResult::empty(),
            kinematics_time: Duration::ZERO,
            tick_time: Duration::ZERO,
            phase: None,
            robot: 0..0,
        }
    }
}

impl Tick {
    /// The joint-velocity command `q̇` (robot variables, in `q` order).
    pub fn joint_velocities(&self) -> DVector<f64> {
        DVector::from_column_slice(self.joint_command())
    }

    /// The joint-velocity command `q̇` as a slice of the tick (no allocation).
    pub fn joint_command(&self) -> &[f64] {
        &self.stack.velocities.as_slice()[self.robot.clone()]
    }

    /// The report of the task `handle` names.
    pub fn report(&self, handle: TaskHandle) -> Option<&TaskReport> {
        self.stack
            .stages
            .get(handle.stage)?
            .tasks
            .get(handle.constraint)
    }
}
