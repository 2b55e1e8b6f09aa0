//! A dense dual active-set backend (Goldfarb–Idnani, 1983) on nalgebra, for
//! the small dense QPs of control: `½xᵀPx + qᵀx`, `l ≤ Ax ≤ u`.
//!
//! The method starts from the unconstrained minimum `x = −P⁻¹q` and adds the
//! most violated constraint at each step, keeping the dual iterate feasible;
//! a constraint whose multiplier would change sign is dropped. Equalities
//! are added first and never dropped. The unconstrained minimum comes from
//! the Cholesky factor of `P`; each step's primal and dual directions from
//! the active set's KKT system `[P N; Nᵀ 0]`, LU-factored; the final active
//! set's KKT system is refined iteratively. So the answer is exact to
//! rounding where the optimum is unique.
//!
//! The method runs on an *equilibrated* copy of the problem: Ruiz scaling
//! of the KKT matrix `[P Aᵀ; A 0]` by powers of two (exact in floating
//! point), `P̃ = DPD`, `q̃ = Dq`, `Ã = EAD`, bounds `E·l`, `E·u`, and
//! `x = Dx̃`. Every tolerance below (the singularity test of `P`, the damping,
//! the violation and redundancy tests) is thereby relative to the problem's
//! own scale instead of to 1: a `P = diag(1e12, 1e-12)` is the identity to
//! the method, not a singular matrix to damp by `1e4`.
//!
//! Every answer is checked before it is handed out: stationarity
//! (`P̃x̃ + q̃ = Ãᵀỹ`), primal feasibility, the signs of the multipliers and
//! complementarity, relative to the size of their terms (stationarity and
//! the multipliers to `1e-6`, feasibility and complementarity to `1e-7` of
//! the sums, or to rounding of their terms before they cancel; the checks
//! are invariant under the scaling). An answer that fails one is a
//! [`SolveError::Failed`] naming the condition, never a `Solved`: this
//! backend is the reference the others are measured against.
//!
//! A positive *semi*definite `P` (a priority level of slacks alone) is
//! solved by proximal-point iterations on `P̃ + δI`, `δ = 1e-8 · max P̃ᵢᵢ`,
//! which converge to an optimum (the one nearest the origin along `P`'s null
//! space); iterates running off to infinity mean the problem is unbounded.
//! Steps that repeat are a drift along a flat direction of `P̃`: with a
//! residual within the optimality check's tolerance they end the iterations
//! (such a drift would run all 200 steps for a relative cost change of
//! about 1e-7 while `x` grows along the flat direction: the PR2 arms'
//! self-motion, which their tasks do not see); with a larger one the iterate goes straight to the
//! first row that would stop the drift. A `P`
//! that is not PSD was refused by [`QpProblem::new`] or fails to factor here
//! (a stage's level QP, refreshed in place, is PSD by construction).
//!
//! Every buffer a solve needs (the Cholesky factor, the KKT matrix and its
//! LU factors, the active set, the iterates) lives in a [`Dense`] and is
//! sized on the first solve of a size: a steady-state solve into a kept
//! answer ([`QpSolver::solve_into`]) allocates nothing. The factorisations repeat nalgebra's operations in
//! the same order, so the answers are those of nalgebra's `Cholesky` and
//! `LU` to the last bit.

