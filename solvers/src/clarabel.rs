//! The Clarabel interior-point backend (pure Rust).
//!
//! `l ≤ Ax ≤ u` maps to Clarabel's `Ax + s = b, s ∈ K`: rows with `l = u` go
//! to the zero cone, each finite upper bound to `Ax + s = u, s ≥ 0`, each
//! finite lower bound to `−Ax + s = −l, s ≥ 0`. Clarabel cannot warm-start,
//! so every solve sets the problem up anew.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use qpstack_core::{QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
use std::time::{Duration, Instant};

/// Settings of the Clarabel backend. The defaults are tighter than
/// Clarabel's own (1e-8): on badly conditioned control QPs those return
/// velocities visibly off the optimum while reporting success.
#[derive(Debug, Clone, PartialEq)]
pub struct ClarabelSettings {
    /// Absolute and relative duality-gap tolerance (default `1e-12`).
    pub tol_gap: f64,
    /// Primal and dual feasibility tolerance (default `1e-12`).
    pub tol_feas: f64,
    /// Iteration limit (default 200).
    pub max_iter: u32,
    /// Wall-clock limit of a solve, retries at looser tolerances included
    /// (default none); Clarabel's own `time_limit`, its `MaxTime` status
    /// becomes [`SolveError::TimeLimit`].
    pub time_limit: Option<Duration>,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            tol_gap: 1e-12,
            tol_feas: 1e-12,
            max_iter: 200,
            time_limit: None,
        }
    }
}

/// The Clarabel backend.
#[derive(Debug, Clone, Default)]
pub struct Clarabel {
    settings: ClarabelSettings,
}

impl Clarabel {
    /// A backend with these settings.
    pub fn new(settings: ClarabelSettings) -> Self {
        Self { settings }
    }
}

fn csc(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = Vec::with_capacity(cols + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    colptr.push(0);
    for c in 0..cols {
        let last = if upper_only { c + 1 } else { rows };
        for r in 0..last.min(rows) {
            let v = m[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// The loosest tolerance a stalled solve is retried at.
const LOOSEST: f64 = 1e-8;

/// A row of Clarabel's `Ax + s = b`: (row of `A`, sign, `b` entry).
type Row = (usize, f64, f64);

impl QpSolver for Clarabel {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, SolveError> {
        let start = Instant::now();
        let (n, a, l, u) = (qp.n(), qp.a(), qp.l(), qp.u());
        let (mut eq, mut ineq): (Vec<Row>, Vec<Row>) = (Vec::new(), Vec::new());
        for r in 0..qp.m() {
            if l[r] == u[r] {
                eq.push((r, 1.0, u[r]));
                continue;
            }
            if u[r].is_finite() {
                ineq.push((r, 1.0, u[r]));
            }
            if l[r].is_finite() {
                ineq.push((r, -1.0, -l[r]));
            }
        }
        let rows: Vec<&Row> = eq.iter().chain(ineq.iter()).collect();
        let big_a = DMatrix::from_fn(rows.len(), n, |i, j| rows[i].1 * a[(rows[i].0, j)]);
        let b: Vec<f64> = rows.iter().map(|r| r.2).collect();
        let mut cones = Vec::new();
        if !eq.is_empty() {
            cones.push(SupportedConeT::ZeroConeT(eq.len()));
        }
        if !ineq.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(ineq.len()));
        }
        let failed = |reason: String| SolveError::Failed {
            backend: "clarabel",
            reason,
            problem: Box::new(qp.clone()),
        };
        let q: Vec<f64> = qp.q().iter().copied().collect();
        let (p, a) = (csc(qp.p(), true), csc(&big_a, false));
        let s = &self.settings;
        // Tight tolerances first; an interior point can stall short of them
        // on degenerate problems (a singular P, redundant rows), and its
        // stalled iterate can be far from the optimum. Then loosen, by 10×
        // at a time down to 1e-8, and report `AlmostSolved`. Before
        // loosening, the tight tolerance is tried once more without Ruiz
        // equilibration: on the priority levels' nearly singular KKT systems
        // the scaling itself can cause the stall (an arms level of
        // `pr2_vkc` stalls with it and converges to 3e-13 in 11 iterations
        // without it), and a loosened answer can be 1e-4 off.
        let mut tolerance = s.tol_gap.min(s.tol_feas);
        let mut equilibrate = true;
        let mut iterations = 0;
        let time_limit = || SolveError::TimeLimit {
            backend: "clarabel",
            limit: s.time_limit.unwrap_or_default(),
            problem: Box::new(qp.clone()),
        };
        loop {
            // What is left of the time limit for this attempt (∞: none).
            let left = match s.time_limit {
                Some(limit) => match limit.checked_sub(start.elapsed()) {
                    Some(left) if !left.is_zero() => left.as_secs_f64(),
                    _ => return Err(time_limit()),
                },
                None => f64::INFINITY,
            };
            let settings = DefaultSettings {
                time_limit: left,
                tol_gap_abs: tolerance.max(s.tol_gap),
                tol_gap_rel: tolerance.max(s.tol_gap),
                tol_feas: tolerance.max(s.tol_feas),
                max_iter: s.max_iter,
                verbose: false,
                equilibrate_enable: equilibrate,
                ..DefaultSettings::default()
            };
            let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
                .map_err(|e| failed(format!("set-up: {e:?}")))?;
            solver.solve();
            iterations += solver.info.iterations;
            let tight = tolerance <= s.tol_gap.min(s.tol_feas);
            let status = match solver.solution.status {
                SolverStatus::Solved if tight => QpStatus::Solved,
                SolverStatus::AlmostSolved
                | SolverStatus::InsufficientProgress
                | SolverStatus::MaxIterations
                    if tight && equilibrate =>
                {
                    equilibrate = false;
                    continue;
                }
                // The retry without equilibration counts only where it
                // solved: otherwise loosen, equilibrated again.
                _ if !equilibrate => {
                    equilibrate = true;
                    tolerance *= 10.0;
                    continue;
                }
                SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
                SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                    return Err(SolveError::Infeasible {
                        backend: "clarabel",
                        problem: Box::new(qp.clone()),
                    })
                }
                SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                    return Err(SolveError::Unbounded {
                        backend: "clarabel",
                        problem: Box::new(qp.clone()),
                    })
                }
                SolverStatus::InsufficientProgress | SolverStatus::MaxIterations
                    if tolerance < LOOSEST =>
                {
                    tolerance *= 10.0;
                    continue;
                }
                SolverStatus::MaxTime => return Err(time_limit()),
                other => {
                    return Err(failed(format!(
                        "stopped with status {other:?} after {iterations} iterations"
                    )))
                }
            };
            let x = DVector::from_vec(solver.solution.x.clone());
            return Ok(QpSolution {
                objective: qp.objective(&x),
                x,
                status,
                iterations,
                solve_time: start.elapsed(),
            });
        }
    }
}
