//! The active-set iterations of Goldfarb–Idnani: the most violated
//! constraint added, a constraint whose multiplier would change sign
//! dropped, linear dependence tested, the final KKT system refined.

use super::*;

/// The QP being solved with what every step reuses: its equilibrated data,
/// the damping `δ` added to `P̃`, the Cholesky factor of `P̃ + δI`, the norms
/// of `Ã`'s rows, and when the solve must end.
pub(super) struct System<'a> {
    /// The problem as given (for the errors).
    pub(super) qp: &'a QpProblem,
    pub(super) data: &'a Scaled,
    /// The linear cost of this run: `q̃`, or the proximal step's.
    pub(super) linear: &'a DVector<f64>,
    pub(super) damping: f64,
    pub(super) chol: &'a DMatrix<f64>,
    pub(super) row_norms: &'a [f64],
    /// The start of the solve and its time limit.
    pub(super) start: Instant,
    pub(super) time_limit: Option<Duration>,
}

/// The mutable state of one active-set run (the [`Workspace`] but its
/// factor and norms, which [`System`] holds).
pub(super) struct Run<'a> {
    pub(super) x: &'a mut DVector<f64>,
    pub(super) ax: &'a mut DVector<f64>,
    pub(super) normal: &'a mut DVector<f64>,
    pub(super) row: &'a mut DVector<f64>,
    pub(super) kkt: &'a mut Kkt,
    pub(super) span: &'a mut Span,
    pub(super) active: &'a mut Vec<Active>,
    pub(super) multipliers: &'a mut Vec<f64>,
    pub(super) met: &'a mut Vec<(usize, f64)>,
    pub(super) pending: &'a mut Vec<usize>,
    pub(super) warm_left: &'a mut Vec<Active>,
}

/// The outer loop of Goldfarb–Idnani: add constraints until none is violated.
pub(super) fn iterate(
    system: &System,
    run: &mut Run,
    settings: &DenseSettings,
) -> Result<u32, SolveError> {
    let qp = system.qp;
    let (n, m) = (qp.n(), qp.m());
    let limit = if settings.max_iter == 0 {
        10 * (n + m) + 100
    } else {
        settings.max_iter
    };
    let mut iterations = 0;
    loop {
        iterations += 1;
        if iterations > limit {
            return Err(failed(qp, format!("no convergence in {limit} iterations")));
        }
        if let Some(time_limit) = system.time_limit {
            if system.start.elapsed() >= time_limit {
                return Err(SolveError::TimeLimit {
                    backend: "dense",
                    limit: time_limit,
                    problem: Box::new(qp.clone()),
                });
            }
        }
        let Some(p) = next_constraint(system, run, settings.tolerance) else {
            break;
        };
        add(system, run, p)?;
    }
    refine(system, run);
    Ok(iterations as u32)
}

/// Rounds of iterative refinement at most.
pub(super) const REFINE_ROUNDS: usize = 3;

/// Iterative refinement of the answer on its final active set: the
/// Goldfarb–Idnani updates `x += t·z` accumulate the error of each
/// direction (`cond(P̃) · ε` on a nearly singular `P̃`), so the KKT system of
/// the active set, `[P̃+δI N; Nᵀ 0][x; −μ] = [−linear; b]`, is factored once
/// and its residual corrected away, for as long as it shrinks. `x` and the
/// multipliers are updated in place; nothing changes when the system is
/// singular.
pub(super) fn refine(system: &System, run: &mut Run) {
    let k = run.active.len();
    if k == 0 {
        // x = −(P̃ + δI)⁻¹ linear, straight from the Cholesky factor.
        return;
    }
    let n = system.data.p.nrows();
    let d = n + k;
    kkt_matrix(system, run.active, run.kkt);
    lu_in_place(&mut run.kkt.lu, d, &mut run.kkt.swaps);
    let mut last = f64::INFINITY;
    for round in 0..=REFINE_ROUNDS {
        let norm = kkt_residual(system, run);
        if !below(norm, last) {
            // The last correction made it worse: undo it.
            if round > 0 {
                run.x.copy_from(&run.kkt.z);
                run.multipliers.copy_from_slice(&run.kkt.r);
            }
            return;
        }
        if round == REFINE_ROUNDS || norm == 0.0 {
            return;
        }
        last = norm;
        let kkt = &mut *run.kkt;
        if !lu_solve(&kkt.lu, d, &kkt.swaps, &mut kkt.rhs) {
            return;
        }
        kkt.z.copy_from(run.x);
        kkt.r.clear();
        kkt.r.extend_from_slice(run.multipliers);
        for (x, dx) in run.x.as_mut_slice().iter_mut().zip(&kkt.rhs[..n]) {
            *x += dx;
        }
        // The unknown is −μ.
        for (mu, dw) in run.multipliers.iter_mut().zip(&kkt.rhs[n..]) {
            *mu -= dw;
        }
    }
}

