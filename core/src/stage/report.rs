//! How each task and stage came out of a solve: values, slacks, scores,
//! residuals and activity (what Fig. 5 plots).

use super::linearise::Linearised;
use crate::qp::QpSolution;
use nalgebra::DVector;
use std::time::Duration;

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
    /// The score `‖w ν‖` of a soft task (`None` for a hard constraint,
    /// which has no weighed slack, and for a task switched off).
    pub score: Option<f64>,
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
    /// levels' solution, or when a backend only almost solved a level
    /// (`QpStatus::AlmostSolved`): the first such level, and why.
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

impl TaskReport {
    /// An empty report, to be written by a stage's solve.
    pub(super) fn empty() -> Self {
        Self {
            name: String::new(),
            level: 0,
            value: DVector::zeros(0),
            slack: DVector::zeros(0),
            score: None,
            residual: 0.0,
            active: false,
        }
    }
}

impl StageResult {
    /// An empty result, to be written by [`Stage::solve_into`](super::Stage::solve_into).
    pub fn empty() -> Self {
        Self {
            name: String::new(),
            columns: Vec::new(),
            velocities: DVector::zeros(0),
            tasks: Vec::new(),
            solutions: Vec::new(),
            degraded: None,
            build_time: Duration::ZERO,
        }
    }
}

/// Writes the report of `c` at the stage's decision `x` into `out`,
/// reusing its storage (the name is copied only when it differs).
pub(super) fn report_into(c: &Linearised, x: &DVector<f64>, out: &mut TaskReport) {
    c.slack_into(x, &mut out.slack);
    let tol = |b: f64| 1e-7 * (1.0 + b.abs());
    let n = x.len();
    // (G x)_r summed left to right, as the product `G x`.
    let gx = |r: usize| (0..n).fold(0.0, |s, j| s + c.gradient[(r, j)] * x[j]);
    let active = c.is_equality()
        || out.slack.iter().any(|v| *v != 0.0)
        || (0..c.gradient.nrows()).any(|r| {
            let gx = gx(r);
            (gx - c.lower[r]).abs() <= tol(c.lower[r]) || (gx - c.upper[r]).abs() <= tol(c.upper[r])
        });
    out.residual = (0..c.value.len())
        .map(|r| c.relation.violation(c.value[r], c.desired[r]).powi(2))
        .sum::<f64>()
        .sqrt();
    if out.name != c.name {
        out.name.clone_from(&c.name);
    }
    out.level = c.level;
    if out.value.len() != c.value.len() {
        out.value = c.value.clone();
    } else {
        out.value.copy_from(&c.value);
    }
    // A task switched off has no weighed slack; one part-way, its share.
    out.score = c
        .weight
        .filter(|_| c.activation > 0.0)
        .map(|w| w * c.activation * out.slack.norm());
    out.active = active;
}
