//! The linear algebra of a step: the Cholesky factor of `P̃ + δI`, the
//! active set's KKT matrix `[P N; Nᵀ 0]` and its LU factors.

use super::*;

/// Factors `P` into `chol` (`n × n`) and returns the damping used: 0, or
/// `δ` when `P` is only semidefinite (then `chol` holds `P + δI`'s factor).
pub(super) fn factor(p: &DMatrix<f64>, chol: &mut DMatrix<f64>) -> Option<f64> {
    let n = p.nrows();
    chol.copy_from(p);
    if cholesky_in_place(chol) {
        // The diagonal's extremes, as nalgebra's min/max (0 when empty).
        let d = |i: usize| chol[(i, i)];
        let (lo, hi) = if n == 0 {
            (0.0, 0.0)
        } else {
            (1..n).fold((d(0), d(0)), |(lo, hi), i| (lo.min(d(i)), hi.max(d(i))))
        };
        if lo > 1e-7 * hi.max(1e-300) {
            return Some(0.0);
        }
    }
    let amax = (0..n).fold(0.0, |w: f64, i| w.max(p[(i, i)].abs()));
    let delta = DAMPING * amax.max(1.0);
    let columns = chol.as_mut_slice().chunks_exact_mut(n.max(1));
    for (j, (to, from)) in columns.zip(p.as_slice().chunks_exact(n.max(1))).enumerate() {
        for (i, (c, &v)) in to.iter_mut().zip(from).enumerate() {
            // As `P + I·δ`: δ on the diagonal, +0 elsewhere.
            *c = v + if i == j { delta } else { 0.0 };
        }
    }
    cholesky_in_place(chol).then_some(delta)
}

/// The KKT matrix of [`directions`] factored in place, and its solution.
#[derive(Debug, Clone)]
pub(super) struct Kkt {
    /// `(n + k)²` entries, column-major: the matrix, then its LU factors.
    pub(super) lu: Vec<f64>,
    /// The row swaps of partial pivoting, in order.
    pub(super) swaps: Vec<(usize, usize)>,
    /// Right-hand side, then solution (`n + k`).
    pub(super) rhs: Vec<f64>,
    /// The primal direction (`n`).
    pub(super) z: DVector<f64>,
    /// The dual direction (`k`).
    pub(super) r: Vec<f64>,
}

impl Default for Kkt {
    fn default() -> Self {
        Self {
            lu: Vec::new(),
            swaps: Vec::new(),
            rhs: Vec::new(),
            z: DVector::zeros(0),
            r: Vec::new(),
        }
    }
}

/// The primal direction `z = H n` and the dual one `r = N* n` for the
/// active set into `kkt.z`, `kkt.r`, from the KKT system
/// `[P N; Nᵀ 0][z; r] = [n; 0]` (LU with pivoting: stable even when `P` is
/// damped and badly conditioned); `false` when the system is singular.
pub(super) fn directions(
    system: &System,
    active: &[Active],
    normal: &DVector<f64>,
    kkt: &mut Kkt,
) -> bool {
    let a = &system.data.a;
    let (n, k) = (a.ncols(), active.len());
    if kkt.z.len() != n {
        kkt.z = DVector::zeros(n);
    }
    kkt.r.clear();
    if active.is_empty() {
        kkt.z.copy_from(normal);
        cholesky_solve(system.chol, &mut kkt.z);
        return true;
    }
    let d = n + k;
    kkt_matrix(system, active, kkt);
    kkt.rhs.clear();
    kkt.rhs.extend_from_slice(normal.as_slice());
    kkt.rhs.resize(d, 0.0);
    lu_in_place(&mut kkt.lu, d, &mut kkt.swaps);
    if !lu_solve(&kkt.lu, d, &kkt.swaps, &mut kkt.rhs) {
        return false;
    }
    kkt.z.copy_from_slice(&kkt.rhs[..n]);
    kkt.r.extend_from_slice(&kkt.rhs[n..]);
    true
}

/// The KKT matrix `[P̃+δI N; Nᵀ 0]` of the active set into `kkt.lu`
/// (column-major, `(n + k)²`), the columns of `N` the signed active rows.
pub(super) fn kkt_matrix(system: &System, active: &[Active], kkt: &mut Kkt) {
    let (p, a) = (&system.data.p, &system.data.a);
    let (n, k) = (a.ncols(), active.len());
    let d = n + k;
    kkt.lu.clear();
    kkt.lu.resize(d * d, 0.0);
    for (j, column) in p.as_slice().chunks_exact(n.max(1)).enumerate() {
        kkt.lu[j * d..j * d + n].copy_from_slice(column);
        kkt.lu[j + j * d] += system.damping;
    }
    for (j, c) in active.iter().enumerate() {
        for i in 0..n {
            let v = a[(c.row, i)] * c.sign;
            kkt.lu[i + (n + j) * d] = v;
            kkt.lu[(n + j) + i * d] = v;
        }
    }
}

/// nalgebra's `LU::new` (Gaussian elimination with partial pivoting), in
/// place on the `d × d` column-major `lu`: unit-lower `L` below the
/// diagonal, `U` on and above it, and the row swaps in `swaps`.
pub(super) fn lu_in_place(lu: &mut [f64], d: usize, swaps: &mut Vec<(usize, usize)>) {
    swaps.clear();
    for i in 0..d {
        // The first entry of largest magnitude on or below the diagonal.
        let col = &lu[i * d..(i + 1) * d];
        let mut piv = i;
        let mut best = col[i].abs();
        for (r, v) in col.iter().enumerate().skip(i + 1) {
            if v.abs() > best {
                best = v.abs();
                piv = r;
            }
        }
        let diag = col[piv];
        if diag == 0.0 {
            // No nonzero entry in this column: U is singular, as lu_solve reports.
            continue;
        }
        if piv != i {
            swaps.push((i, piv));
            for c in 0..=i {
                lu.swap(i + c * d, piv + c * d);
            }
        }
        let inv_diag = 1.0 / diag;
        for v in &mut lu[i * d + i + 1..(i + 1) * d] {
            *v *= inv_diag;
        }
        for c in i + 1..d {
            let (left, right) = lu.split_at_mut(c * d);
            let col_i = &left[i * d..(i + 1) * d];
            let col_c = &mut right[..d];
            if piv != i {
                col_c.swap(i, piv);
            }
            let f = -col_c[i];
            for (y, &l) in col_c[i + 1..].iter_mut().zip(&col_i[i + 1..]) {
                *y += f * l;
            }
        }
    }
}

/// nalgebra's `LU::solve_mut`: solves in place with the factors of
/// [`lu_in_place`]; `false` when `U` has a zero on its diagonal.
pub(super) fn lu_solve(lu: &[f64], d: usize, swaps: &[(usize, usize)], b: &mut [f64]) -> bool {
    for &(i, p) in swaps {
        b.swap(i, p);
    }
    for i in 0..d.saturating_sub(1) {
        let coeff = b[i];
        let col = &lu[i * d..(i + 1) * d];
        for (y, &l) in b[i + 1..].iter_mut().zip(&col[i + 1..]) {
            *y += -coeff * l;
        }
    }
    for i in (0..d).rev() {
        let col = &lu[i * d..(i + 1) * d];
        let diag = col[i];
        if diag == 0.0 {
            return false;
        }
        let coeff = b[i] / diag;
        b[i] = coeff;
        for (y, &u) in b[..i].iter_mut().zip(&col[..i]) {
            *y += -coeff * u;
        }
    }
    true
}
