//! Stages and stacks (Algorithm 1). A [`Stage`] is one QP over named
//! variables — joint groups and virtual chains, laid out in one decision
//! vector — built from constraints (a task with the rule of Sec. IV-D and a
//! priority level) and objectives. A [`Stack`] runs stages in order; what an
//! earlier stage solved is a known velocity to later ones.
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
//! optimised, and the objectives join at the last level.

use crate::constraint::{ConstraintRule, Relation};
use crate::jacobian::JointGroup;
use crate::qp::{QpError, QpProblem, QpSolution, QpSolver, SolveError};
use crate::task::{Context, Objective, Task, TaskError};
use crate::world::World;
use nalgebra::{DMatrix, DVector};
use std::time::Duration;
use thiserror::Error;

/// A task held to a rule at a priority level.
pub struct Constraint {
    /// The task function.
    pub task: Box<dyn Task>,
    /// Relation, gain, margin, slack weight, feed-forward.
    pub rule: ConstraintRule,
    /// The desired value `γ_d` (length `task.dim()`).
    pub desired: DVector<f64>,
    /// Priority level: 0 is the highest.
    pub level: usize,
}

impl Constraint {
    /// `task ⋈ 0` under `rule`, at level 0.
    pub fn new(task: Box<dyn Task>, rule: ConstraintRule) -> Self {
        let desired = DVector::zeros(task.dim());
        Self {
            task,
            rule,
            desired,
            level: 0,
        }
    }

