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
//! optimised. The objectives join at the last level, or from a level set
//! with [`Stage::set_objective_level`] on (a level of its own below every
//! task makes the tasks strictly more important than the objectives).

use crate::constraint::{ConstraintRule, Relation};
use crate::jacobian::JointGroup;
use crate::qp::{QpError, QpProblem, QpSolution, QpSolver, SolveError};
use crate::task::{Context, Objective, Task, TaskError};
use crate::world::World;
use nalgebra::{DMatrix, DVector};
use std::time::Duration;
use thiserror::Error;

/// How far a held higher-priority equality may move while lower levels are
/// optimised (the constraint accuracy every backend must meet).
const HELD_TOLERANCE: f64 = 1e-7;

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
    /// A zero constraint of `dim` rows over `n` decision variables.
    fn sized(dim: usize, n: usize) -> Self {
        Self {
            name: String::new(),
            value: DVector::zeros(dim),
            desired: DVector::zeros(dim),
            gradient: DMatrix::zeros(dim, n),
            lower: DVector::zeros(dim),
            upper: DVector::zeros(dim),
            relation: Relation::Equal,
            weight: None,
            level: 0,
        }
    }

    /// Keeps the storage when the shape is unchanged (every tick but the first).
    fn resize(&mut self, dim: usize, n: usize) {
        if self.gradient.shape() != (dim, n) {
            *self = Self::sized(dim, n);
        }
    }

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
#[derive(Debug, Clone, PartialEq, Default)]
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
    /// The objectives are part of the cost from this level on.
    pub objective_level: usize,
}

impl StageQp {
    /// Number of decision variables.
    pub fn n(&self) -> usize {
        self.linear.len()
    }

