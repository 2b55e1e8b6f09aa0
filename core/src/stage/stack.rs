//! A stack: stages solved in order (Algorithm 1), each by its own backend;
//! what an earlier stage solved is a known velocity to the later ones.

use super::{Stage, StageError, StageResult};
use crate::qp::QpSolver;
use crate::task::Context;
use nalgebra::DVector;

/// A solved stack.
#[derive(Debug, Clone, PartialEq)]
pub struct StackResult {
    /// The velocity command over the world's columns: for each column, the
    /// mean of what the stages that solved it gave (0 where none did).
    pub velocities: DVector<f64>,
    /// Each stage's result, in order.
    pub stages: Vec<StageResult>,
    /// The largest difference `‖v_i − v_j‖` between two stages' velocities
    /// of the columns both solved; `None` when no column is solved twice.
    pub disagreement: Option<f64>,
}

impl StackResult {
    /// An empty result, to be written by [`Stack::solve_into`].
    pub fn empty() -> Self {
        Self {
            velocities: DVector::zeros(0),
            stages: Vec::new(),
            disagreement: None,
        }
    }
}

/// Stages run in order; see the module docs.
#[derive(Default)]
pub struct Stack {
    stages: Vec<Stage>,
    solvers: Vec<Box<dyn QpSolver>>,
    /// Per world column, the sum and number of the stages' velocities.
    sum: Vec<f64>,
    count: Vec<usize>,
}

impl Stack {
    /// An empty stack.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `stage`, solved by `solver`, after the stages already there.
    pub fn push(&mut self, stage: Stage, solver: Box<dyn QpSolver>) {
        self.stages.push(stage);
        self.solvers.push(solver);
    }

    /// The stages.
    pub fn stages(&self) -> &[Stage] {
        &self.stages
    }

    /// Mutable access to the stages.
    pub fn stages_mut(&mut self) -> &mut [Stage] {
        &mut self.stages
    }

    /// The backend's name (of the first stage; `None` for an empty stack).
    pub fn solver_name(&self) -> Option<&'static str> {
        self.solvers.first().map(|s| s.name())
    }

    /// Gives every stage a new backend from `make` (each starts cold); on
    /// an error the stack keeps its backends.
    pub fn set_solvers<E>(
        &mut self,
        mut make: impl FnMut() -> Result<Box<dyn QpSolver>, E>,
    ) -> Result<(), E> {
        let fresh = self
            .solvers
            .iter()
            .map(|_| make())
            .collect::<Result<Vec<_>, E>>()?;
        self.solvers = fresh;
        Ok(())
    }

    /// The command sent at the previous tick (world width), from which each
    /// stage's acceleration limits are measured; `None` for zero (the first
    /// tick, or after a failed tick when the robot was stopped).
    pub fn set_previous_command(&mut self, command: Option<&DVector<f64>>) {
        for stage in &mut self.stages {
            stage.set_previous_command(command);
        }
    }

    /// Solves every stage; each sees the velocities earlier stages solved
    /// (into a fresh result: [`solve_into`](Self::solve_into)).
    pub fn solve(&mut self, ctx: &Context) -> Result<StackResult, StageError> {
        let mut out = StackResult::empty();
        self.solve_into(ctx, &mut out)?;
        Ok(out)
    }

    /// Solves every stage into `out`, reusing its storage (with in-place
    /// backends a steady-state call allocates nothing); each stage sees the
    /// velocities earlier stages solved. On an error `out` is partly written.
    pub fn solve_into(&mut self, ctx: &Context, out: &mut StackResult) -> Result<(), StageError> {
        let width = ctx.world.width();
        let known = &mut out.velocities;
        if known.len() != width {
            *known = DVector::zeros(width);
        }
        known.as_mut_slice().fill(0.0);
        self.sum.clear();
        self.sum.resize(width, 0.0);
        self.count.clear();
        self.count.resize(width, 0);
        out.stages.truncate(self.stages.len());
        while out.stages.len() < self.stages.len() {
            out.stages.push(StageResult::empty());
        }
        for ((stage, solver), r) in self
            .stages
            .iter_mut()
            .zip(&mut self.solvers)
            .zip(&mut out.stages)
        {
            stage.solve_into(ctx, known, solver.as_mut(), r)?;
            for (&c, &v) in r.columns.iter().zip(r.velocities.iter()) {
                self.sum[c] += v;
                self.count[c] += 1;
                known[c] = self.sum[c] / self.count[c] as f64;
            }
        }
        let stages = &out.stages;
        let mut disagreement: Option<f64> = None;
        for (i, a) in stages.iter().enumerate() {
            for b in &stages[i + 1..] {
                let mut shared = false;
                let mut d2 = 0.0;
                for (c, va) in a.columns.iter().zip(a.velocities.iter()) {
                    if let Some(j) = b.columns.iter().position(|cb| cb == c) {
                        shared = true;
                        d2 += (va - b.velocities[j]).powi(2);
                    }
                }
                if shared {
                    disagreement = Some(disagreement.unwrap_or(0.0).max(d2.sqrt()));
                }
            }
        }
        out.disagreement = disagreement;
        Ok(())
    }
}