/// The residual of the active set's KKT system at `(x, −μ)` into
/// `run.kkt.rhs` (`n + k`), and its largest entry.
pub(super) fn kkt_residual(system: &System, run: &mut Run) -> f64 {
    let (p, a, l, u) = (
        &system.data.p,
        &system.data.a,
        &system.data.l,
        &system.data.u,
    );
    let n = p.nrows();
    let rhs = &mut run.kkt.rhs;
    rhs.clear();
    for i in 0..n {
        let mut r = -system.linear[i] - system.damping * run.x[i];
        for j in 0..n {
            r -= p[(i, j)] * run.x[j];
        }
        for (c, &mu) in run.active.iter().zip(run.multipliers.iter()) {
            r += c.sign * a[(c.row, i)] * mu;
        }
        rhs.push(r);
    }
    for c in run.active.iter() {
        let bound = if c.sign > 0.0 { l[c.row] } else { u[c.row] };
        let mut r = c.sign * bound;
        for i in 0..n {
            r -= c.sign * a[(c.row, i)] * run.x[i];
        }
        rhs.push(r);
    }
    rhs.iter().fold(0.0, |w: f64, v| w.max(v.abs()))
}

/// The constraint to add: the next equality, else a violated inequality of
/// the warm start, else the most violated one; `None` when `x` is optimal.
pub(super) fn next_constraint(system: &System, run: &mut Run, tol: f64) -> Option<Active> {
    let (a, l, u) = (&system.data.a, &system.data.l, &system.data.u);
    let x = &*run.x;
    if let Some(r) = run.pending.pop() {
        // aᵀx summed left to right (as nalgebra's dot of two row vectors).
        let ax = (0..x.len()).fold(0.0, |sum, j| sum + a[(r, j)] * x[j]);
        let s = ax - u[r];
        return Some(Active {
            row: r,
            sign: if s > 0.0 { -1.0 } else { 1.0 },
            equality: true,
        });
    }
    // Warm start: the last solve's active constraints first (the choice of
    // violated constraint to add never changes the optimum GI reaches, only
    // how fast it gets there).
    let row = &mut *run.row;
    let mut violated = |c: &Active| {
        let ax = row_dot(a, c.row, x, row);
        let (v, b) = if c.sign > 0.0 {
            (l[c.row] - ax, l[c.row])
        } else {
            (ax - u[c.row], u[c.row])
        };
        v > tol * (1.0 + b.abs())
    };
    let (active, met) = (&*run.active, &*run.met);
    run.warm_left
        .iter()
        .position(|c| violated(c) && !active.contains(c) && !met.contains(&(c.row, c.sign)))
        .map(|i| run.warm_left.remove(i))
        .or_else(|| most_violated(system, x, run.ax, active, met, tol))
}

/// Adds constraint `p` to the active set, dropping blocking inequalities
/// on the way (partial steps), or records it as met when it is a
/// combination of the active ones; a contradiction is infeasibility.
pub(super) fn add(system: &System, run: &mut Run, p: Active) -> Result<(), SolveError> {
    let qp = system.qp;
    let (a, l, u) = (&system.data.a, &system.data.l, &system.data.u);
    for (dst, src) in run.normal.as_mut_slice().iter_mut().zip(row(a, p.row)) {
        *dst = src * p.sign;
    }
    let normal = &*run.normal;
    let bound = p.sign * if p.sign > 0.0 { l[p.row] } else { u[p.row] };
    let mut added = 0.0;
    loop {
        if !directions(system, run.active, normal, run.kkt) {
            return Err(failed(qp, "the active set became singular".into()));
        }
        let (z, r) = (&run.kkt.z, &run.kkt.r);
        let slack = normal.dot(run.x) - bound;
        // Dual step: the largest t keeping inequality multipliers ≥ 0.
        let mut t1 = f64::INFINITY;
        let mut drop = None;
        for (j, c) in run.active.iter().enumerate() {
            if !c.equality && r[j] > 0.0 {
                let t = run.multipliers[j] / r[j];
                if t < t1 {
                    t1 = t;
                    drop = Some(j);
                }
            }
        }
        // z is zero when n is a combination of the active normals
        // (measured in plain Euclidean terms, not through P⁻¹).
        let zn = z.dot(normal);
        let t2 = if zn > 0.0 && !dependent(a, run.active, normal, run.span) {
            -slack / zn
        } else {
            f64::INFINITY
        };
        let t = t1.min(t2);
        if !t.is_finite() {
            // n is a combination of the active normals: a redundant
            // constraint already met is skipped; one that is not met
            // contradicts them.
            if slack.abs() <= 1e-8 * (1.0 + bound.abs() + normal.norm() * run.x.norm()) {
                run.met.push((p.row, p.sign));
                return Ok(());
            }
            return Err(SolveError::Infeasible {
                backend: "dense",
                problem: Box::new(qp.clone()),
            });
        }
        if t2.is_finite() {
            run.x.axpy(t, z, 1.0);
        }
        for (mu, rj) in run.multipliers.iter_mut().zip(r.iter()) {
            *mu -= t * rj;
        }
        added += t;
        run.met.clear();
        if t2 <= t1 {
            run.active.push(p);
            run.multipliers.push(added);
            return Ok(());
        }
        // Partial step: drop the blocking constraint and try again.
        if let Some(j) = drop {
            run.active.remove(j);
            run.multipliers.remove(j);
        }
    }
}