    /// The QP of level `levels[index]`, given the slacks `held` of the
    /// constraints already solved (`Some` per solved constraint) and the
    /// previous level's decision `previous`. Its own soft constraints are
    /// costs or slack rows, hard rows and bounds are always there, the
    /// objectives from the objective level on.
    ///
    /// Held soft equalities are eliminated rather than added as rows (a
    /// closed loop and two coordinations are redundant, and an interior
    /// point stalls on such thin sets): `x = x* + N z` with `N` a basis of
    /// their null space, and the QP is over `z` (then the level's slacks).
    /// Every other row of a lower level is widened by the accuracy rule
    /// (1e-7), so `x*` stays feasible despite the backend's tolerance.
    pub fn qp(
        &self,
        index: usize,
        held: &[Option<DVector<f64>>],
        previous: &DVector<f64>,
    ) -> Result<LevelQp, QpError> {
        let level = self.levels[index];
        let with_objectives = level >= self.objective_level;
        let n = self.n();
        let is_fixed = |(c, h): &(&Linearised, &Option<DVector<f64>>)| {
            c.is_equality() && c.weight.is_some() && h.is_some()
        };
        // Without held equalities x = z: the products with N = I are skipped.
        let reduced = self.constraints.iter().zip(held).any(|p| is_fixed(&p));
        let (offset, basis) = if reduced {
            let fixed = self.constraints.iter().zip(held).filter(is_fixed);
            (previous.clone(), null_space(fixed.map(|(c, _)| c), n))
        } else {
            (DVector::zeros(n), DMatrix::identity(n, n))
        };
        let widen = if index > 0 { HELD_TOLERANCE } else { 0.0 };
        let band = |b: f64| {
            if b.is_finite() {
                widen * (1.0 + b.abs())
            } else {
                0.0
            }
        };
        let k = basis.ncols();
        // What each constraint contributes at this level.
        let role = |c: &Linearised, held: &Option<DVector<f64>>| match (c.weight, held) {
            (None, _) => Role::Rows,
            (Some(_), Some(_)) if c.is_equality() => Role::Eliminated,
            (Some(_), Some(_)) => Role::HeldRows,
            (Some(w), None) if c.level == level && c.is_equality() => Role::Cost(w),
            (Some(w), None) if c.level == level => Role::SlackRows(w),
            _ => Role::Later,
        };
        let (mut rows, mut slacks) = (n, 0);
        for (c, h) in self.constraints.iter().zip(held) {
            match role(c, h) {
                Role::Rows | Role::HeldRows => rows += c.value.len(),
                Role::SlackRows(_) => {
                    rows += c.value.len();
                    slacks += c.value.len();
                }
                _ => {}
            }
        }
        let width = k + slacks;
        let mut p = DMatrix::zeros(width, width);
        let mut q = DVector::zeros(width);
        let mut a = DMatrix::zeros(rows, width);
        let mut l = DVector::zeros(rows);
        let mut u = DVector::zeros(rows);
        if with_objectives {
            if reduced {
                let hb = &self.hessian * &basis;
                p.view_mut((0, 0), (k, k)).gemm_tr(1.0, &basis, &hb, 0.0);
                let grad = &self.hessian * &offset + &self.linear;
                q.rows_mut(0, k).gemv_tr(1.0, &basis, &grad, 0.0);
            } else {
                p.view_mut((0, 0), (k, k)).copy_from(&self.hessian);
                q.rows_mut(0, k).copy_from(&self.linear);
            }
        }
        for (i, &(lo, hi)) in self.bounds.iter().enumerate() {
            a.view_mut((i, 0), (1, k)).copy_from(&basis.row(i));
            let (lo, hi) = (lo - offset[i], hi - offset[i]);
            l[i] = lo - band(lo);
            u[i] = hi + band(hi);
        }
        let (mut row, mut slack_at) = (n, k);
        for (c, held) in self.constraints.iter().zip(held) {
            let role = role(c, held);
            if matches!(role, Role::Eliminated | Role::Later) {
                continue;
            }
            let dim = c.value.len();
            // G N and G x* (G and 0 at the first level).
            let (gn, gx) = if reduced {
                (&c.gradient * &basis, &c.gradient * &offset)
            } else {
                (c.gradient.clone(), DVector::zeros(dim))
            };
            if let Role::Cost(w) = role {
                // w‖G(x* + Nz) − b‖² = ½zᵀ(2w(GN)ᵀGN)z − 2w(b − Gx*)ᵀGN z + const.
                p.view_mut((0, 0), (k, k)).gemm_tr(2.0 * w, &gn, &gn, 1.0);
                q.rows_mut(0, k)
                    .gemv_tr(-2.0 * w, &gn, &(&c.lower - &gx), 1.0);
                continue;
            }
            for r in 0..dim {
                a.view_mut((row, 0), (1, k)).copy_from(&gn.row(r));
                if let Role::SlackRows(w) = role {
                    a[(row, slack_at)] = 1.0;
                    p[(slack_at, slack_at)] = 2.0 * w;
                    slack_at += 1;
                }
                let s = held.as_ref().map_or(0.0, |nu| nu[r]);
                let (lo, hi) = (c.lower[r] - s - gx[r], c.upper[r] - s - gx[r]);
                l[row] = lo - band(lo);
                u[row] = hi + band(hi);
                row += 1;
            }
        }
        Ok(LevelQp {
            problem: QpProblem::new(p, q, a, l, u)?,
            offset,
            basis,
        })
    }
}

/// Makes `v` of length `n`, reallocating only when the length changes.
fn ensure_len(v: &mut DVector<f64>, n: usize) {
    if v.len() != n {
        *v = DVector::zeros(n);
    }
}

/// What a constraint is at the priority level being solved.
#[derive(Clone, Copy)]
enum Role {
    /// Hard: rows of `A`.
    Rows,
    /// A soft equality of a higher level: eliminated through the null space.
    Eliminated,
    /// A soft inequality of a higher level: rows shifted by its slack.
    HeldRows,
    /// A soft equality of this level: a least-squares cost of this weight.
    Cost(f64),
    /// A soft inequality of this level: rows with a slack of this weight.
    SlackRows(f64),
    /// A lower level's: not yet present.
    Later,
}

