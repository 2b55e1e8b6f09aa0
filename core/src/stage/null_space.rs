//! The level QP's linear algebra: products with the null-space basis that
//! skip zeros and allocate nothing, and the basis itself, from the pivoted
//! Householder QR of the held rows.

use super::Linearised;
use nalgebra::DMatrix;

/// `out = a b` for the `n × n` Hessian or a task's gradient `a` and the
/// null-space basis `b`, allocating nothing and skipping `a`'s zeros: the
/// joint limits' gradient is an identity and a regularisation's Hessian
/// diagonal, so their products cost `O(n k)`, not `O(n² k)`. The sums run
/// in the order of nalgebra's `gemv` (`out[:, j] += a[:, l] b[l, j]`, `l`
/// rising), and a skipped term adds an exact zero, so the values are those
/// of the column-wise `gemv`s nalgebra does for small products. (nalgebra's
/// `mul_to` hands products with every dimension above 5 to matrixmultiply,
/// which allocates packing buffers at each call.)
pub(super) fn mul_into(a: &DMatrix<f64>, b: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let (rows, inner, k) = (a.nrows(), a.ncols(), b.ncols());
    let (a, b, out) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    out.fill(0.0);
    // Column-major slices: a[(i, l)] = a[l·rows + i], b[(l, j)] = b[j·inner + l].
    for l in 0..inner {
        for (i, &a_il) in a[l * rows..(l + 1) * rows].iter().enumerate() {
            if a_il == 0.0 {
                continue;
            }
            for j in 0..k {
                out[j * rows + i] += a_il * b[j * inner + l];
            }
        }
    }
}

/// `P[..k, ..k] += α GᵀG` for a task's `G` (`dim × k`), over slices,
/// skipping `G`'s zero columns and, within a pair of columns, the rows
/// where either is zero (each column's nonzero rows span a range): a
/// coordination's gradient is zero over the other arm's joints, a posture's
/// is an identity whose columns never overlap, and a skipped product is an
/// exact zero. `nonzero` is scratch (no allocation once sized): each
/// nonzero column and its rows' range.
pub(super) fn add_gram(
    p: &mut DMatrix<f64>,
    k: usize,
    alpha: f64,
    g: &DMatrix<f64>,
    nonzero: &mut Vec<(usize, usize, usize)>,
) {
    let (dim, n) = (g.nrows(), p.nrows());
    let g = g.as_slice();
    let column = |j: usize| &g[j * dim..(j + 1) * dim];
    nonzero.clear();
    nonzero.extend((0..k).filter_map(|j| {
        let c = column(j);
        let first = c.iter().position(|&v| v != 0.0)?;
        // A nonzero exists, so the last is found.
        let last = c.iter().rposition(|&v| v != 0.0).unwrap_or(first);
        Some((j, first, last + 1))
    }));
    let p = p.as_mut_slice();
    // (GᵀG)ᵢⱼ and (GᵀG)ⱼᵢ are the same products summed in the same order:
    // one dot for both.
    for (t, &(j, j_from, j_to)) in nonzero.iter().enumerate() {
        let cj = column(j);
        for &(i, i_from, i_to) in &nonzero[..t] {
            let (from, to) = (i_from.max(j_from), i_to.min(j_to));
            if from >= to {
                continue;
            }
            let v = alpha * dot(&column(i)[from..to], &cj[from..to]);
            p[j * n + i] += v;
            p[i * n + j] += v;
        }
        let own = &cj[j_from..j_to];
        p[j * n + j] += alpha * dot(own, own);
    }
}

/// `aᵀb` summed in the order of nalgebra's `dot` (eight running sums, then
/// the rest), so results equal nalgebra's products to the bit.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    if a.len() < 8 {
        // No running sum is used: 0 plus the products, in order.
        return a.iter().zip(b).fold(0.0, |sum, (x, y)| sum + x * y);
    }
    let mut acc = [0.0; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let (a_rest, b_rest) = (a8.remainder(), b8.remainder());
    for (x, y) in a8.zip(b8) {
        for t in 0..8 {
            acc[t] += x[t] * y[t];
        }
    }
    let mut sum = 0.0;
    for t in 0..4 {
        sum += acc[t] + acc[t + 4];
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        sum += x * y;
    }
    sum
}