use nalgebra::{DMatrix, DVector};
use qpstack_core::linalg::{cholesky_in_place, cholesky_solve};
use qpstack_core::numeric::nan_max;
use qpstack_core::{QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
use std::time::{Duration, Instant};

mod active_set;
mod checks;
mod kkt;
mod scaling;
mod workspace;

use active_set::{iterate, Run, Span, System};
use checks::{amax, below, failed, kkt_error, objective, violation};
use kkt::{directions, factor, kkt_matrix, lu_in_place, lu_solve, Kkt};
use scaling::Scaled;
use workspace::{reserve, Active, Proximal, WarmStart, Workspace};

/// Relative damping added to a singular `P`.
const DAMPING: f64 = 1e-8;

/// Proximal-point steps allowed on a semidefinite `P`.
const PROXIMAL_STEPS: usize = 200;

/// Passes of Ruiz equilibration at most (each halves the spread of the
/// rows' and columns' norms, in the log).
const RUIZ_PASSES: usize = 40;

/// The largest scale factor one Ruiz pass applies, as a power of two.
const RUIZ_STEP: i32 = 32;

/// The optimality conditions an answer must meet, relative to the data:
/// far below any wrong answer (the badly scaled example of the issue missed
/// by 1e0), above the rounding a degenerate level's answer carries (1.3e-7
/// seen on a PR2 tick under a random wrench).
const KKT_TOLERANCE: f64 = 1e-6;

/// The proximal iterations stop when a step moves the cost by less than
/// this, relative to the stationarity terms.
const PROXIMAL_STOP: f64 = 1e-9;

/// A drifting proximal iteration (the same step again and again along a
/// flat direction of `P̃`) stops once its residual `δ·‖x − x_k‖` is this
/// fraction of the terms: half of [`KKT_TOLERANCE`], so the answer passes
/// the optimality check.
const DRIFT_STOP: f64 = 5e-7;

/// Primal feasibility and complementarity, relative to a row's terms: the
/// active set skips a violated side that the active rows already imply to
/// 1e-8 (a redundant row), so rows hold to that, not to rounding.
const PRIMAL_TOLERANCE: f64 = 1e-7;

/// Relative rounding error allowed against the terms of a sum before they cancel.
const ROUNDING: f64 = 1e-15;

/// Relative rounding error allowed in a row at the size `x` was solved at
/// (a few hundred ε: the active set's factorisations carry their condition).
const SOLVE_ROUNDING: f64 = 1e-13;

/// Settings of the dense backend.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSettings {
    /// Iteration limit (default `10 (n + m) + 100`, at 0).
    pub max_iter: usize,
    /// A constraint of the equilibrated problem counts as violated beyond
    /// `tolerance · (1 + |bound| + ‖row‖‖x‖)` (default 1e-12).
    pub tolerance: f64,
    /// Wall-clock limit of a solve (default none): the clock is read at
    /// every active-set step, and reaching it is [`SolveError::TimeLimit`].
    pub time_limit: Option<Duration>,
}

impl Default for DenseSettings {
    fn default() -> Self {
        Self {
            max_iter: 0,
            tolerance: 1e-12,
            time_limit: None,
        }
    }
}

/// The dense active-set backend.
#[derive(Debug, Clone, Default)]
pub struct Dense {
    settings: DenseSettings,
    /// The last solve's active inequalities, tried first next time.
    warm: WarmStart,
    /// The buffers of one active-set run.
    ws: Workspace,
    /// The proximal iterations' own buffers.
    prox: Proximal,
    /// The size `(n, m)` the three above are for.
    current: Option<(usize, usize)>,
    /// The buffers and warm starts of the other sizes met lately (a stage
    /// solves its priority levels, of different sizes, with one backend):
    /// each level keeps its own warm start and nothing is reallocated.
    parked: Vec<Parked>,
    /// The equilibrated problem the iterations run on.
    scaled: Scaled,
}

/// The buffers of one problem size, set aside while another is solved.
#[derive(Debug, Clone)]
struct Parked {
    size: (usize, usize),
    warm: WarmStart,
    ws: Workspace,
    prox: Proximal,
    scaled: Scaled,
}

/// How many problem sizes a [`Dense`] keeps buffers for.
const SIZES_KEPT: usize = 8;

impl Dense {
    /// A backend with these settings.
    pub fn new(settings: DenseSettings) -> Self {
        Self {
            settings,
            ..Self::default()
        }
    }
}

impl QpSolver for Dense {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, SolveError> {
        let mut out = QpSolution::default();
        self.solve_into(qp, &mut out)?;
        Ok(out)
    }

