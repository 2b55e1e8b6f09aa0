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
use std::time::Instant;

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
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            tol_gap: 1e-12,
            tol_feas: 1e-12,
            max_iter: 200,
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
        let s = &self.settings;
        let settings = DefaultSettings {
            tol_gap_abs: s.tol_gap,
            tol_gap_rel: s.tol_gap,
            tol_feas: s.tol_feas,
            max_iter: s.max_iter,
            verbose: false,
            ..DefaultSettings::default()
        };
        let failed = |reason: String| SolveError::Failed {
            backend: "clarabel",
            reason,
            problem: Box::new(qp.clone()),
        };
        let q: Vec<f64> = qp.q().iter().copied().collect();
        let mut solver = DefaultSolver::new(
            &csc(qp.p(), true),
            &q,
            &csc(&big_a, false),
            &b,
            &cones,
            settings,
        )
        .map_err(|e| failed(format!("set-up: {e:?}")))?;
        solver.solve();
        let status = match solver.solution.status {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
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
            // Progress stalls near 1e-12 on badly scaled problems; the best
            // iterate is kept if it is feasible to 1e-9 (checked below).
            SolverStatus::InsufficientProgress => QpStatus::AlmostSolved,
            other => return Err(failed(format!("{other:?}"))),
        };
        let x = DVector::from_vec(solver.solution.x.clone());
        let violation = qp.violation(&x);
        if status == QpStatus::AlmostSolved && (violation.is_nan() || violation > 1e-9) {
            return Err(failed(format!(
                "stalled with a constraint violated by {violation:e}"
            )));
        }
        Ok(QpSolution {
            objective: qp.objective(&x),
            x,
            status,
            iterations: solver.info.iterations,
            solve_time: start.elapsed(),
        })
    }
}
