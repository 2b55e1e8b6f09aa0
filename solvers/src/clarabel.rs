//! The Clarabel interior-point backend (pure Rust).
//!
//! `l ≤ Ax ≤ u` maps to Clarabel's `Ax + s = b, s ∈ K`: rows with `l = u` go
//! to the zero cone, each finite upper bound to `Ax + s = u, s ≥ 0`, each
//! finite lower bound to `−Ax + s = −l, s ≥ 0`.
//!
//! An interior point cannot warm-start from the last answer, but its set-up
//! (the equilibration, the KKT system's symbolic factorisation) can be kept:
//! when the next problem has the same rows and the same nonzero pattern of
//! `P` and `A` (a stage's QP, tick after tick), only the numbers are written
//! into the kept solver (Clarabel's `update_data`, under the first problem's
//! scaling). A problem of another shape sets a new one up.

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

/// The Clarabel backend, with the set-up solvers of the problem shapes met
/// lately (a stage solves its priority levels, of different shapes, with
/// one backend).
#[derive(Default)]
pub struct Clarabel {
    settings: ClarabelSettings,
    kept: Vec<Kept>,
}

/// How many problem shapes a [`Clarabel`] keeps a solver for.
const SHAPES_KEPT: usize = 8;

/// A set-up solver and the shape of the problem it was set up for: the
/// rows of its `A` (row of the problem's `A`, sign; the equalities first)
/// and the nonzero patterns of `P`'s upper triangle and of that `A`.
struct Kept {
    rows: Vec<(usize, f64)>,
    pattern: [Pattern; 2],
    solver: DefaultSolver<f64>,
}

impl std::fmt::Debug for Clarabel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Clarabel")
            .field("settings", &self.settings)
            .field("kept", &self.kept.len())
            .finish()
    }
}

impl Clone for Clarabel {
    /// The settings; the clone sets its own solver up.
    fn clone(&self) -> Self {
        Self::new(self.settings.clone())
    }
}

impl Clarabel {
    /// A backend with these settings.
    pub fn new(settings: ClarabelSettings) -> Self {
        Self {
            settings,
            kept: Vec::new(),
        }
    }
}

/// A sparsity pattern: a CSC matrix's column pointers and row indices.
type Pattern = (Vec<usize>, Vec<usize>);

/// `m` (its upper triangle with `upper_only`) in CSC form: on the pattern
/// `keep` when every nonzero of `m` lies in it (its other entries explicit
/// zeros; `true`), else on the union of `keep` and `m`'s nonzeros (`false`),
/// so that a kept pattern grows to cover the entries that come and go.
fn csc(m: &DMatrix<f64>, upper_only: bool, keep: Option<&Pattern>) -> (CscMatrix<f64>, bool) {
    let (rows, cols) = m.shape();
    let last = |c: usize| if upper_only { (c + 1).min(rows) } else { rows };
    if let Some((colptr, rowval)) = keep {
        if colptr.len() == cols + 1 {
            let nzval: Vec<f64> = (0..cols)
                .flat_map(|c| {
                    rowval[colptr[c]..colptr[c + 1]]
                        .iter()
                        .map(move |&r| (r, c))
                })
                .map(|(r, c)| m[(r, c)])
                .collect();
            let inside = nzval.iter().filter(|v| **v != 0.0).count();
            let all: usize = (0..cols)
                .map(|c| (0..last(c)).filter(|&r| m[(r, c)] != 0.0).count())
                .sum();
            if inside == all {
                return (
                    CscMatrix::new(rows, cols, colptr.clone(), rowval.clone(), nzval),
                    true,
                );
            }
        }
    }
    let kept = |r: usize, c: usize| {
        keep.filter(|(colptr, _)| colptr.len() == cols + 1)
            .is_some_and(|(colptr, rowval)| rowval[colptr[c]..colptr[c + 1]].contains(&r))
    };
    let mut colptr = Vec::with_capacity(cols + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    colptr.push(0);
    for c in 0..cols {
        for r in 0..last(c) {
            let v = m[(r, c)];
            if v != 0.0 || kept(r, c) {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    (CscMatrix::new(rows, cols, colptr, rowval, nzval), false)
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
        // On the kept solver's patterns where its rows are these.
        // The same variables (P's column pointers) and rows.
        let same_rows = |k: &Kept| {
            k.pattern[0].0.len() == n + 1
                && k.rows.len() == rows.len()
                && k.rows
                    .iter()
                    .zip(&rows)
                    .all(|(k, r)| k.0 == r.0 && k.1 == r.1)
        };
        let slot = self.kept.iter().position(same_rows);
        let layout = slot.map(|i| &self.kept[i]);
        let (p, p_fits) = csc(qp.p(), true, layout.map(|k| &k.pattern[0]));
        let (a, a_fits) = csc(&big_a, false, layout.map(|k| &k.pattern[1]));
        let mut fits = layout.is_some() && p_fits && a_fits;
        // The kept solver of these rows leaves the list while it is used.
        let mut of_rows = slot.map(|i| self.kept.swap_remove(i));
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
                // Both would change the problem's structure and forbid updates.
                presolve_enable: false,
                input_sparse_dropzeros: false,
                ..DefaultSettings::default()
            };
            let tight = tolerance <= s.tol_gap.min(s.tol_feas);
            // The first attempt runs on the kept solver, its numbers
            // updated, where the problem has its shape; retries (other
            // settings) and other shapes set a solver up, and a first
            // attempt's solver is kept for the next problem.
            let first = tight && equilibrate;
            let reused = match of_rows.take().filter(|_| first && fits) {
                Some(mut k) => {
                    let updated = k.solver.update_settings(settings.clone()).is_ok()
                        && k.solver.update_data(&p.nzval, &q, &a.nzval, &b).is_ok();
                    updated.then_some(k)
                }
                None => None,
            };
            let from_kept = reused.is_some();
            let mut current = match reused {
                Some(k) => k,
                None => Kept {
                    rows: rows.iter().map(|r| (r.0, r.1)).collect(),
                    pattern: [
                        (p.colptr.clone(), p.rowval.clone()),
                        (a.colptr.clone(), a.rowval.clone()),
                    ],
                    solver: DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
                        .map_err(|e| failed(format!("set-up: {e:?}")))?,
                },
            };
            current.solver.solve();
            let solver = &current.solver;
            iterations += solver.info.iterations;
            let status = solver.solution.status;
            if from_kept && status != SolverStatus::Solved {
                // The kept scaling may not suit these numbers: the same
                // attempt again, on a fresh set-up.
                fits = false;
                continue;
            }
            let x = DVector::from_vec(solver.solution.x.clone());
            if first && solver.is_data_update_allowed() {
                if self.kept.len() >= SHAPES_KEPT {
                    self.kept.remove(0);
                }
                self.kept.push(current);
            }
            let status = match status {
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