    fn solve_into(&mut self, qp: &QpProblem, out: &mut QpSolution) -> Result<(), SolveError> {
        let start = Instant::now();
        let failed = |reason: String| SolveError::Failed {
            backend: "dense",
            reason,
            problem: Box::new(qp.clone()),
        };
        let (n, m) = (qp.n(), qp.m());
        self.select((n, m));
        self.ws.resize(n, m);
        self.scaled.equilibrate(qp);
        let damping = factor(&self.scaled.p, &mut self.ws.chol)
            .ok_or_else(|| failed("P could not be factored".into()))?;
        self.scaled.row_norms_into(&mut self.ws.row_norms);
        let (iterations, status, proximal) = if damping == 0.0 {
            let it = self.active_set(qp, damping, None, start)?;
            (it, QpStatus::Solved, false)
        } else {
            let (it, status) = self.proximal(qp, damping, start)?;
            (it, status, true)
        };
        let ws = &mut self.ws;
        let x = if proximal { &self.prox.x } else { &ws.x };
        // Never hand back a wrong answer: one that misses an optimality
        // condition is a failure, not a solution.
        let buffers = (&mut ws.px, &mut ws.aty, &mut ws.residual, &mut ws.ax);
        if let Some(why) = kkt_error(&self.scaled, x, &ws.active, &ws.multipliers, buffers) {
            return Err(failed(format!(
                "the answer misses the optimality conditions ({why}): the problem is too \
                 ill-conditioned for double precision"
            )));
        }
        // Back from the equilibrated problem, into the caller's answer.
        if out.x.len() != n {
            out.x = DVector::zeros(n);
        }
        out.x.copy_from(x);
        out.x.component_mul_assign(&self.scaled.d);
        let violation = violation(&self.scaled, qp, &out.x, &mut ws.ax);
        if violation.is_nan() || violation > 1e-7 * (1.0 + amax(&out.x)) {
            return Err(failed(format!(
                "lost feasibility (violation {violation:e}) on an ill-conditioned problem"
            )));
        }
        out.objective = objective(qp.p(), qp.q(), &out.x, &mut ws.px);
        out.status = status;
        out.iterations = iterations;
        out.solve_time = start.elapsed();
        Ok(())
    }
}

impl Dense {
    /// Makes the buffers and warm start of size `size` the current ones,
    /// parking the others (no allocation once every size has been met).
    fn select(&mut self, size: (usize, usize)) {
        if self.current == Some(size) {
            return;
        }
        let found = self.parked.iter().position(|p| p.size == size);
        let mut incoming = match found {
            Some(i) => self.parked.swap_remove(i),
            None => Parked {
                size,
                warm: WarmStart::default(),
                ws: Workspace::default(),
                prox: Proximal::default(),
                scaled: Scaled::default(),
            },
        };
        std::mem::swap(&mut self.warm, &mut incoming.warm);
        std::mem::swap(&mut self.ws, &mut incoming.ws);
        std::mem::swap(&mut self.prox, &mut incoming.prox);
        std::mem::swap(&mut self.scaled, &mut incoming.scaled);
        if let Some(old) = self.current.replace(size) {
            incoming.size = old;
            if self.parked.len() >= SIZES_KEPT {
                self.parked.remove(0);
            }
            self.parked.push(incoming);
        }
    }