/// An orthonormal basis (columns) of the null space of the stacked rows of
/// `fixed`, from the eigenvectors of `GᵀG` with eigenvalues below 1e-12 of
/// the largest (singular values below 1e-6 of the largest).
fn null_space<'a>(fixed: impl Iterator<Item = &'a Linearised>, n: usize) -> DMatrix<f64> {
    let mut gtg = DMatrix::zeros(n, n);
    for c in fixed {
        gtg.gemm_tr(1.0, &c.gradient, &c.gradient, 1.0);
    }
    let eig = gtg.symmetric_eigen();
    let top = eig.eigenvalues.amax();
    let keep: Vec<usize> = (0..n)
        .filter(|&i| eig.eigenvalues[i] <= 1e-12 * top)
        .collect();
    eig.eigenvectors.select_columns(&keep)
}

/// One priority level's QP in reduced coordinates: the decision is
/// `x = offset + basis · z`, with `z` the first `basis.ncols()` variables of
/// `problem` (the level's slacks follow).
#[derive(Debug, Clone, PartialEq)]
pub struct LevelQp {
    /// The QP over `[z; ν]`.
    pub problem: QpProblem,
    /// `x*` of the level before (zero at the first level).
    pub offset: DVector<f64>,
    /// `N` (the identity at the first level).
    pub basis: DMatrix<f64>,
}

impl LevelQp {
    /// The decision `x` for a solution `[z; ν]` of the problem.
    pub fn decision(&self, solution: &DVector<f64>) -> DVector<f64> {
        &self.offset + &self.basis * solution.rows(0, self.basis.ncols())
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
    /// The backend's answer per priority level solved.
    pub solutions: Vec<QpSolution>,
    /// Set when a lower priority level failed and the stage kept the higher
    /// levels' solution: which level, and why.
    pub degraded: Option<String>,
    /// Time to update and evaluate the tasks and objectives.
    pub build_time: Duration,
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
    objective_level: Option<usize>,
    solver: Box<dyn QpSolver>,
    /// The last tick's QP data, refreshed in place.
    built: StageQp,
    work: Workspace,
}

/// Buffers a stage reuses from tick to tick (world-width quantities).
#[derive(Default)]
struct Workspace {
    /// Per constraint, its full `dim × width` gradient.
    full: Vec<DMatrix<f64>>,
    /// A task's `∂γ/∂t`.
    dt: DVector<f64>,
    /// Known velocities, zero on the stage's own columns.
    outside: DVector<f64>,
    /// Objectives' Hessian and linear term over the world.
    h: DMatrix<f64>,
    g: DVector<f64>,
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
            objective_level: None,
            solver,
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

    /// Optimises the objectives from priority `level` on (default: only at
    /// the last level of the soft tasks).
    pub fn set_objective_level(&mut self, level: usize) {
        self.objective_level = Some(level);
    }