/// The Householder QR (with column pivoting) of the held rows `Gᵀ`, for
/// [`null_space_into`].
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Span {
    /// `Gᵀ` (`n × r`), then `R` above the diagonal and the reflectors on and below it.
    gt: DMatrix<f64>,
    /// `vᵀv` of each reflector (0: the column was already reduced).
    vv: Vec<f64>,
}

impl Default for Span {
    fn default() -> Self {
        Self {
            gt: DMatrix::zeros(0, 0),
            vv: Vec::new(),
        }
    }
}

/// Writes into `basis` an orthonormal basis (columns) of the null space of
/// the stacked rows `G` of `fixed`: the last `n − rank` columns of `Q` in the
/// pivoted QR `Gᵀ Π = Q R`, the rank being the number of pivots above 1e-6
/// of the first (the singular values' 1e-6 rule of the eigendecomposition
/// `GᵀG` it replaces; a redundant row, as a closed loop beside two
/// coordinations, gives a pivot at rounding level). Any orthonormal basis
/// gives the same `x = x* + N z` at a level's optimum. No allocation while
/// `G`'s shape and the rank stay the same.
pub(super) fn null_space_into<'a>(
    fixed: impl Iterator<Item = &'a Linearised> + Clone,
    n: usize,
    span: &mut Span,
    basis: &mut DMatrix<f64>,
) {
    let r: usize = fixed.clone().map(|c| c.value.len()).sum();
    if span.gt.shape() != (n, r) {
        span.gt = DMatrix::zeros(n, r);
    }
    let gt = &mut span.gt;
    let mut col = 0;
    for c in fixed {
        for row in 0..c.gradient.nrows() {
            for j in 0..n {
                gt[(j, col)] = c.gradient[(row, j)];
            }
            col += 1;
        }
    }
    span.vv.clear();
    let mut rank = 0;
    let mut top = 0.0;
    // Column c of `Gᵀ` is `g[c n..(c + 1) n]` (column-major); rows `j..` of it
    // are a contiguous tail, so the reflections run over slices.
    let g = gt.as_mut_slice();
    for j in 0..n.min(r) {
        // The column of largest norm below row j.
        let mut best = (0.0, j);
        for c in j..r {
            let s: f64 = g[c * n + j..(c + 1) * n].iter().map(|v| v * v).sum();
            if s > best.0 {
                best = (s, c);
            }
        }
        let norm = best.0.sqrt();
        if j == 0 {
            top = norm;
        }
        if norm <= 1e-6 * top {
            break;
        }
        if best.1 != j {
            let (head, tail) = g.split_at_mut(best.1 * n);
            head[j * n..(j + 1) * n].swap_with_slice(&mut tail[..n]);
        }
        // The reflector v = x − αe₁ of column j below row j, α = −sign(x₀)‖x‖.
        let alpha = if g[j * n + j] > 0.0 { -norm } else { norm };
        g[j * n + j] -= alpha;
        let (head, tail) = g.split_at_mut((j + 1) * n);
        let v = &head[j * n + j..];
        let vv: f64 = v.iter().map(|v| v * v).sum();
        span.vv.push(vv);
        if vv > 0.0 {
            for column in tail.chunks_exact_mut(n).take(r - j - 1) {
                let y = &mut column[j..];
                let s = 2.0 * dot(v, y) / vv;
                for (y, &v) in y.iter_mut().zip(v) {
                    *y -= s * v;
                }
            }
        }
        rank = j + 1;
    }
    if basis.shape() != (n, n - rank) {
        *basis = DMatrix::zeros(n, n - rank);
    } else {
        basis.as_mut_slice().fill(0.0);
    }
    for t in 0..n - rank {
        basis[(rank + t, t)] = 1.0;
    }
    // Q e = H₀ H₁ ⋯ H_{rank−1} e.
    let b = basis.as_mut_slice();
    for (j, &vv) in span.vv.iter().enumerate().rev() {
        if vv == 0.0 {
            continue;
        }
        let v = &g[j * n + j..(j + 1) * n];
        for column in b.chunks_exact_mut(n) {
            let y = &mut column[j..];
            let s = 2.0 * dot(v, y) / vv;
            for (y, &v) in y.iter_mut().zip(v) {
                *y -= s * v;
            }
        }
    }
}