    /// Proximal-point iterations for a semidefinite `P`: the damped problem
    /// `min ½xᵀPx + qᵀx + ½δ‖x − x_k‖²` again and again, which converges to an
    /// optimum of the real one; iterates running off to infinity mean the cost
    /// falls without bound along `P`'s null space. The answer is left in
    /// `self.prox.x`.
    fn proximal(
        &mut self,
        qp: &QpProblem,
        damping: f64,
        start: Instant,
    ) -> Result<(u32, QpStatus), SolveError> {
        let (n, m) = (qp.n(), qp.m());
        let prox = &mut self.prox;
        for (v, len) in [
            (&mut prox.x, n),
            (&mut prox.linear, n),
            (&mut prox.step, n),
            (&mut prox.last_step, n),
            (&mut prox.a_step, m),
        ] {
            if v.len() != len {
                *v = DVector::zeros(len);
            }
        }
        self.prox.x.as_mut_slice().fill(0.0);
        let mut iterations = 0;
        let mut converged = false;
        for k in 0..PROXIMAL_STEPS {
            self.prox.linear.copy_from(&self.scaled.q);
            self.prox.linear.axpy(-damping, &self.prox.x, 1.0);
            let linear = std::mem::replace(&mut self.prox.linear, DVector::zeros(0));
            let result = self.active_set(qp, damping, Some(&linear), start);
            self.prox.linear = linear;
            iterations += result?;
            // The new iterate is in self.ws.x, the last one in self.prox.x.
            let next = &self.ws.x;
            let Proximal {
                x: last,
                step: d,
                last_step: last_d,
                ..
            } = &mut self.prox;
            for (d, (a, b)) in d
                .as_mut_slice()
                .iter_mut()
                .zip(next.iter().zip(last.iter()))
            {
                *d = a - b;
            }
            let step = amax(d);
            // Nearly the same step twice (to a tenth): a contraction
            // δ/(λ + δ) above 0.9 leaves only curvatures λ below δ/10
            // (1e-9 of P̃'s scale, numerically flat), so x is drifting along
            // a flat direction of P̃ with the slope δ·‖x − x_k‖ (the whole
            // stationarity residual). Below DRIFT_STOP x is optimal as far
            // as the optimality check can tell; above, the drift goes on
            // until a row stops it.
            let repeats = k > 0
                && (d.as_slice().iter().zip(last_d.as_slice()))
                    .all(|(a, b)| (a - b).abs() <= 0.1 * step);
            std::mem::swap(d, last_d);
            // P̃x for the convergence test below.
            self.scaled.p.mul_to(next, &mut self.ws.px);
            std::mem::swap(&mut self.prox.x, &mut self.ws.x);
            let x = &self.prox.x;
            if amax(x) > 1e7 * (1.0 + amax(&self.scaled.q)) {
                return Err(SolveError::Unbounded {
                    backend: "dense",
                    problem: Box::new(qp.clone()),
                });
            }
            // Converged when x stops moving relative to itself (an optimum of
            // size 1e-18, of a q of 1e-13, is not converged after one step), or
            // when what the proximal term leaves in the stationarity,
            // δ·‖x − x_k‖, is far below the optimality check's tolerance.
            let terms = amax(&self.scaled.q).max(amax(&self.ws.px));
            let drift = repeats && damping * step <= DRIFT_STOP * terms;
            if step <= 1e-10 * amax(x) || damping * step <= PROXIMAL_STOP * terms || drift {
                converged = true;
                break;
            }
            if repeats {
                // A drift with a slope above that runs on, the same step each
                // time, until a row stops it: go there at once (the steps
                // would end on that row after as many active-set runs).
                let Proximal {
                    x,
                    last_step: d,
                    a_step,
                    ..
                } = &mut self.prox;
                let (active, ax) = (&self.ws.active, &mut self.ws.ax);
                if let Some(t) = self.scaled.blocking(x, d, active, ax, a_step) {
                    x.axpy(t, d, 1.0);
                }
            }
        }
        // Every proximal iterate is feasible; one still moving after all
        // the steps is returned as almost solved.
        let status = if converged {
            QpStatus::Solved
        } else {
            QpStatus::AlmostSolved
        };
        Ok((iterations, status))
    }

    /// The Goldfarb–Idnani iterations for `½x̃ᵀ(P̃ + δI)x̃ + linearᵀx̃`
    /// (`linear = q̃` when `None`) on the equilibrated problem, with
    /// `P̃ + δI` already factored into `self.ws.chol`. The answer is left in
    /// `self.ws.x`; the iterations are returned.
    fn active_set(
        &mut self,
        qp: &QpProblem,
        damping: f64,
        linear: Option<&DVector<f64>>,
        start: Instant,
    ) -> Result<u32, SolveError> {
        let (n, m) = (qp.n(), qp.m());
        let ws = &mut self.ws;
        let data = &self.scaled;
        let system = System {
            qp,
            data,
            linear: linear.unwrap_or(&data.q),
            damping,
            chol: &ws.chol,
            row_norms: &ws.row_norms,
            start,
            time_limit: self.settings.time_limit,
        };
        let mut run = Run {
            x: &mut ws.x,
            ax: &mut ws.ax,
            normal: &mut ws.normal,
            row: &mut ws.row,
            kkt: &mut ws.kkt,
            span: &mut ws.span,
            active: &mut ws.active,
            multipliers: &mut ws.multipliers,
            met: &mut ws.met,
            pending: &mut ws.pending,
            warm_left: &mut ws.warm_left,
        };
        // x = −(P + δI)⁻¹ linear, the unconstrained minimum.
        run.x.copy_from(linear.unwrap_or(&data.q));
        cholesky_solve(system.chol, run.x);
        run.x.neg_mut();
        run.active.clear();
        run.multipliers.clear();
        run.met.clear();
        // Equalities first, each added with the sign that makes it violated.
        run.pending.clear();
        let (l, u) = (&data.l, &data.u);
        run.pending.extend((0..m).filter(|&r| l[r] == u[r]));
        run.warm_left.clear();
        if self.warm.size == Some((n, m)) {
            run.warm_left.extend_from_slice(&self.warm.set);
        }
        let iterations = iterate(&system, &mut run, &self.settings)?;
        self.warm.size = Some((n, m));
        self.warm.set.clear();
        self.warm
            .set
            .extend(run.active.iter().filter(|c| !c.equality).copied());
        Ok(iterations)
    }
}

