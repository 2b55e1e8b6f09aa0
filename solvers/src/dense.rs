//! A dense dual active-set backend (Goldfarb–Idnani, 1983) on nalgebra, for
//! the small dense QPs of control: `½xᵀPx + qᵀx`, `l ≤ Ax ≤ u`.
//!
//! The method starts from the unconstrained minimum `x = −P⁻¹q` and adds the
//! most violated constraint at each step, keeping the dual iterate feasible;
//! a constraint whose multiplier would change sign is dropped. Equalities
//! are added first and never dropped. Every step solves the small system of
//! the active set exactly (Cholesky of `P`, then of `NᵀP⁻¹N`), so the answer
//! is exact to rounding where the optimum is unique.
//!
//! A positive *semi*definite `P` (a priority level of slacks alone) is
//! solved by proximal-point iterations on `P + δI`, `δ = 1e-8 · max Pᵢᵢ`,
//! which converge to an optimum (the one nearest the origin along `P`'s null
//! space); steps that stop shrinking mean the problem is unbounded. A `P`
//! that is not PSD was already refused by [`QpProblem::new`].

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use qpstack_core::{QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
use std::time::Instant;

/// Relative damping added to a singular `P`.
const DAMPING: f64 = 1e-8;

/// Proximal-point steps allowed on a semidefinite `P`.
const PROXIMAL_STEPS: usize = 200;

/// Settings of the dense backend.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSettings {
    /// Iteration limit (default `10 (n + m) + 100`, at 0).
    pub max_iter: usize,
    /// A constraint counts as violated beyond `tolerance · (1 + |bound|)` (default 1e-12).
    pub tolerance: f64,
}

impl Default for DenseSettings {
    fn default() -> Self {
        Self {
            max_iter: 0,
            tolerance: 1e-12,
        }
    }
}

/// The dense active-set backend.
#[derive(Debug, Clone, Default)]
pub struct Dense {
    settings: DenseSettings,
    /// The last solve's size and active inequalities, tried first next time.
    warm: Option<(usize, usize, Vec<Active>)>,
}

impl Dense {
    /// A backend with these settings.
    pub fn new(settings: DenseSettings) -> Self {
        Self {
            settings,
            warm: None,
        }
    }
}

/// One active constraint `nᵀx = b`: its row, sign (+1 for a lower bound,
/// −1 for an upper one, so it reads `s·aᵀx ≥ s·bound`) and whether it is an equality.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    row: usize,
    sign: f64,
    equality: bool,
}

impl QpSolver for Dense {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, SolveError> {
        let start = Instant::now();
        let failed = |reason: String| SolveError::Failed {
            backend: "dense",
            reason,
            problem: Box::new(qp.clone()),
        };
        let (chol, damping) =
            factor(qp.p()).ok_or_else(|| failed("P could not be factored".into()))?;
        let row_norms: Vec<f64> = (0..qp.m()).map(|r| qp.a().row(r).norm()).collect();
        let system = System {
            qp,
            damping,
            chol: &chol,
            row_norms: &row_norms,
        };
        let (x, iterations, status) = if damping == 0.0 {
            let (x, it) = self.active_set(&system, qp.q())?;
            (x, it, QpStatus::Solved)
        } else {
            // A semidefinite P: proximal-point iterations on the damped
            // problem, min ½xᵀPx + qᵀx + ½δ‖x − x_k‖², which converge to an
            // optimum of the real one; iterates running off to infinity mean
            // the cost falls without bound along P's null space.
            let mut x = DVector::zeros(qp.n());
            let mut linear = qp.q().clone();
            let mut f_x = 0.0;
            let mut iterations = 0;
            let mut converged = false;
            for _ in 0..PROXIMAL_STEPS {
                linear.copy_from(qp.q());
                linear.axpy(-damping, &x, 1.0);
                let (next, it) = self.active_set(&system, &linear)?;
                iterations += it;
                let step = (&next - &x).amax();
                let f_next = qp.objective(&next);
                let gain = f_x - f_next;
                f_x = f_next;
                x = next;
                if x.amax() > 1e7 * (1.0 + qp.q().amax()) {
                    return Err(SolveError::Unbounded {
                        backend: "dense",
                        problem: Box::new(qp.clone()),
                    });
                }
                // Converged when x stops moving or the cost stops falling.
                if step <= 1e-10 * (1.0 + x.amax()) || gain.abs() <= 1e-13 * (1.0 + f_x.abs()) {
                    converged = true;
                    break;
                }
            }
            // Every proximal iterate is feasible; one still moving after all
            // the steps is returned as almost solved.
            let status = if converged {
                QpStatus::Solved
            } else {
                QpStatus::AlmostSolved
            };
            (x, iterations, status)
        };
        // Never hand back a wrong answer: a point the active set lost track of
        // on an ill-conditioned problem is a failure, not a solution.
        let violation = qp.violation(&x);
        if violation.is_nan() || violation > 1e-7 * (1.0 + x.amax()) {
            return Err(failed(format!(
                "lost feasibility (violation {violation:e}) on an ill-conditioned problem"
            )));
        }
        Ok(QpSolution {
            objective: qp.objective(&x),
            x,
            status,
            iterations,
            solve_time: start.elapsed(),
        })
    }
}

