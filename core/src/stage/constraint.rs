//! [`Constraint`]: a named task under a rule at a priority level, how far
//! a program has switched it on, and which names a stage or task may have.

use super::StageError;
use crate::constraint::ConstraintRule;
use crate::task::Task;
use nalgebra::DVector;

/// A task held to a rule at a priority level, under the name its reports,
/// time series and summaries use.
pub struct Constraint {
    /// The name (unique within a stage).
    pub name: String,
    /// The task function.
    pub task: Box<dyn Task>,
    /// Relation, gain, margin, slack weight, feed-forward.
    pub rule: ConstraintRule,
    /// The desired value `γ_d` (length `task.dim()`).
    pub desired: DVector<f64>,
    /// Priority level: 0 is the highest.
    pub level: usize,
    /// How far a soft constraint is switched on, in `[0, 1]`:
    /// [`Stage::set_activation`](super::Stage::set_activation).
    pub(super) activation: f64,
}

impl Constraint {
    /// `task ⋈ γ_d` under `rule`, at level 0, with the task's own desired
    /// value ([`Task::desired`]).
    pub fn new(name: &str, task: Box<dyn Task>, rule: ConstraintRule) -> Self {
        let mut desired = DVector::zeros(task.dim());
        task.desired(&mut desired);
        Self {
            name: name.to_string(),
            task,
            rule,
            desired,
            level: 0,
            activation: 1.0,
        }
    }

    /// The same constraint with desired value `desired`.
    pub fn with_desired(mut self, desired: DVector<f64>) -> Result<Self, StageError> {
        let found = if desired.len() != self.task.dim() {
            Some(desired.len().to_string())
        } else {
            desired
                .iter()
                .find(|v| !v.is_finite())
                .map(|v| format!("{v} among them"))
        };
        if let Some(found) = found {
            return Err(StageError::Desired {
                task: self.name.clone(),
                expected: self.task.dim(),
                found,
            });
        }
        self.desired = desired;
        Ok(self)
    }

    /// The same constraint at priority `level` (0 is the highest).
    pub fn at_level(mut self, level: usize) -> Self {
        self.level = level;
        self
    }

    /// How far it is switched on ([`Stage::set_activation`](super::Stage::set_activation)).
    pub fn activation(&self) -> f64 {
        self.activation
    }
}

/// Why `name` cannot name a stage or a task, if it cannot: the recorded
/// columns are `stage/task/quantity`, so a `/` in a name would make two
/// tasks one column (`x/y` + `z` and `x` + `y/z`), and a control character
/// cannot be written into a figure or a CSV header.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        Err("a name cannot be empty".into())
    } else if name.contains('/') {
        Err(
            "`/` separates a stage from its tasks in the recorded columns: use another \
             character (`_`, `-`, `.`)"
                .into(),
        )
    } else if name.chars().any(char::is_control) {
        Err("a name cannot hold a control character".into())
    } else {
        Ok(())
    }
}
