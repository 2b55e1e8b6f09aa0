//! Stages and stacks (Algorithm 1). A [`Stage`] is one QP over named
//! variables — joint groups and virtual chains, laid out in one decision
//! vector — built from constraints (a task with the rule of Sec. IV-D, a
//! name and a priority level) and objectives. A [`Stack`] runs stages in
//! order, each with its own backend; what an earlier stage solved is a known
//! velocity to later ones. Building a stage needs no backend: the solver is
//! handed to [`Stage::solve`] (the stack keeps one per stage).
//!
//! The concepts, one file each: [`linearise`] turns a constraint into rows
//! over the decision vector, [`acceleration`] bounds the change of the
//! command from the previous tick and makes position dampers
//! braking-consistent, [`level`] turns the rows of one priority level
//! into a QP (with the null space of the held equalities), [`report`] says
//! how each task came out, [`stack`] runs stages in order.
//!
//! The QP of a stage, for decision `x` and known velocities `k` (columns of
//! the world velocity vector outside the stage), per constraint row
//! `G_x x + G_k k ⋈ b` (the rule's bounds `b`):
//! - a hard row stays a row of `l ≤ Ax ≤ u`;
//! - a soft equality with weight `w` is the least-squares cost
//!   `w‖G_x x − b'‖²` (its slack `ν = b' − G_x x` needs no variable);
//! - a soft inequality gets one slack variable per row,
//!   `l' ≤ G_x x + ν ≤ u'`, with cost `w ν²`.
//!
//! Strict priorities: levels are solved lexicographically, highest (level
//! 0) first. Each level minimises only its own slacks; their optimal values
//! are then held (the rows become `G_x x ⋈ b' − ν*`) while lower levels are
//! optimised. Every level is damped ([`Stage::set_damping`]): its cost gains
//! `w_min λ² ‖x − x*‖²` (damped least squares per level, as in Escande,
//! Mansard and Wieber's hierarchical QP), so it has one answer, continuous
//! in the state, even where its tasks' gradients are singular or leave a
//! null space; lower levels hold that damped answer. The objectives join at the last level, or from a level set
//! with [`Stage::set_objective_level`] on (a level of its own below every
//! task makes the tasks strictly more important than the objectives).

use crate::qp::{QpProblem, QpSolution, QpSolver, QpStatus};
use crate::task::{Context, Objective, Task};
use crate::world::{Variables, World};
use nalgebra::{DMatrix, DVector};

pub mod acceleration;
mod constraint;
mod error;
pub mod level;
pub mod linearise;
mod null_space;
pub mod report;
pub mod stack;

pub use constraint::{check_name, Constraint};
pub use error::StageError;
pub use level::{Held, LevelQp, StageQp};
pub use linearise::Linearised;
pub use report::{StageResult, TaskReport};
pub use stack::{Stack, StackResult};

use acceleration::Acceleration;
use linearise::{ensure_len, linearise, Buffers};

/// The largest magnitude of a task's value, gradient or time derivative:
/// far beyond any physical task's, and small enough that the level's cost,
/// squares times weights, stays finite.
pub const LARGEST_ENTRY: f64 = 1e100;

/// The damping `λ²` of every priority level unless a stage sets its own
/// ([`Stage::set_damping`]): `λ = 0.01`, in the units of the level's
/// lightest task per unit velocity.
pub const DEFAULT_DAMPING: f64 = 1e-4;

/// One QP over named variables; see the module docs.
pub struct Stage {
    name: String,
    columns: Vec<usize>,
    constraints: Vec<Constraint>,
    objectives: Vec<Box<dyn Objective>>,
    bounds: Vec<(f64, f64)>,
    objective_level: Option<usize>,
    /// `λ²` of every level.
    damping: f64,
    /// Acceleration limits and the previous command (none by default).
    accel: Acceleration,
    /// The last tick's QP data, refreshed in place.
    built: StageQp,
    work: Workspace,
}

/// Buffers a stage reuses from tick to tick (world-width quantities).
#[derive(Default)]
struct Workspace {
    /// The constraints' world-width buffers.
    rows: Buffers,
    /// Objectives' Hessian and linear term over the world.
    h: DMatrix<f64>,
    g: DVector<f64>,
    /// The slacks the solved levels hold.
    held: Held,
    /// Each priority level's QP, rewritten every tick.
    levels: Vec<LevelQp>,
    /// How many of `levels` the last tick wrote.
    written: usize,
}