/// Householder QR of the active normals, for [`dependent`].
#[derive(Debug, Clone, Default)]
pub(super) struct Span {
    /// `n × k`, column-major: the normals, then the reflectors below the diagonal.
    pub(super) qr: Vec<f64>,
    /// The normal being tested, reflected (`n`).
    pub(super) w: Vec<f64>,
}

/// Whether `normal` lies in the span of the active normals (to 1e-10):
/// the residual of its projection, `‖(Qᵀn)ₖ..‖` through a Householder QR of them.
pub(super) fn dependent(
    a: &DMatrix<f64>,
    active: &[Active],
    normal: &DVector<f64>,
    span: &mut Span,
) -> bool {
    if active.is_empty() {
        return false;
    }
    let (n, k) = (a.ncols(), active.len());
    if k >= n {
        // n independent active normals already span the whole space.
        return true;
    }
    span.qr.clear();
    for c in active {
        span.qr.extend(row(a, c.row));
    }
    span.w.clear();
    span.w.extend_from_slice(normal.as_slice());
    let (qr, w) = (&mut span.qr[..], &mut span.w[..]);
    for j in 0..k {
        // The reflector v = x − αe₁ of column j below row j, α = −sign(x₀)‖x‖.
        let col = j * n;
        let norm = qr[col + j..col + n]
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if qr[col + j] > 0.0 { -norm } else { norm };
        qr[col + j] -= alpha;
        let vv = qr[col + j..col + n].iter().map(|v| v * v).sum::<f64>();
        if vv == 0.0 {
            continue;
        }
        let (v, rest) = qr[col..].split_at_mut(n);
        let v = &v[j..];
        let reflect = |y: &mut [f64]| {
            let s = 2.0 * v.iter().zip(y.iter()).map(|(a, b)| a * b).sum::<f64>() / vv;
            for (yi, vi) in y.iter_mut().zip(v) {
                *yi -= s * vi;
            }
        };
        for c in 0..k - j - 1 {
            reflect(&mut rest[c * n + j..c * n + n]);
        }
        reflect(&mut w[j..]);
    }
    let residual = w[k..].iter().map(|v| v * v).sum::<f64>().sqrt();
    residual <= 1e-10 * normal.norm()
}

/// [`QpProblem::row_dot`] `(Ax)_row` without its allocation: the row is
/// copied into `buffer` (`n`), then dotted with `x` as two columns.
pub(super) fn row_dot(
    a: &DMatrix<f64>,
    row: usize,
    x: &DVector<f64>,
    buffer: &mut DVector<f64>,
) -> f64 {
    for (dst, src) in buffer.as_mut_slice().iter_mut().zip(self::row(a, row)) {
        *dst = src;
    }
    buffer.dot(x)
}

/// The entries of row `r` of a column-major matrix, in column order (every
/// `nrows`-th entry from `r`).
pub(super) fn row(a: &DMatrix<f64>, r: usize) -> impl Iterator<Item = f64> + '_ {
    a.as_slice()
        .iter()
        .skip(r)
        .step_by(a.nrows().max(1))
        .copied()
}

/// The most violated inequality side not already active, signed so it
/// reads `nᵀx ≥ b` (`ax` is a buffer for `Ax`).
pub(super) fn most_violated(
    system: &System,
    x: &DVector<f64>,
    ax: &mut DVector<f64>,
    active: &[Active],
    met: &[(usize, f64)],
    tol: f64,
) -> Option<Active> {
    let (a, l, u) = (&system.data.a, &system.data.l, &system.data.u);
    let x_norm = x.norm();
    system.data.a_mul(a, x, ax);
    let mut worst: Option<(f64, Active)> = None;
    for r in 0..a.nrows() {
        if l[r] == u[r] {
            continue;
        }
        let ax = ax[r];
        for (sign, bound, violation) in [(1.0, l[r], l[r] - ax), (-1.0, u[r], ax - u[r])] {
            // A side met (violation ≤ 0) is below any threshold `tol · scale ≥ 0`.
            let candidate = violation > 0.0 || tol < 0.0;
            if !(candidate && bound.is_finite() && worst.is_none_or(|(w, _)| violation > w)) {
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