impl Dense {
    /// The Goldfarb–Idnani iterations for `½xᵀ(P + δI)x + linearᵀx`.
    fn active_set(
        &mut self,
        system: &System,
        linear: &DVector<f64>,
    ) -> Result<(DVector<f64>, u32), SolveError> {
        let (qp, chol) = (system.qp, system.chol);
        let (n, m) = (qp.n(), qp.m());
        let (a, l, u) = (qp.a(), qp.l(), qp.u());
        let failed = |reason: String| SolveError::Failed {
            backend: "dense",
            reason,
            problem: Box::new(qp.clone()),
        };
        let infeasible = || SolveError::Infeasible {
            backend: "dense",
            problem: Box::new(qp.clone()),
        };
        let mut x = -chol.solve(linear);
        let mut active: Vec<Active> = Vec::new();
        let mut multipliers: Vec<f64> = Vec::new();
        let tol = self.settings.tolerance;
        let limit = if self.settings.max_iter == 0 {
            10 * (n + m) + 100
        } else {
            self.settings.max_iter
        };
        let mut iterations = 0;
        // Violated sides found to be combinations of the active ones and met
        // to rounding: not added, and not chosen again until the set changes.
        let mut met: Vec<(usize, f64)> = Vec::new();
        // Equalities first, each added with the sign that makes it violated.
        let mut pending_equalities: Vec<usize> = (0..m).filter(|&r| l[r] == u[r]).collect();
        let mut warm_start = match &self.warm {
            Some((wn, wm, set)) if *wn == n && *wm == m => set.clone(),
            _ => Vec::new(),
        };
        loop {
            iterations += 1;
            if iterations > limit {
                return Err(failed(format!("no convergence in {limit} iterations")));
            }
            // The constraint to add: the next equality, else the most violated inequality.
            let next = if let Some(r) = pending_equalities.pop() {
                let s = a.row(r).dot(&x.transpose()) - u[r];
                Some(Active {
                    row: r,
                    sign: if s > 0.0 { -1.0 } else { 1.0 },
                    equality: true,
                })
            } else {
                // Warm start: the last solve's active constraints first (the
                // choice of violated constraint to add never changes the
                // optimum GI reaches, only how fast it gets there).
                let violated = |c: &Active| {
                    let ax = qp.row_dot(c.row, &x);
                    let (v, b) = if c.sign > 0.0 {
                        (l[c.row] - ax, l[c.row])
                    } else {
                        (ax - u[c.row], u[c.row])
                    };
                    v > tol * (1.0 + b.abs())
                };
                warm_start
                    .iter()
                    .position(|c| {
                        violated(c) && !active.contains(c) && !met.contains(&(c.row, c.sign))
                    })
                    .map(|i| warm_start.remove(i))
                    .or_else(|| most_violated(system, &x, &active, &met, tol))
            };
            let Some(p) = next else {
                break;
            };
            let normal = a.row(p.row).transpose() * p.sign;
            let bound = p.sign * if p.sign > 0.0 { l[p.row] } else { u[p.row] };
            let mut added = 0.0;
            // Partial steps drop constraints until the new one can be added.
            loop {
                let (z, r) = directions(system, &active, &normal)
                    .ok_or_else(|| failed("the active set became singular".into()))?;
                let slack = normal.dot(&x) - bound;
                // Dual step: the largest t keeping inequality multipliers ≥ 0.
                let mut t1 = f64::INFINITY;
                let mut drop = None;
                for (j, c) in active.iter().enumerate() {
                    if !c.equality && r[j] > 0.0 {
                        let t = multipliers[j] / r[j];
                        if t < t1 {
                            t1 = t;
                            drop = Some(j);
                        }
                    }
                }
                // z is zero when n is a combination of the active normals
                // (measured in plain Euclidean terms, not through P⁻¹).
                let zn = z.dot(&normal);
                let t2 = if !dependent(a, &active, &normal) && zn > 0.0 {
                    -slack / zn
                } else {
                    f64::INFINITY
                };
                let t = t1.min(t2);
                if !t.is_finite() {
                    // n is a combination of the active normals: a redundant
                    // constraint already met is skipped; one that is not met
                    // contradicts them.
                    if slack.abs() <= 1e-8 * (1.0 + bound.abs() + normal.norm() * x.norm()) {
                        met.push((p.row, p.sign));
                        break;
                    }
                    return Err(infeasible());
                }
                if t2.is_finite() {
                    x += &z * t;
                }
                for (j, mu) in multipliers.iter_mut().enumerate() {
                    *mu -= t * r[j];
                }
                added += t;
                met.clear();
                if t2 <= t1 {
                    active.push(p);
                    multipliers.push(added);
                    break;
                }
                // Partial step: drop the blocking constraint and try again.
                if let Some(j) = drop {
                    active.remove(j);
                    multipliers.remove(j);
                }
            }
        }
        self.warm = Some((n, m, active.into_iter().filter(|c| !c.equality).collect()));
        Ok((x, iterations as u32))
    }
}

