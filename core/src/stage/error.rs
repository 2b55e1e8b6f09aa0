//! [`StageError`]: what went wrong in a stage, naming the stage and task.

use super::LARGEST_ENTRY;
use crate::qp::{QpError, SolveError};
use crate::task::TaskError;
use thiserror::Error;

/// What went wrong in a stage.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StageError {
    /// A task or objective failed to evaluate.
    #[error("stage `{stage}`, `{task}`: {source}")]
    Task {
        /// The stage.
        stage: String,
        /// The task or objective.
        task: String,
        /// Why.
        source: TaskError,
    },
    /// A task produced NaN or infinity.
    #[error("stage `{stage}`, task `{task}`: its {what} is not finite")]
    NonFinite {
        /// The stage.
        stage: String,
        /// The task.
        task: String,
        /// Value, gradient or time derivative.
        what: &'static str,
    },
    /// A task produced a number so large that the level's cost (its
    /// squares, times the weights) would overflow.
    #[error(
        "stage `{stage}`, task `{task}`: its {what} has an entry of {value:e}, beyond the \
         {LARGEST_ENTRY:e} a task may give (its square would overflow the QP)"
    )]
    TooLarge {
        /// The stage.
        stage: String,
        /// The task.
        task: String,
        /// Value, gradient or time derivative.
        what: &'static str,
        /// The entry.
        value: f64,
    },
    /// A desired value of the wrong length or not finite.
    #[error("task `{task}`: desired value must be {expected} finite numbers, got {found}")]
    Desired {
        /// The task.
        task: String,
        /// Its dimension.
        expected: usize,
        /// What was given: how many numbers, or which is not finite.
        found: String,
    },
    /// No constraint of the stage has this name.
    #[error("stage `{stage}` has no task `{task}`")]
    NoTask {
        /// The stage.
        stage: String,
        /// The name asked for.
        task: String,
    },
    /// Acceleration limits of the wrong length, negative or NaN, or a
    /// period that is not a positive number.
    #[error("stage `{stage}`: {reason}")]
    Acceleration {
        /// The stage.
        stage: String,
        /// What is wrong.
        reason: String,
    },
    /// A damping that is negative, NaN or infinite.
    #[error("stage `{stage}`: the damping must be a finite number ≥ 0, got {damping}")]
    Damping {
        /// The stage.
        stage: String,
        /// What was given.
        damping: f64,
    },
    /// A variable listed twice, or a virtual chain that does not exist.
    #[error("stage `{stage}`: {reason}")]
    Layout {
        /// The stage.
        stage: String,
        /// What is wrong.
        reason: String,
    },
    /// The assembled QP is malformed (a bug in a task's numbers).
    #[error("stage `{stage}`: {source}")]
    Qp {
        /// The stage.
        stage: String,
        /// Why.
        source: QpError,
    },
    /// The backend failed; the error carries the QP.
    #[error("stage `{stage}`, level {level}: {source}")]
    Solve {
        /// The stage.
        stage: String,
        /// The priority level being solved.
        level: usize,
        /// The backend's error.
        source: SolveError,
    },
}