    /// The same constraint with desired value `desired`.
    pub fn with_desired(mut self, desired: DVector<f64>) -> Result<Self, StageError> {
        if desired.len() != self.task.dim() || desired.iter().any(|v| !v.is_finite()) {
            return Err(StageError::Desired {
                task: self.task.name().to_string(),
                expected: self.task.dim(),
                found: desired.len(),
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
}

/// The variables of a stage, one block at a time.
#[derive(Debug, Clone, PartialEq)]
pub enum Variables {
    /// A group of the robot's joints.
    Joints(JointGroup),
    /// All joints of the world's virtual chain with this index.
    Chain(usize),
}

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
    /// A desired value of the wrong length or not finite.
    #[error("task `{task}`: desired value must be {expected} finite numbers, got {found}")]
    Desired {
        /// The task.
        task: String,
        /// Its dimension.
        expected: usize,
        /// The length given.
        found: usize,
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

/// One constraint linearised at the current state: `lower ≤ G x ≤ upper`
/// over the stage's decision vector, known velocities already moved right.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearised {
    /// The task's name.
    pub name: String,
    /// `γ` at the current state.
    pub value: DVector<f64>,
    /// `γ_d`.
    pub desired: DVector<f64>,
    /// `G = ∂γ/∂x` restricted to the decision columns.
    pub gradient: DMatrix<f64>,
    /// Row lower bounds (`−∞` for none).
    pub lower: DVector<f64>,
    /// Row upper bounds (`+∞` for none).
    pub upper: DVector<f64>,
    /// The relation.
    pub relation: Relation,
    /// Slack weight (`None`: hard).
    pub weight: Option<f64>,
    /// Priority level.
    pub level: usize,
}

impl Linearised {
    fn is_equality(&self) -> bool {
        self.relation == Relation::Equal
    }

    /// The least slack `ν` with `lower ≤ G x + ν ≤ upper`.
    pub fn slack(&self, x: &DVector<f64>) -> DVector<f64> {
        let gx = &self.gradient * x;
        DVector::from_fn(gx.len(), |i, _| {
            if gx[i] < self.lower[i] {
                self.lower[i] - gx[i]
            } else if gx[i] > self.upper[i] {
                self.upper[i] - gx[i]
            } else {
                0.0
            }
        })
    }
}

/// A stage's QP data at one instant: inspect it, or turn a level into a
/// [`QpProblem`] with [`qp`](Self::qp).
#[derive(Debug, Clone, PartialEq)]
pub struct StageQp {
    /// The constraints, in the stage's order.
    pub constraints: Vec<Linearised>,
    /// Objectives' Hessian over the decision vector.
    pub hessian: DMatrix<f64>,
    /// Objectives' linear term over the decision vector.
    pub linear: DVector<f64>,
    /// Velocity bounds of the decision variables.
    pub bounds: Vec<(f64, f64)>,
    /// The priority levels present, highest first (`[0]` if none is soft).
    pub levels: Vec<usize>,
}

impl StageQp {
    /// Number of decision variables.
    pub fn n(&self) -> usize {
        self.linear.len()
    }

    /// The QP of level `levels[index]`: its own soft constraints as costs or
    /// slack rows, higher levels held at `held` slacks (one entry per
    /// constraint, `Some` for those already solved), hard rows and bounds
    /// always, objectives only at the last level. Variables: the decision
    /// vector, then one slack per soft inequality row of this level.
    pub fn qp(&self, index: usize, held: &[Option<DVector<f64>>]) -> Result<QpProblem, QpError> {
        let level = self.levels[index];
        let last = index + 1 == self.levels.len();
        let n = self.n();
        let own = |c: &Linearised| c.weight.is_some() && c.level == level;
        let slacks: usize = self
            .constraints
            .iter()
            .filter(|c| own(c) && !c.is_equality())
            .map(|c| c.value.len())
            .sum();
        let width = n + slacks;
        let mut p = DMatrix::zeros(width, width);
        let mut q = DVector::zeros(width);
        if last {
            p.view_mut((0, 0), (n, n)).copy_from(&self.hessian);
            q.rows_mut(0, n).copy_from(&self.linear);
        }
        let mut rows: Vec<(DVector<f64>, f64, f64)> = Vec::new();
        for (i, &(lo, hi)) in self.bounds.iter().enumerate() {
            let mut r = DVector::zeros(width);
            r[i] = 1.0;
            rows.push((r, lo, hi));
        }
        let mut slack_at = n;
        for (c, held) in self.constraints.iter().zip(held) {
            let (shift, with_slack) = match (c.weight, held) {
                (None, _) => (None, false),
                (Some(_), Some(nu)) => (Some(nu), false),
                (Some(w), None) if c.level == level => {
                    if c.is_equality() {
                        // w‖Gx − b‖² = ½xᵀ(2wGᵀG)x − 2w bᵀG x + const.
                        let g = &c.gradient;
                        let mut pv = p.view_mut((0, 0), (n, n));
                        pv += g.transpose() * g * (2.0 * w);
                        let mut qv = q.rows_mut(0, n);
                        qv -= g.transpose() * &c.lower * (2.0 * w);
                        continue;
                    }
                    (None, true)
                }
                _ => continue,
            };
            for r in 0..c.value.len() {
                let mut row = DVector::zeros(width);
                row.rows_mut(0, n).copy_from(&c.gradient.row(r).transpose());
                if with_slack {
                    row[slack_at] = 1.0;
                    p[(slack_at, slack_at)] = 2.0 * c.weight.unwrap_or(0.0);
                    slack_at += 1;
                }
                let s = shift.map_or(0.0, |nu| nu[r]);
                rows.push((row, c.lower[r] - s, c.upper[r] - s));
            }
        }
        let a = DMatrix::from_fn(rows.len(), width, |i, j| rows[i].0[j]);
        let l = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
        let u = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.2));
        QpProblem::new(p, q, a, l, u)
    }
}

/// One task's outcome in a solved stage (what Fig. 5 plots).
#[derive(Debug, Clone, PartialEq)]
pub struct TaskReport {
    /// The task's name.
    pub name: String,
    /// Its priority level.
    pub level: usize,
    /// `γ` at the state the stage was solved at.
    pub value: DVector<f64>,
    /// The slack `ν` the solution needs (zero for a satisfied constraint).
    pub slack: DVector<f64>,
    /// The score `‖w ν‖` (0 for a hard constraint).
    pub score: f64,
    /// How far `γ` is from satisfying `γ ⋈ γ_d` (0 when it does).
    pub residual: f64,
    /// Whether a row sits on its bound or needs slack.
    pub active: bool,
}

/// A solved stage.
#[derive(Debug, Clone, PartialEq)]
pub struct StageResult {
    /// The stage's name.
    pub name: String,
    /// The world velocity columns it solved.
    pub columns: Vec<usize>,
    /// Their velocities.
    pub velocities: DVector<f64>,
    /// Per constraint, in the stage's order.
    pub tasks: Vec<TaskReport>,
    /// The backend's answer per priority level.
    pub solutions: Vec<QpSolution>,
}

impl StageResult {
    /// Total solve time over the levels.
    pub fn solve_time(&self) -> Duration {
        self.solutions.iter().map(|s| s.solve_time).sum()
    }

    /// The report of task `name`.
    pub fn task(&self, name: &str) -> Option<&TaskReport> {
        self.tasks.iter().find(|t| t.name == name)
    }
}

/// One QP over named variables; see the module docs.
pub struct Stage {
    name: String,
    columns: Vec<usize>,
    constraints: Vec<Constraint>,
    objectives: Vec<Box<dyn Objective>>,
    bounds: Vec<(f64, f64)>,
    solver: Box<dyn QpSolver>,
}

impl Stage {
    /// A stage over `variables` of `world`, solved by `solver`.
    pub fn new(
        name: &str,
        world: &World,
        variables: &[Variables],
        solver: Box<dyn QpSolver>,
    ) -> Result<Self, StageError> {
        let layout = |reason: String| StageError::Layout {
            stage: name.to_string(),
            reason,
        };
        let mut columns = Vec::new();
        for v in variables {
            match v {
                Variables::Joints(g) => columns.extend_from_slice(g.variables()),
                Variables::Chain(k) => {
                    let chain = world
                        .chains()
                        .get(*k)
                        .ok_or_else(|| layout(format!("there is no virtual chain number {k}")))?;
                    let at = world.chain_offset(*k);
                    columns.extend(at..at + chain.chain.dof());
                }
            }
        }
        for (i, c) in columns.iter().enumerate() {
            if columns[..i].contains(c) {
                return Err(layout(format!(
                    "variable `{}` is listed twice",
                    world.column_name(*c)
                )));
            }
        }
        let bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); columns.len()];
        Ok(Self {
            name: name.to_string(),
            columns,
            constraints: Vec::new(),
            objectives: Vec::new(),
            bounds,
            solver,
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

    /// The backend's name.
    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    /// The constraints.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// Adds a constraint.
    pub fn add_constraint(&mut self, constraint: Constraint) {
        self.constraints.push(constraint);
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

    /// Replaces the backend (it starts cold).
    pub fn set_solver(&mut self, solver: Box<dyn QpSolver>) {
        self.solver = solver;
    }

    /// Updates and evaluates every task and objective at `ctx`, with the
    /// velocities `known` (world width) of columns outside the stage.
    pub fn build(&mut self, ctx: &Context, known: &DVector<f64>) -> Result<StageQp, StageError> {
        let width = ctx.world.width();
        let n = self.columns.len();
        let mut outside = known.clone();
        for &c in &self.columns {
            outside[c] = 0.0;
        }
        let stage = self.name.clone();
        let err = |task: &str, source: TaskError| StageError::Task {
            stage: stage.clone(),
            task: task.to_string(),
            source,
        };
        let non_finite = |task: &str, what| StageError::NonFinite {
            stage: stage.clone(),
            task: task.to_string(),
            what,
        };
        let mut constraints = Vec::with_capacity(self.constraints.len());
        for c in &mut self.constraints {
            let task = &mut c.task;
            let name = task.name().to_string();
            let dim = task.dim();
            task.update(ctx).map_err(|e| err(&name, e))?;
            let mut value = DVector::zeros(dim);
            task.value(ctx, &mut value).map_err(|e| err(&name, e))?;
            let mut full = DMatrix::zeros(dim, width);
            task.gradient(ctx, &mut full).map_err(|e| err(&name, e))?;
            let mut dt = DVector::zeros(dim);
            task.time_derivative(ctx, &mut dt)
                .map_err(|e| err(&name, e))?;
            for (what, ok) in [
                ("value", value.iter().all(|v| v.is_finite())),
                ("gradient", full.iter().all(|v| v.is_finite())),
                ("time derivative", dt.iter().all(|v| v.is_finite())),
            ] {
                if !ok {
                    return Err(non_finite(&name, what));
                }
            }
            let shift = &full * &outside;
            let mut lower = DVector::zeros(dim);
            let mut upper = DVector::zeros(dim);
            for r in 0..dim {
                let (lo, hi) = c.rule.bounds(value[r], c.desired[r], dt[r]);
                lower[r] = lo - shift[r];
                upper[r] = hi - shift[r];
            }
            let gradient = full.select_columns(&self.columns);
            constraints.push(Linearised {
                name,
                value,
                desired: c.desired.clone(),
                gradient,
                lower,
                upper,
                relation: c.rule.relation(),
                weight: c.rule.slack_weight(),
                level: c.level,
            });
        }
        let mut h = DMatrix::zeros(width, width);
        let mut g = DVector::zeros(width);
        for o in &self.objectives {
            o.accumulate(ctx, &mut h, &mut g)
                .map_err(|e| err(o.name(), e))?;
        }
        if !(h.iter().chain(g.iter()).all(|v| v.is_finite())) {
            return Err(non_finite("objectives", "value"));
        }
        let hessian = h.select_rows(&self.columns).select_columns(&self.columns);
        let linear = (g + &h * &outside).select_rows(&self.columns);
        let mut levels: Vec<usize> = constraints
            .iter()
            .filter(|c| c.weight.is_some())
            .map(|c| c.level)
            .collect();
        levels.sort_unstable();
        levels.dedup();
        if levels.is_empty() {
            levels.push(0);
        }
        debug_assert_eq!(hessian.nrows(), n);
        Ok(StageQp {
            constraints,
            hessian,
            linear,
            bounds: self.bounds.clone(),
            levels,
        })
    }

    /// Builds and solves the stage (every priority level in turn).
    pub fn solve(
        &mut self,
        ctx: &Context,
        known: &DVector<f64>,
    ) -> Result<StageResult, StageError> {
        let built = self.build(ctx, known)?;
        let n = built.n();
        let mut held: Vec<Option<DVector<f64>>> = vec![None; built.constraints.len()];
        let mut solutions = Vec::with_capacity(built.levels.len());
        let mut x = DVector::zeros(n);
        for (index, &level) in built.levels.iter().enumerate() {
            let qp = built.qp(index, &held).map_err(|source| StageError::Qp {
                stage: self.name.clone(),
                source,
            })?;
            let solution = self.solver.solve(&qp).map_err(|source| StageError::Solve {
                stage: self.name.clone(),
                level,
                source,
            })?;
            x = solution.x.rows(0, n).into_owned();
            for (c, h) in built.constraints.iter().zip(held.iter_mut()) {
                if c.weight.is_some() && c.level == level {
                    *h = Some(c.slack(&x));
                }
            }
            solutions.push(solution);
        }
        let tasks = built.constraints.iter().map(|c| report(c, &x)).collect();
        Ok(StageResult {
            name: self.name.clone(),
            columns: self.columns.clone(),
            velocities: x,
            tasks,
            solutions,
        })
    }
}

fn report(c: &Linearised, x: &DVector<f64>) -> TaskReport {
    let slack = c.slack(x);
    let gx = &c.gradient * x;
    let tol = |b: f64| 1e-7 * (1.0 + b.abs());
    let active = c.is_equality()
        || slack.iter().any(|v| *v != 0.0)
        || (0..gx.len()).any(|r| {
            (gx[r] - c.lower[r]).abs() <= tol(c.lower[r])
                || (gx[r] - c.upper[r]).abs() <= tol(c.upper[r])
        });
    let residual = (0..c.value.len())
        .map(|r| c.relation.violation(c.value[r], c.desired[r]).powi(2))
        .sum::<f64>()
        .sqrt();
    TaskReport {
        name: c.name.clone(),
        level: c.level,
        value: c.value.clone(),
        score: c.weight.map_or(0.0, |w| w * slack.norm()),
        slack,
        residual,
        active,
    }
}

/// A solved stack.
#[derive(Debug, Clone, PartialEq)]
pub struct StackResult {
    /// The velocity command over the world's columns: for each column, the
    /// mean of what the stages that solved it gave (0 where none did).
    pub velocities: DVector<f64>,
    /// Each stage's result, in order.
    pub stages: Vec<StageResult>,
    /// The largest difference `‖v_i − v_j‖` between two stages' velocities
    /// of the columns both solved (0 when no column is solved twice).
    pub disagreement: f64,
}

/// Stages run in order; see the module docs.
#[derive(Default)]
pub struct Stack {
    stages: Vec<Stage>,
}

impl Stack {
    /// A stack of `stages`, run in this order.
    pub fn new(stages: Vec<Stage>) -> Self {
        Self { stages }
    }

    /// The stages.
    pub fn stages(&self) -> &[Stage] {
        &self.stages
    }

    /// Mutable access to the stages.
    pub fn stages_mut(&mut self) -> &mut [Stage] {
        &mut self.stages
    }

    /// Solves every stage; each sees the velocities earlier stages solved.
    pub fn solve(&mut self, ctx: &Context) -> Result<StackResult, StageError> {
        let width = ctx.world.width();
        let mut sum = DVector::<f64>::zeros(width);
        let mut count = vec![0usize; width];
        let mut known = DVector::zeros(width);
        let mut stages = Vec::with_capacity(self.stages.len());
        for stage in &mut self.stages {
            let r = stage.solve(ctx, &known)?;
            for (&c, &v) in r.columns.iter().zip(r.velocities.iter()) {
                sum[c] += v;
                count[c] += 1;
                known[c] = sum[c] / count[c] as f64;
            }
            stages.push(r);
        }
        let mut disagreement: f64 = 0.0;
        for (i, a) in stages.iter().enumerate() {
            for b in &stages[i + 1..] {
                let d2: f64 = a
                    .columns
                    .iter()
                    .zip(a.velocities.iter())
                    .filter_map(|(c, va)| {
                        b.columns
                            .iter()
                            .position(|cb| cb == c)
                            .map(|j| (va - b.velocities[j]).powi(2))
                    })
                    .sum();
                disagreement = disagreement.max(d2.sqrt());
            }
        }
        Ok(StackResult {
            velocities: known,
            stages,
            disagreement,
        })
    }
}
