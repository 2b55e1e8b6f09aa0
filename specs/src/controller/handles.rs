//! What a robot program changes between ticks through a task's handle:
//! its target (set, read, moved, released back to its trajectory), its
//! weight and its gain. Each change is checked when asked for and refused
//! without effect; it takes hold at the next tick.

use super::{Controller, ControllerError, TaskHandle};
use nalgebra::Vector3;
use qpstack_core::spatial::{Pose, Twist};

impl Controller {
    /// The task called `name`: `stage/task`, or `task` alone when only one
    /// stage has a task of that name.
    pub fn target(&self, name: &str) -> Result<TaskHandle, ControllerError> {
        let stages = self.stack.stages();
        let (stage, task) = match name.split_once('/') {
            Some((s, t)) => (Some(s), t),
            None => (None, name),
        };
        let found: Vec<TaskHandle> = stages
            .iter()
            .enumerate()
            .filter(|(_, s)| stage.is_none_or(|n| s.name() == n))
            .filter_map(|(i, s)| {
                let constraint = s.constraint_index(task).ok()?;
                Some(TaskHandle {
                    stage: i,
                    constraint,
                })
            })
            .collect();
        match found[..] {
            [one] => Ok(one),
            [] => {
                let all: Vec<String> = stages
                    .iter()
                    .flat_map(|s| {
                        s.constraints()
                            .iter()
                            .map(move |c| format!("{}/{}", s.name(), c.name))
                    })
                    .collect();
                let closest =
                    qpstack_core::error::closest_names(name, all.iter().map(String::as_str));
                Err(ControllerError::UnknownTask(format!(
                    "no task `{name}`{}",
                    match closest.first() {
                        Some(c) => format!(": did you mean `{c}`?"),
                        None => format!(" (tasks: {})", all.join(", ")),
                    }
                )))
            }
            _ => Err(ControllerError::UnknownTask(format!(
                "several stages have a task `{name}`: write `stage/{name}`"
            ))),
        }
    }

    /// The `stage/task` name of `handle`.
    pub fn task_name(&self, handle: TaskHandle) -> String {
        let s = &self.stack.stages()[handle.stage];
        format!("{}/{}", s.name(), s.constraints()[handle.constraint].name)
    }

    /// Sets the target of task `handle`: `pose` at the next tick, moving on
    /// with `twist = [v; ω]` (origin velocity, angular velocity, in the
    /// task's reference axes), which is fed forward. A NaN, a non-rotation,
    /// or a task that follows no target is refused and changes nothing.
    pub fn set_target(
        &mut self,
        handle: TaskHandle,
        pose: &Pose,
        twist: &Twist,
    ) -> Result<(), ControllerError> {
        let name = self.task_name(handle);
        let task = self.stack.stages_mut()[handle.stage]
            .task_mut(handle.constraint)
            .ok_or_else(|| ControllerError::UnknownTask(name.clone()))?;
        task.set_target(pose, twist)
            .map_err(|source| ControllerError::Target { task: name, source })
    }

    /// Every task's handle, stage by stage, in the order of its constraints.
    pub fn tasks(&self) -> Vec<TaskHandle> {
        self.stack
            .stages()
            .iter()
            .enumerate()
            .flat_map(|(stage, s)| {
                (0..s.constraints().len()).map(move |constraint| TaskHandle { stage, constraint })
            })
            .collect()
    }

    /// The world pose of task `handle`'s target at the last tick's time
    /// (a target set since included); none for a task without a target.
    pub fn target_pose(&self, handle: TaskHandle) -> Option<Pose> {
        let c = self
            .stack
            .stages()
            .get(handle.stage)?
            .constraints()
            .get(handle.constraint)?;
        let (reference, pose) = c.task.target(&self.world, self.inputs.time)?;
        let root = self.world.state.tree().root();
        Some(self.world.state.relative_pose(root, reference) * pose)
    }

    /// Moves task `handle`'s target to `position` in the world, keeping its
    /// orientation, and holds it there (a zero twist) from the next tick:
    /// a target dragged by hand. Refused as [`set_target`](Self::set_target)
    /// refuses.
    pub fn move_target(
        &mut self,
        handle: TaskHandle,
        position: &Vector3<f64>,
    ) -> Result<(), ControllerError> {
        let name = self.task_name(handle);
        let c = &self.stack.stages()[handle.stage].constraints()[handle.constraint];
        let (reference, target) =
            c.task
                .target(&self.world, self.inputs.time)
                .ok_or(ControllerError::Target {
                    task: name,
                    source: qpstack_core::TaskError::NoTarget,
                })?;
        let root = self.world.state.tree().root();
        let to_world = self.world.state.relative_pose(root, reference);
        let moved = Pose::new((to_world * target).rotation, *position);
        self.set_target(handle, &(to_world.inverse() * moved), &Twist::zeros())
    }

    /// Returns task `handle` to the trajectory it was made with, after
    /// [`set_target`](Self::set_target) or [`move_target`](Self::move_target).
    pub fn release_target(&mut self, handle: TaskHandle) -> Result<(), ControllerError> {
        let name = self.task_name(handle);
        let task = self.stack.stages_mut()[handle.stage]
            .task_mut(handle.constraint)
            .ok_or_else(|| ControllerError::UnknownTask(name.clone()))?;
        task.release_target()
            .map_err(|source| ControllerError::Target { task: name, source })
    }

    /// Task `handle`'s weight (its slack weight); none for a hard task.
    pub fn weight(&self, handle: TaskHandle) -> Option<f64> {
        self.stack.stages()[handle.stage].constraints()[handle.constraint]
            .rule
            .slack_weight()
    }

    /// Task `handle`'s gain `k`.
    pub fn gain(&self, handle: TaskHandle) -> f64 {
        self.stack.stages()[handle.stage].constraints()[handle.constraint]
            .rule
            .gain()
    }

    /// Sets task `handle`'s weight from the next tick: a finite positive
    /// number, on a soft task; else refused, changing nothing.
    pub fn set_weight(&mut self, handle: TaskHandle, weight: f64) -> Result<(), ControllerError> {
        Ok(self.stack.stages_mut()[handle.stage].set_weight(handle.constraint, weight)?)
    }

    /// Sets task `handle`'s gain `k` from the next tick: finite and ≥ 0,
    /// else refused, changing nothing.
    pub fn set_gain(&mut self, handle: TaskHandle, gain: f64) -> Result<(), ControllerError> {
        Ok(self.stack.stages_mut()[handle.stage].set_gain(handle.constraint, gain)?)
    }
}