#[cfg(test)]
mod tests {
    use super::scaling::ruiz_factor;
    use super::*;

    /// The factor as defined: `2^clamp(round(−½·log2 norm))`.
    fn by_formula(norm: f64) -> f64 {
        if norm == 0.0 || !norm.is_finite() {
            return 1.0;
        }
        let k = (-0.5 * norm.log2()).round() as i32;
        2f64.powi(k.clamp(-RUIZ_STEP, RUIZ_STEP))
    }

    /// `min ½‖x‖² − x₀ − x₁` s.t. `x₀ ≤ 0.5`, equilibrated (its factors
    /// are all 1): the optimum `(0.5, 1)` with the row active, `μ = 0.5`.
    fn kkt_of(x: [f64; 2], mu: f64) -> Option<String> {
        let qp = QpProblem::new(
            DMatrix::identity(2, 2),
            DVector::from_vec(vec![-1.0, -1.0]),
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            DVector::from_vec(vec![f64::NEG_INFINITY]),
            DVector::from_vec(vec![0.5]),
        )
        .unwrap();
        let mut scaled = Scaled::default();
        scaled.equilibrate(&qp);
        assert_eq!(scaled.d.as_slice(), [1.0, 1.0], "nothing to equilibrate");
        let upper = Active {
            row: 0,
            sign: -1.0,
            equality: false,
        };
        let (mut px, mut aty, mut r) = (DVector::zeros(2), DVector::zeros(2), DVector::zeros(2));
        let mut ax = DVector::zeros(1);
        let x = DVector::from_vec(x.to_vec());
        kkt_error(
            &scaled,
            &x,
            &[upper],
            &[mu],
            (&mut px, &mut aty, &mut r, &mut ax),
        )
    }

    #[test]
    fn the_optimality_check_refuses_an_answer_a_little_off() {
        assert_eq!(kkt_of([0.5, 1.0], 0.5), None, "the optimum passes");
        // 1e-4 off in stationarity or 1e-5 past the row: far below a wrong
        // answer's miss, far above rounding. A looser tolerance (1e-2 for
        // the conditions, 1e-3 for the rows) let these through.
        let off = kkt_of([0.5, 1.0 + 1e-4], 0.5).unwrap();
        assert!(off.contains("stationarity"), "{off}");
        let past = kkt_of([0.5 + 1e-5, 1.0], 0.5 - 1e-5).unwrap();
        assert!(past.contains("row 0 is violated"), "{past}");
        let sign = kkt_of([0.5, 1.0], -0.5).unwrap();
        assert!(
            sign.contains("stationarity") || sign.contains("wrong sign"),
            "{sign}"
        );
    }

    #[test]
    fn the_ruiz_factor_from_exponent_bits_equals_the_formula() {
        let subnormal = [5e-324, 1e-320, f64::MIN_POSITIVE / 3.0];
        let mut norms = vec![0.0, f64::MAX, f64::INFINITY, f64::NAN];
        norms.extend(subnormal);
        // Every normal power of two, its neighbours in floating point and
        // points between, where a rounding boundary of the formula lies.
        for e in -1022..1024 {
            let p = 2f64.powi(e);
            let (up, down) = (
                f64::from_bits(p.to_bits() + 1),
                f64::from_bits(p.to_bits() - 1),
            );
            norms.extend([p, up, down, p * (1.0 + 1e-10), p * (2.0 - 1e-10)]);
            norms.extend([p * 1.5, p * 1.25, p * 1.999_999, p * 1.000_001]);
        }
        // A sweep of ordinary magnitudes.
        let mut x = 1e-30;
        while x < 1e30 {
            norms.push(x);
            x *= 1.001_37;
        }
        for norm in norms {
            assert_eq!(
                ruiz_factor(norm).to_bits(),
                by_formula(norm).to_bits(),
                "norm {norm:e}"
            );
        }
    }
}