impl Stage {
    /// A stage over `variables` of `world`.
    pub fn new(name: &str, world: &World, variables: &[Variables]) -> Result<Self, StageError> {
        let layout = |reason: String| StageError::Layout {
            stage: name.to_string(),
            reason,
        };
        check_name(name).map_err(|reason| layout(format!("stage name: {reason}")))?;
        let mut columns = Vec::new();
        for v in variables {
            columns.extend(world.columns(v).map_err(|e| layout(e.to_string()))?);
        }
        let mut seen = std::collections::HashSet::with_capacity(columns.len());
        for c in &columns {
            if !seen.insert(*c) {
                return Err(layout(format!(
                    "variable `{}` is listed twice",
                    world.column_name(*c)
                )));
            }
        }
        if columns.is_empty() {
            return Err(layout("a stage needs at least one variable".into()));
        }
        let bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); columns.len()];
        Ok(Self {
            name: name.to_string(),
            columns,
            constraints: Vec::new(),
            objectives: Vec::new(),
            bounds,
            objective_level: None,
            damping: DEFAULT_DAMPING,
            accel: Acceleration::default(),
            built: StageQp::default(),
            work: Workspace::default(),
        })
    }

    /// The stage's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The world velocity columns of the decision vector, in order.
    pub fn columns(&self) -> &[usize] {
        &self.columns
    }

    /// The constraints.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// Where the constraint called `name` stands in [`constraints`](Self::constraints).
    pub fn constraint_index(&self, name: &str) -> Result<usize, StageError> {
        self.constraints
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| StageError::NoTask {
                stage: self.name.clone(),
                task: name.to_string(),
            })
    }

    /// The task of constraint `index`, to change its parameters between ticks.
    pub fn task_mut(&mut self, index: usize) -> Option<&mut dyn Task> {
        Some(self.constraints.get_mut(index)?.task.as_mut())
    }

    /// Switches soft constraint `index` on (1), off (0) or part-way
    /// (`activation` in `[0, 1]`) from the next build on. Part-way, its
    /// weight is scaled by `activation` at its own level and, held, it stays
    /// a cost of that weight at lower levels (not an exact equality), so
    /// every level moves continuously while it comes and goes. Off, it adds
    /// no rows, cost or held slack, and its level keeps the damping it has
    /// with the constraint on. A hard constraint is refused (it has no
    /// weight to scale).
    pub fn set_activation(&mut self, index: usize, activation: f64) -> Result<(), StageError> {
        let reason = if self.soft(index)?.is_none() {
            Some("it is hard: only a soft task (with a weight) can be switched".to_string())
        } else if !(0.0..=1.0).contains(&activation) {
            Some(format!(
                "the activation must be in [0, 1], got {activation}"
            ))
        } else {
            None
        };
        match reason {
            Some(reason) => Err(self.refused(index, reason)),
            None => {
                self.constraints[index].activation = activation;
                Ok(())
            }
        }
    }

    /// Sets soft constraint `index`'s slack weight (finite, > 0) from the next build on.
    pub fn set_weight(&mut self, index: usize, weight: f64) -> Result<(), StageError> {
        if self.soft(index)?.is_none() {
            return Err(self.refused(index, "it is hard: it has no weight".into()));
        }
        let c = &mut self.constraints[index];
        match c.rule.with_slack_weight(weight) {
            Ok(rule) => {
                c.rule = rule;
                Ok(())
            }
            Err(e) => Err(self.refused(index, e.to_string())),
        }
    }

    /// Sets constraint `index`'s gain `k` (finite, ≥ 0) from the next build on.
    pub fn set_gain(&mut self, index: usize, gain: f64) -> Result<(), StageError> {
        self.soft(index)?;
        let c = &mut self.constraints[index];
        match c.rule.with_gain(gain) {
            Ok(rule) => {
                c.rule = rule;
                Ok(())
            }
            Err(e) => Err(self.refused(index, e.to_string())),
        }
    }

    /// Constraint `index`'s slack weight (`None`: hard), or `NoTask`.
    /// Errors are made only when returned: a program tunes every tick.
    fn soft(&self, index: usize) -> Result<Option<f64>, StageError> {
        match self.constraints.get(index) {
            Some(c) => Ok(c.rule.slack_weight()),
            None => Err(StageError::NoTask {
                stage: self.name.clone(),
                task: format!("#{index}"),
            }),
        }
    }

    fn refused(&self, index: usize, reason: String) -> StageError {
        StageError::Layout {
            stage: self.name.clone(),
            reason: format!("task `{}`: {reason}", self.constraints[index].name),
        }
    }

    /// Adds a constraint; a second one of the same name is refused, and so
    /// is a name [`check_name`] refuses.
    pub fn add_constraint(&mut self, constraint: Constraint) -> Result<(), StageError> {
        check_name(&constraint.name).map_err(|reason| StageError::Layout {
            stage: self.name.clone(),
            reason: format!("task name `{}`: {reason}", constraint.name.escape_debug()),
        })?;
        if self.constraints.iter().any(|c| c.name == constraint.name) {
            return Err(StageError::Layout {
                stage: self.name.clone(),
                reason: format!("two tasks are called `{}`", constraint.name),
            });
        }
        self.constraints.push(constraint);
        Ok(())
    }

    /// Adds an objective.
    pub fn add_objective(&mut self, objective: Box<dyn Objective>) {
        self.objectives.push(objective);
    }

    /// Hard velocity bounds `|ẋ_i| ≤ scale · v_max,i` from the world's joint
    /// limits, for every decision variable.
    pub fn limit_velocities(&mut self, world: &World, scale: f64) {
        for (b, &c) in self.bounds.iter_mut().zip(&self.columns) {
            let v = world.limits(c).velocity * scale;
            *b = (-v, v);
        }
    }

    /// The velocity bounds of the decision variables, in column order.
    pub fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    /// Hard acceleration limits `max` (one per decision variable, in column
    /// order; each > 0, `∞` for none) at control period `period` (s): each tick the
    /// bounds are intersected with `q̇⁻ − a Δt ≤ q̇ ≤ q̇⁻ + a Δt` around the
    /// previous command ([`set_previous_command`](Self::set_previous_command)),
    /// and position dampers are made braking-consistent ([`acceleration`]).
    pub fn limit_accelerations(&mut self, max: &[f64], period: f64) -> Result<(), StageError> {
        let fail = |reason: String| StageError::Acceleration {
            stage: self.name.clone(),
            reason,
        };
        if max.len() != self.columns.len() {
            return Err(fail(format!(
                "{} acceleration limits for {} variables",
                max.len(),
                self.columns.len()
            )));
        }
        if let Some((j, a)) = max
            .iter()
            .enumerate()
            .find(|(_, a)| a.is_nan() || **a <= 0.0)
        {
            // As a spec's: 0 would freeze the variable's velocity for good
            // (a locked joint is written as one); ∞ is no limit.
            return Err(fail(format!(
                "the acceleration limit of variable {j} (in the stage's order) must be a number > 0 (∞ for none), got {a}"
            )));
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(fail(format!(
                "the control period must be a finite number > 0 s, got {period}"
            )));
        }
        self.accel = Acceleration::new(max, period);
        Ok(())
    }

    /// The acceleration limits (decision order) and the control period,
    /// if any variable has one.
    pub fn acceleration_limits(&self) -> Option<(&[f64], f64)> {
        self.accel.any().then(|| self.accel.limits())
    }

    /// The command sent at the previous tick (world width), from which the
    /// acceleration limits are measured; `None` when none was (the first
    /// tick, or a failed one after which the robot was stopped): zero.
    pub fn set_previous_command(&mut self, command: Option<&DVector<f64>>) {
        let previous = self.accel.previous_mut();
        for (p, &c) in previous.iter_mut().zip(&self.columns) {
            *p = command.and_then(|v| v.get(c).copied()).unwrap_or(0.0);
        }
    }

    /// Damps every priority level by `λ² = damping` ([`StageQp::qp_into`];
    /// default [`DEFAULT_DAMPING`]); 0 solves each level exactly, which
    /// leaves a level's answer free along its tasks' null space and
    /// unbounded near their singularities. Refused unless finite and ≥ 0.
    pub fn set_damping(&mut self, damping: f64) -> Result<(), StageError> {
        if !(damping.is_finite() && damping >= 0.0) {
            return Err(StageError::Damping {
                stage: self.name.clone(),
                damping,
            });
        }
        self.damping = damping;
        Ok(())
    }

    /// The damping `λ²` of every priority level.
    pub fn damping(&self) -> f64 {
        self.damping
    }

    /// The QP of each priority level solved at the last tick, highest first
    /// (a level left with no variable to choose is skipped): to inspect a
    /// level, dump it, or hand it to another backend.
    pub fn level_problems(&self) -> impl Iterator<Item = &QpProblem> {
        self.work
            .levels
            .iter()
            .take(self.work.written)
            .map(|l| &l.problem)
            .filter(|p| p.n() > 0)
    }

    /// Optimises the objectives from priority `level` on (default: only at
    /// the last level of the soft tasks).
    pub fn set_objective_level(&mut self, level: usize) {
        self.objective_level = Some(level);
    }

    /// Updates and evaluates every task and objective at `ctx`, with the
    /// velocities `known` (world width) of columns outside the stage.
    pub fn build(&mut self, ctx: &Context, known: &DVector<f64>) -> Result<StageQp, StageError> {
        self.refresh(ctx, known)?;
        Ok(self.built.clone())
    }

    /// [`build`](Self::build) into the stage's own [`StageQp`], reusing its
    /// storage and the per-task gradient buffers from the last tick.
    fn refresh(&mut self, ctx: &Context, known: &DVector<f64>) -> Result<(), StageError> {
        let width = ctx.world.width();
        let n = self.columns.len();
        let work = &mut self.work;
        work.rows.known(known, &self.columns);
        let stage = &self.name;
        let built = &mut self.built;
        built.bounds.clone_from(&self.bounds);
        let braking = self.accel.any();
        if braking {
            for (j, b) in built.bounds.iter_mut().enumerate() {
                *b = self.accel.reachable(j, *b);
            }
        }
        built.constraints.truncate(self.constraints.len());
        for (i, c) in self.constraints.iter_mut().enumerate() {
            if built.constraints.len() == i {
                built.constraints.push(Linearised::sized(c.task.dim(), n));
            }
            let lin = &mut built.constraints[i];
            linearise(c, ctx, &self.columns, &mut work.rows, i, lin, stage)?;
            if braking {
                acceleration::brake(c, &self.columns, &self.accel, &built.bounds, lin);
            }
        }
        if work.h.shape() != (width, width) {
            work.h = DMatrix::zeros(width, width);
        } else {
            work.h.as_mut_slice().fill(0.0);
        }
        ensure_len(&mut work.g, width);
        work.g.as_mut_slice().fill(0.0);
        for o in &self.objectives {
            o.accumulate(ctx, &mut work.h, &mut work.g)
                .map_err(|source| StageError::Task {
                    stage: stage.clone(),
                    task: o.name().to_string(),
                    source,
                })?;
        }
        if built.hessian.shape() != (n, n) {
            built.hessian = DMatrix::zeros(n, n);
        }
        ensure_len(&mut built.linear, n);
        let outside = work.rows.outside().as_slice();
        let h = work.h.as_slice();
        // Row `ci` of the column-major `H`: every width-th entry from ci.
        let h_row = |ci: usize| h[ci..].iter().step_by(width);
        // Column j of the stage's Hessian: the stage's rows of H's column cj.
        let columns = built.hessian.as_mut_slice().chunks_exact_mut(n.max(1));
        for (to, &cj) in columns.zip(&self.columns) {
            let from = &h[cj * width..(cj + 1) * width];
            for (t, &ci) in to.iter_mut().zip(&self.columns) {
                *t = from[ci];
            }
        }
        for (i, &ci) in self.columns.iter().enumerate() {
            let shift: f64 = h_row(ci).zip(outside).map(|(h, k)| h * k).sum();
            built.linear[i] = work.g[ci] + shift;
        }
        // As for the tasks: a non-finite `H` entry leaves `linear` non-finite.
        // The stage's rows of H, column after column.
        let rows_finite = |column: &[f64]| self.columns.iter().all(|&c| column[c].is_finite());
        if !(built.linear.as_slice().iter().all(|v| v.is_finite())
            && h.chunks_exact(width.max(1)).all(rows_finite))
        {
            return Err(StageError::NonFinite {
                stage: stage.clone(),
                task: "objectives".into(),
                what: "value",
            });
        }
        built.levels.clear();
        built.levels.extend(
            built
                .constraints
                .iter()
                .filter(|c| c.weight.is_some())
                .map(|c| c.level),
        );
        built.levels.extend(self.objective_level);
        built.levels.sort_unstable();
        built.levels.dedup();
        if built.levels.is_empty() {
            built.levels.push(0);
        }
        built.damping = self.damping;
        built.objective_level = self
            .objective_level
            .unwrap_or(built.levels[built.levels.len() - 1]);
        Ok(())
    }

    /// Builds and solves the stage (every priority level in turn) with
    /// `solver`, into a fresh result ([`solve_into`](Self::solve_into)).
    pub fn solve(
        &mut self,
        ctx: &Context,
        known: &DVector<f64>,
        solver: &mut dyn QpSolver,
    ) -> Result<StageResult, StageError> {
        let mut out = StageResult::empty();
        self.solve_into(ctx, known, solver, &mut out)?;
        Ok(out)
    }

    /// Builds and solves the stage (every priority level in turn) with
    /// `solver`, writing into `out` and reusing its storage, and each
    /// level's [`LevelQp`] kept by the stage: with a backend that solves in
    /// place (the dense one), a steady-state tick allocates nothing. On an
    /// error `out` is partly written.
    pub fn solve_into(
        &mut self,
        ctx: &Context,
        known: &DVector<f64>,
        solver: &mut dyn QpSolver,
        out: &mut StageResult,
    ) -> Result<(), StageError> {
        let started = std::time::Instant::now();
        self.refresh(ctx, known)?;
        let build_time = started.elapsed();
        let built = &self.built;
        let n = built.n();
        let held = &mut self.work.held;
        held.clear(built.constraints.len());
        if self.work.levels.len() < built.levels.len() {
            self.work
                .levels
                .resize_with(built.levels.len(), LevelQp::default);
        }
        let x = &mut out.velocities;
        ensure_len(x, n);
        x.as_mut_slice().fill(0.0);
        let mut solved = 0;
        let mut degraded = None;
        self.work.written = 0;
        for ((index, &level), level_qp) in
            built.levels.iter().enumerate().zip(&mut self.work.levels)
        {
            built
                .qp_into(index, held, x, level_qp)
                .map_err(|source| StageError::Qp {
                    stage: self.name.clone(),
                    source,
                })?;
            self.work.written = index + 1;
            if level_qp.problem.n() == 0 {
                // Higher levels pinned every variable: nothing left to choose.
                continue;
            }
            if out.solutions.len() == solved {
                out.solutions.push(QpSolution::default());
            }
            let solution = &mut out.solutions[solved];
            match solver.solve_into(&level_qp.problem, solution) {
                Ok(()) if solution.status == QpStatus::AlmostSolved => {
                    degraded.get_or_insert_with(|| {
                        format!("level {level}: {} only almost solved it", solver.name())
                    });
                }
                Ok(()) => {}
                // A lower level that fails keeps what the higher ones found:
                // their tasks hold, only the lower goals go unoptimised.
                Err(source) if index > 0 => {
                    degraded = Some(format!("level {level}: {source}"));
                    break;
                }
                Err(source) => {
                    return Err(StageError::Solve {
                        stage: self.name.clone(),
                        level,
                        source,
                    })
                }
            }
            level_qp.decision_into(&solution.x, x);
            for (i, c) in built.constraints.iter().enumerate() {
                if c.weight.is_some() && c.level == level && c.activation > 0.0 {
                    held.hold(i, c, x);
                }
            }
            solved += 1;
        }
        out.solutions.truncate(solved);
        out.tasks.truncate(built.constraints.len());
        while out.tasks.len() < built.constraints.len() {
            out.tasks.push(TaskReport::empty());
        }
        for (c, report) in built.constraints.iter().zip(&mut out.tasks) {
            report::report_into(c, x, report);
        }
        if out.name != self.name {
            out.name.clone_from(&self.name);
        }
        if out.columns != self.columns {
            out.columns.clone_from(&self.columns);
        }
        out.degraded = degraded;
        out.build_time = build_time;
        Ok(())
    }
}
