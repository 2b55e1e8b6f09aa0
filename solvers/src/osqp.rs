//! The OSQP operator-splitting backend (the C library, built with cmake).
//!
//! The workspace is kept between solves: when the next problem has the same
//! size, only the values of `P`, `q`, `A`, `l`, `u` are updated (the matrices
//! are passed dense, so the sparsity pattern never changes) and OSQP starts
//! from the previous primal and dual solution — a warm start across control
//! ticks. A problem of another size sets up a new workspace.

use nalgebra::{DMatrix, DVector};
use osqp::{CscMatrix, Problem, Settings, Status};
use qpstack_core::{QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
use std::time::{Duration, Instant};

/// The loosest tolerance a solve that ran out of iterations continues at.
const LOOSEST: f64 = 1e-6;

/// Iterations between OSQP's adaptations of its step ρ. OSQP's own default
/// (0) times the interval by the set-up's wall clock, so the same problem
/// converges in 275 iterations on one run and not in 50 000 on the next; a
/// fixed interval makes every solve repeatable. A solve that does not
/// converge is set up again with the second one (a base level of
/// `pr2_constraints` fails at 25 and converges at 10 and at 50).
const ADAPTIVE_RHO_INTERVALS: [u32; 2] = [50, 10];

/// OSQP's stand-in for an infinite bound.
const OSQP_INFINITY: f64 = 1e30;

/// Settings of the OSQP backend. The defaults are far tighter than OSQP's
/// own (`1e-3`), which on badly conditioned control QPs return velocities
/// off by whole rad/s while reporting success; the solution is polished.
#[derive(Debug, Clone, PartialEq)]
pub struct OsqpSettings {
    /// Absolute and relative tolerance (default `1e-8`).
    pub eps: f64,
    /// Iteration limit per attempt (default 50 000).
    pub max_iter: u32,
    /// Polish the solution by solving the active set exactly (default on).
    pub polish: bool,
    /// Wall-clock limit of a solve, continuations at looser tolerances
    /// included (default none); OSQP's own `time_limit`, its
    /// `TimeLimitReached` status becomes [`SolveError::TimeLimit`].
    pub time_limit: Option<Duration>,
}

impl Default for OsqpSettings {
    fn default() -> Self {
        Self {
            eps: 1e-8,
            max_iter: 50_000,
            polish: true,
            time_limit: None,
        }
    }
}

/// The OSQP backend, with its warm workspace.
#[derive(Default)]
pub struct Osqp {
    settings: OsqpSettings,
    workspace: Option<(Problem, usize, usize)>,
}

impl Osqp {
    /// A backend with these settings.
    pub fn new(settings: OsqpSettings) -> Self {
        Self {
            settings,
            workspace: None,
        }
    }
}

fn dense_csc(m: &DMatrix<f64>) -> CscMatrix<'static> {
    CscMatrix::from_column_iter_dense(m.nrows(), m.ncols(), m.iter().copied())
}

fn clamp(v: &DVector<f64>) -> Vec<f64> {
    v.iter()
        .map(|x| x.clamp(-OSQP_INFINITY, OSQP_INFINITY))
        .collect()
}

impl QpSolver for Osqp {
    fn name(&self) -> &'static str {
        "osqp"
    }

    fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, SolveError> {
        let start = Instant::now();
        let (n, m) = (qp.n(), qp.m());
        let p = dense_csc(qp.p()).into_upper_tri();
        let a = dense_csc(qp.a());
        let q: Vec<f64> = qp.q().iter().copied().collect();
        let (l, u) = (clamp(qp.l()), clamp(qp.u()));
        let warm = match &mut self.workspace {
            Some((problem, wn, wm)) if *wn == n && *wm == m => {
                problem.update_P_A(p.clone(), a.clone());
                problem.update_lin_cost(&q);
                problem.update_bounds(&l, &u);
                true
            }
            _ => false,
        };
        let [first, second] = ADAPTIVE_RHO_INTERVALS;
        if !warm {
            let problem = self.set_up(qp, p.clone(), &q, a.clone(), &l, &u, first)?;
            self.workspace = Some((problem, n, m));
        }
        // Every attempt's iterations count.
        let mut iterations = 0;
        let mut outcome = self.iterate(qp, start, &mut iterations);
        if matches!(outcome, Err(SolveError::Failed { .. })) {
            // Once more from a fresh workspace (no warm start) with the
            // other adaptation interval.
            self.workspace = Some((self.set_up(qp, p, &q, a, &l, &u, second)?, n, m));
            outcome = self.iterate(qp, start, &mut iterations);
        }
        let (x, status) = match outcome {
            Ok(v) => v,
            Err(e) => {
                // A failed solve leaves no good warm start.
                self.workspace = None;
                return Err(e);
            }
        };
        let x = DVector::from_vec(x);
        Ok(QpSolution {
            objective: qp.objective(&x),
            x,
            status,
            iterations,
            solve_time: start.elapsed(),
        })
    }
}

