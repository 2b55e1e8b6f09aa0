//! What every answer is checked against before it is handed out:
//! stationarity, primal feasibility, the multipliers' signs and
//! complementarity, each relative to the size of its terms.

use super::*;

/// A numerical failure of the dense backend on `qp`.
pub(super) fn failed(qp: &QpProblem, reason: String) -> SolveError {
    SolveError::Failed {
        backend: "dense",
        reason,
        problem: Box::new(qp.clone()),
    }
}

/// [`QpProblem::objective`] `½xᵀPx + qᵀx` with a buffer for `Px` (`n`).
pub(super) fn objective(
    p: &DMatrix<f64>,
    q: &DVector<f64>,
    x: &DVector<f64>,
    px: &mut DVector<f64>,
) -> f64 {
    p.mul_to(x, px);
    0.5 * x.dot(px) + q.dot(x)
}

/// [`QpProblem::violation`] of `x` with a buffer for `Ax` (`m`), over `A`'s nonzeros.
pub(super) fn violation(
    data: &Scaled,
    qp: &QpProblem,
    x: &DVector<f64>,
    ax: &mut DVector<f64>,
) -> f64 {
    let (l, u) = (qp.l(), qp.u());
    data.a_mul(qp.a(), x, ax);
    (0..qp.m())
        .map(|i| {
            if ax[i].is_nan() {
                f64::NAN
            } else {
                (l[i] - ax[i]).max(ax[i] - u[i]).max(0.0)
            }
        })
        .fold(0.0, nan_max)
}

/// The first optimality condition the answer `x` (of the equilibrated
/// problem, with the active set and multipliers the iterations ended with)
/// misses by more than [`KKT_TOLERANCE`] relative to the size of its terms,
/// as a sentence; `None` when it meets them all. The conditions of the
/// problem `min ½xᵀPx + qᵀx, l ≤ Ax ≤ u` with `y = Σ μ·sign·e_row`:
/// stationarity `Px + q = Aᵀy`, primal feasibility, `μ ≥ 0` on active
/// inequalities, and complementarity (a side with `μ ≠ 0` holds with equality).
/// The buffers are `Px`, `Aᵀy`, the residual (`n`) and `Ax` (`m`).
pub(super) fn kkt_error(
    data: &Scaled,
    x: &DVector<f64>,
    active: &[Active],
    multipliers: &[f64],
    (px, aty, residual, ax): (
        &mut DVector<f64>,
        &mut DVector<f64>,
        &mut DVector<f64>,
        &mut DVector<f64>,
    ),
) -> Option<String> {
    let (p, q, a, l, u) = (&data.p, &data.q, &data.a, &data.l, &data.u);
    let tol = KKT_TOLERANCE;
    if x.as_slice().iter().any(|v| !v.is_finite()) {
        return Some("x is not finite".into());
    }
    p.mul_to(x, px);
    aty.as_mut_slice().fill(0.0);
    for (c, &mu) in active.iter().zip(multipliers) {
        for (j, v) in aty.as_mut_slice().iter_mut().enumerate() {
            *v += mu * c.sign * a[(c.row, j)];
        }
    }
    residual.copy_from(px);
    *residual += q;
    *residual -= &*aty;
    let stationarity = amax(residual);
    // The residual must be small against the sums' values, or at rounding
    // level (ROUNDING) against their terms before they cancel,
    // max_j Σ|P̃ⱼₖx̃ₖ| + |q̃ⱼ| + Σ|ãᵣⱼỹᵣ| (an optimum x ≈ 0 of a q ≈ 1e-13),
    // each row's sum taken in that order, column by column of P̃ and Ã
    // into the residual's buffer.
    let n = x.len();
    let terms = residual.as_mut_slice();
    for (t, v) in terms.iter_mut().zip(q.as_slice()) {
        *t = v.abs();
    }
    for (column, &xk) in p.as_slice().chunks_exact(n.max(1)).zip(x.as_slice()) {
        for (t, v) in terms.iter_mut().zip(column) {
            *t += (v * xk).abs();
        }
    }
    for (c, &mu) in active.iter().zip(multipliers) {
        for (j, t) in terms.iter_mut().enumerate() {
            *t += (mu * a[(c.row, j)]).abs();
        }
    }
    let terms_size = terms.iter().fold(0.0, |w: f64, &t| w.max(t));
    let size = (amax(px).max(amax(q)).max(amax(aty)) * tol).max(terms_size * ROUNDING) / tol;
    if !at_most(stationarity, tol * size) {
        return Some(format!(
            "stationarity residual {stationarity:.1e} against terms of size {size:.1e}"
        ));
    }
    // A wrong sign counts when its term μ·ãᵣ is not negligible in the sums.
    if let Some((c, mu)) = active
        .iter()
        .zip(multipliers)
        .find(|(c, &mu)| !c.equality && !at_most(-mu * data.norm_e[c.row], tol * size))
    {
        return Some(format!(
            "the multiplier of row {} is {mu:.1e}, of the wrong sign",
            c.row
        ));
    }
    data.a_mul(a, x, ax);
    let x_max = amax(x);
    // The size x is computed at: its own, or the step −P̃⁻¹q̃ it is solved
    // from (about ‖q̃‖/max P̃ᵢᵢ), whose rounding it carries even where the
    // active rows pin it near 0 (a joint stopped at a position damper).
    let p_max = (0..n).fold(0.0, |w: f64, i| w.max(p[(i, i)]));
    let x_solved = if p_max > 0.0 { amax(q) / p_max } else { 0.0 };
    // A row's terms: its own size times x's, or its bound; or the rounding
    // of the row at the size x was solved at.
    let scale = |r: usize, bound: f64| (data.norm_e[r] * x_max).max(bound.abs());
    let tolerance = |r: usize, bound: f64| {
        (PRIMAL_TOLERANCE * scale(r, bound)).max(SOLVE_ROUNDING * data.norm_e[r] * x_solved)
    };
    for r in 0..a.nrows() {
        for (excess, bound) in [(l[r] - ax[r], l[r]), (ax[r] - u[r], u[r])] {
            if bound.is_finite() && !at_most(excess, tolerance(r, bound)) {
                return Some(format!(
                    "row {r} is violated by {excess:.1e} against terms of size {:.1e}",
                    scale(r, bound)
                ));
            }
        }
    }
    for (c, &mu) in active.iter().zip(multipliers) {
        let bound = if c.sign > 0.0 { l[c.row] } else { u[c.row] };
        let slack = (ax[c.row] - bound).abs();
        if mu != 0.0 && !at_most(slack, tolerance(c.row, bound)) {
            return Some(format!(
                "row {} has multiplier {mu:.1e} but is {slack:.1e} off its bound",
                c.row
            ));
        }
    }
    None
}

/// The largest `|vᵢ|` (0 when empty), nalgebra's `amax` over the slice.
pub(super) fn amax(v: &DVector<f64>) -> f64 {
    v.as_slice().iter().fold(0.0, |w: f64, x| w.max(x.abs()))
}

/// `value ≤ limit`, false when either is NaN (a NaN fails every test).
pub(super) fn at_most(value: f64, limit: f64) -> bool {
    value <= limit
}

/// `value < limit`, false when either is NaN.
pub(super) fn below(value: f64, limit: f64) -> bool {
    value < limit
}