    /// Replaces the backend (it starts cold).
    pub fn set_solver(&mut self, solver: Box<dyn QpSolver>) {
        self.solver = solver;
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
        ensure_len(&mut work.outside, width);
        work.outside.copy_from(known);
        for &c in &self.columns {
            work.outside[c] = 0.0;
        }
        let stage = &self.name;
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
        let built = &mut self.built;
        built.constraints.truncate(self.constraints.len());
        work.full
            .resize_with(self.constraints.len(), || DMatrix::zeros(0, 0));
        for (i, c) in self.constraints.iter_mut().enumerate() {
            let updated = c.task.update(ctx);
            updated.map_err(|e| err(c.task.name(), e))?;
            let task = &c.task;
            let (name, dim) = (task.name(), task.dim());
            if built.constraints.len() == i {
                built.constraints.push(Linearised::sized(dim, n));
            }
            let lin = &mut built.constraints[i];
            lin.resize(dim, n);
            if lin.name != name {
                lin.name = name.to_string();
            }
            let full = &mut work.full[i];
            if full.shape() != (dim, width) {
                *full = DMatrix::zeros(dim, width);
            } else {
                full.fill(0.0);
            }
            lin.value.fill(0.0);
            ensure_len(&mut work.dt, dim);
            work.dt.fill(0.0);
            task.value(ctx, &mut lin.value).map_err(|e| err(name, e))?;
            task.gradient(ctx, full).map_err(|e| err(name, e))?;
            task.time_derivative(ctx, &mut work.dt)
                .map_err(|e| err(name, e))?;
            for r in 0..dim {
                // Known velocities of columns outside the stage move right;
                // a non-finite gradient entry anywhere makes `shift` non-finite
                // (∞ · 0 is NaN), so the row's checks cover the whole gradient.
                let shift: f64 = (0..width).map(|k| full[(r, k)] * work.outside[k]).sum();
                for (what, ok) in [
                    ("value", lin.value[r].is_finite()),
                    ("gradient", shift.is_finite()),
                    ("time derivative", work.dt[r].is_finite()),
                ] {
                    if !ok {
                        return Err(non_finite(name, what));
                    }
                }
                let (lo, hi) = c.rule.bounds(lin.value[r], c.desired[r], work.dt[r]);
                lin.lower[r] = lo - shift;
                lin.upper[r] = hi - shift;
                for (j, &col) in self.columns.iter().enumerate() {
                    lin.gradient[(r, j)] = full[(r, col)];
                }
            }
            lin.desired.copy_from(&c.desired);
            lin.relation = c.rule.relation();
            lin.weight = c.rule.slack_weight();
            lin.level = c.level;
        }
        if work.h.shape() != (width, width) {
            work.h = DMatrix::zeros(width, width);
        } else {
            work.h.fill(0.0);
        }
        ensure_len(&mut work.g, width);
        work.g.fill(0.0);
        for o in &self.objectives {
            o.accumulate(ctx, &mut work.h, &mut work.g)
                .map_err(|e| err(o.name(), e))?;
        }
        if built.hessian.shape() != (n, n) {
            built.hessian = DMatrix::zeros(n, n);
        }
        ensure_len(&mut built.linear, n);
        for (i, &ci) in self.columns.iter().enumerate() {
            for (j, &cj) in self.columns.iter().enumerate() {
                built.hessian[(i, j)] = work.h[(ci, cj)];
            }
            let shift: f64 = (0..width).map(|k| work.h[(ci, k)] * work.outside[k]).sum();
            built.linear[i] = work.g[ci] + shift;
        }
        // As for the tasks: a non-finite `H` entry leaves `linear` non-finite.
        let rows_finite = |k: usize| (0..width).all(|j| work.h[(k, j)].is_finite());
        if !(built.linear.iter().all(|v| v.is_finite())
            && self.columns.iter().all(|&c| rows_finite(c)))
        {
            return Err(non_finite("objectives", "value"));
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
        built.objective_level = self
            .objective_level
            .unwrap_or(built.levels[built.levels.len() - 1]);
        built.bounds.clone_from(&self.bounds);
        Ok(())
    }

    /// Builds and solves the stage (every priority level in turn).
    pub fn solve(
        &mut self,
        ctx: &Context,
        known: &DVector<f64>,
    ) -> Result<StageResult, StageError> {
        let started = std::time::Instant::now();
        self.refresh(ctx, known)?;
        let build_time = started.elapsed();
        let built = &self.built;
        let n = built.n();
        let mut held: Vec<Option<DVector<f64>>> = vec![None; built.constraints.len()];
        let mut solutions = Vec::with_capacity(built.levels.len());
        let mut x = DVector::zeros(n);
        let mut degraded = None;
        for (index, &level) in built.levels.iter().enumerate() {
            let level_qp = built
                .qp(index, &held, &x)
                .map_err(|source| StageError::Qp {
                    stage: self.name.clone(),
                    source,
                })?;
            if level_qp.problem.n() == 0 {
                // Higher levels pinned every variable: nothing left to choose.
                continue;
            }
            let solution = match self.solver.solve(&level_qp.problem) {
                Ok(s) => s,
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
            };
            x = level_qp.decision(&solution.x);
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
            degraded,
            build_time,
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