impl Osqp {
    /// A fresh OSQP workspace for `qp`'s data, adapting ρ every
    /// `rho_interval` iterations.
    #[allow(clippy::too_many_arguments)] // OSQP's own set-up data, and ρ's interval
    fn set_up(
        &self,
        qp: &QpProblem,
        p: CscMatrix<'static>,
        q: &[f64],
        a: CscMatrix<'static>,
        l: &[f64],
        u: &[f64],
        rho_interval: u32,
    ) -> Result<Problem, SolveError> {
        let s = &self.settings;
        let settings = Settings::default()
            .eps_abs(s.eps)
            .eps_rel(s.eps)
            .eps_prim_inf(s.eps)
            .eps_dual_inf(s.eps)
            .max_iter(s.max_iter)
            .polish(s.polish)
            .polish_refine_iter(10)
            .adaptive_rho_interval(Some(rho_interval))
            .verbose(false);
        Problem::new(p, q, a, l, u, &settings).map_err(|e| SolveError::Failed {
            backend: "osqp",
            reason: format!("set-up: {e}"),
            problem: Box::new(qp.clone()),
        })
    }

    /// Runs the workspace's ADMM iterations on `qp` (already loaded),
    /// adding them to `iterations`: `x` and its status, or why there is none.
    fn iterate(
        &mut self,
        qp: &QpProblem,
        start: Instant,
        iterations: &mut u32,
    ) -> Result<(Vec<f64>, QpStatus), SolveError> {
        let failed = |reason: String| SolveError::Failed {
            backend: "osqp",
            reason,
            problem: Box::new(qp.clone()),
        };
        let Some((problem, _, _)) = self.workspace.as_mut() else {
            return Err(failed("no workspace was set up".into()));
        };
        // On ill-conditioned problems ADMM may not reach the tight tolerance
        // in the iteration limit: continue from where it stopped at 10×
        // looser tolerances, down to 1e-6, and report `AlmostSolved`.
        let tight = self.settings.eps;
        let mut eps = tight;
        let limit = self.settings.time_limit;
        let time_limit = || SolveError::TimeLimit {
            backend: "osqp",
            limit: limit.unwrap_or_default(),
            problem: Box::new(qp.clone()),
        };
        let outcome = loop {
            // OSQP counts its limit from the start of each `solve` call: give
            // each continuation what is left.
            if let Some(limit) = limit {
                match limit.checked_sub(start.elapsed()) {
                    Some(left) if !left.is_zero() => problem.update_time_limit(Some(left)),
                    _ => break Err(time_limit()),
                }
            }
            let status = problem.solve();
            *iterations += status.iter();
            match status {
                Status::Solved(s) if eps == tight => break Ok((s.x().to_vec(), QpStatus::Solved)),
                Status::Solved(s) | Status::SolvedInaccurate(s) => {
                    break Ok((s.x().to_vec(), QpStatus::AlmostSolved))
                }
                Status::PrimalInfeasible(_) | Status::PrimalInfeasibleInaccurate(_) => {
                    break Err(SolveError::Infeasible {
                        backend: "osqp",
                        problem: Box::new(qp.clone()),
                    })
                }
                Status::DualInfeasible(_) | Status::DualInfeasibleInaccurate(_) => {
                    break Err(SolveError::Unbounded {
                        backend: "osqp",
                        problem: Box::new(qp.clone()),
                    })
                }
                Status::MaxIterationsReached(_) if eps < LOOSEST => {
                    eps *= 10.0;
                    problem.update_eps_abs(eps);
                    problem.update_eps_rel(eps);
                }
                Status::TimeLimitReached(_) => break Err(time_limit()),
                Status::MaxIterationsReached(_) => {
                    break Err(failed(format!(
                        "no convergence in {iterations} iterations, down to tolerance {eps:e}"
                    )))
                }
                Status::NonConvex(_) => break Err(failed("the problem is not convex".into())),
                _ => break Err(failed("stopped without a solution".into())),
            }
        };
        if eps != tight {
            problem.update_eps_abs(tight);
            problem.update_eps_rel(tight);
        }
        outcome
    }
}
