//! The project's one dense Cholesky factorisation, in place and without
//! allocation: the manipulability measure factors `JJᵀ` with it and the
//! dense QP backend `P`.

use nalgebra::{DMatrix, DVector};

/// The Cholesky factor `L` of the symmetric `matrix` in its lower triangle
/// (the upper one is left as garbage), in the operations and order of
/// nalgebra's `Cholesky::new`: column `j` reduced by each earlier column,
/// then divided by its pivot's root. `false` when a pivot is zero, negative
/// or NaN (the matrix is not positive definite).
#[inline]
pub fn cholesky_in_place(matrix: &mut DMatrix<f64>) -> bool {
    let n = matrix.nrows();
    for j in 0..n {
        for k in 0..j {
            let factor = -matrix[(j, k)];
            let (mut col_j, col_k) = matrix.columns_range_pair_mut(j, k);
            let mut col_j = col_j.rows_range_mut(j..);
            let col_k = col_k.rows_range(j..);
            col_j.axpy(factor, &col_k, 1.0);
        }
        let diag = matrix[(j, j)];
        if diag.is_nan() || diag <= 0.0 {
            return false;
        }
        let denom = diag.sqrt();
        matrix[(j, j)] = denom;
        let mut col = matrix.view_range_mut(j + 1.., j);
        col /= denom;
    }
    true
}

/// Solves `L Lᵀ y = b` in place for the factor `L` of [`cholesky_in_place`]
/// (nalgebra's `Cholesky::solve_mut`).
#[inline]
pub fn cholesky_solve(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    l.solve_lower_triangular_unchecked_mut(b);
    l.ad_solve_lower_triangular_unchecked_mut(b);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_is_nalgebra_s_to_the_bit_and_solves_the_system() {
        let a = DMatrix::from_fn(7, 7, |i, j| ((i * 7 + j) as f64 * 0.37).sin());
        let p = &a * a.transpose() + DMatrix::identity(7, 7) * 0.1;
        let mut l = p.clone();
        assert!(cholesky_in_place(&mut l));
        let reference = p.clone().cholesky().unwrap();
        assert_eq!(l.lower_triangle(), reference.l());
        let b = DVector::from_fn(7, |i, _| i as f64 - 3.0);
        let mut y = b.clone();
        cholesky_solve(&l, &mut y);
        assert_eq!(y, reference.solve(&b));
        assert!((&p * &y - &b).amax() < 1e-12);
        // Not positive definite: refused.
        let mut bad = -p;
        assert!(!cholesky_in_place(&mut bad));
    }
}