/// Cholesky of `P` and the damping used: 0, or `δ` when `P` is only semidefinite.
fn factor(p: &DMatrix<f64>) -> Option<(Cholesky<f64, Dyn>, f64)> {
    if let Some(c) = p.clone().cholesky() {
        let d = c.l_dirty().diagonal();
        let (lo, hi) = (d.min(), d.max());
        if lo > 1e-7 * hi.max(1e-300) {
            return Some((c, 0.0));
        }
    }
    let delta = DAMPING * p.diagonal().amax().max(1.0);
    let damped = p + DMatrix::identity(p.nrows(), p.ncols()) * delta;
    damped.cholesky().map(|c| (c, delta))
}

/// The QP being solved with what every step reuses: the damping `δ` added
/// to `P`, the Cholesky factor of `P + δI`, and the norms of `A`'s rows.
struct System<'a> {
    qp: &'a QpProblem,
    damping: f64,
    chol: &'a Cholesky<f64, Dyn>,
    row_norms: &'a [f64],
}

/// The primal direction `z = H n` and the dual one `r = N* n` for the
/// active set, from the KKT system `[P N; Nᵀ 0][z; r] = [n; 0]` (LU with
/// pivoting: stable even when `P` is damped and badly conditioned).
fn directions(
    system: &System,
    active: &[Active],
    normal: &DVector<f64>,
) -> Option<(DVector<f64>, DVector<f64>)> {
    if active.is_empty() {
        return Some((system.chol.solve(normal), DVector::zeros(0)));
    }
    let a = system.qp.a();
    let (n, k) = (a.ncols(), active.len());
    let mut kkt = DMatrix::zeros(n + k, n + k);
    kkt.view_mut((0, 0), (n, n)).copy_from(system.qp.p());
    for i in 0..n {
        kkt[(i, i)] += system.damping;
    }
    for (j, c) in active.iter().enumerate() {
        for i in 0..n {
            let v = a[(c.row, i)] * c.sign;
            kkt[(i, n + j)] = v;
            kkt[(n + j, i)] = v;
        }
    }
    let mut rhs = DVector::zeros(n + k);
    rhs.rows_mut(0, n).copy_from(normal);
    if !kkt.lu().solve_mut(&mut rhs) {
        return None;
    }
    Some((rhs.rows(0, n).into_owned(), rhs.rows(n, k).into_owned()))
}

/// Whether `normal` lies in the span of the active normals (to 1e-10):
/// the residual of its projection through a QR factorisation of them.
fn dependent(a: &DMatrix<f64>, active: &[Active], normal: &DVector<f64>) -> bool {
    if active.is_empty() {
        return false;
    }
    let (n, k) = (a.ncols(), active.len());
    if k >= n {
        // n independent active normals already span the whole space.
        return true;
    }
    let big_n = DMatrix::from_fn(n, k, |i, j| a[(active[j].row, i)]);
    let q = big_n.qr().q();
    let projected = &q * (q.transpose() * normal);
    (normal - projected).norm() <= 1e-10 * normal.norm()
}

/// The most violated inequality side not already active, signed so it reads `nᵀx ≥ b`.
fn most_violated(
    system: &System,
    x: &DVector<f64>,
    active: &[Active],
    met: &[(usize, f64)],
    tol: f64,
) -> Option<Active> {
    let qp = system.qp;
    let (l, u) = (qp.l(), qp.u());
    let x_norm = x.norm();
    let all_ax = qp.a() * x;
    let mut worst: Option<(f64, Active)> = None;
    for r in 0..qp.m() {
        if l[r] == u[r] {
            continue;
        }
        let ax = all_ax[r];
        for (sign, bound, violation) in [(1.0, l[r], l[r] - ax), (-1.0, u[r], ax - u[r])] {
            if !(bound.is_finite() && worst.map_or(true, |(w, _)| violation > w)) {
                continue;
            }
            let is_active =
                active.iter().any(|c| c.row == r && c.sign == sign) || met.contains(&(r, sign));
            let scale = 1.0 + bound.abs() + system.row_norms[r] * x_norm;
            if !is_active && violation > tol * scale {
                worst = Some((
                    violation,
                    Active {
                        row: r,
                        sign,
                        equality: false,
                    },
                ));
            }
        }
    }
    worst.map(|(_, c)| c)
}
