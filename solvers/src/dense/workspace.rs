//! The buffers a solve reuses: the active set, the warm start, the
//! workspace of one problem size and the proximal iterations' state.

use super::*;

/// One active constraint `nᵀx = b`: its row, sign (+1 for a lower bound,
/// −1 for an upper one, so it reads `s·aᵀx ≥ s·bound`) and whether it is an equality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Active {
    pub(super) row: usize,
    pub(super) sign: f64,
    pub(super) equality: bool,
}

/// The active inequalities a solve ended with, for the next solve of the
/// same size `(n, m)`.
#[derive(Debug, Clone, Default)]
pub(super) struct WarmStart {
    pub(super) size: Option<(usize, usize)>,
    pub(super) set: Vec<Active>,
}

/// Buffers of the active-set iterations, reused from solve to solve.
#[derive(Debug, Clone)]
pub(super) struct Workspace {
    /// Cholesky factor of `P + δI` (lower triangle; the upper one is garbage).
    pub(super) chol: DMatrix<f64>,
    /// Norms of `A`'s rows.
    pub(super) row_norms: Vec<f64>,
    /// The iterate (`n`).
    pub(super) x: DVector<f64>,
    /// `Ax` (`m`).
    pub(super) ax: DVector<f64>,
    /// `Px` (`n`), for the objective.
    pub(super) px: DVector<f64>,
    /// The signed normal of the constraint being added (`n`).
    pub(super) normal: DVector<f64>,
    /// A row of `A` as a column (`n`), for [`row_dot`].
    pub(super) row: DVector<f64>,
    /// `Ãᵀỹ` and the stationarity residual of the answer (`n` each), for [`kkt_error`].
    pub(super) aty: DVector<f64>,
    pub(super) residual: DVector<f64>,
    /// The KKT system of [`directions`] and its factors.
    pub(super) kkt: Kkt,
    /// The QR factorisation of [`dependent`].
    pub(super) span: Span,
    /// Active constraints and their multipliers.
    pub(super) active: Vec<Active>,
    pub(super) multipliers: Vec<f64>,
    /// Violated sides met to rounding by a combination of the active ones.
    pub(super) met: Vec<(usize, f64)>,
    /// Equalities still to add.
    pub(super) pending: Vec<usize>,
    /// The warm start's constraints not yet tried in this run.
    pub(super) warm_left: Vec<Active>,
}

impl Default for Workspace {
    fn default() -> Self {
        Self {
            chol: DMatrix::zeros(0, 0),
            row_norms: Vec::new(),
            x: DVector::zeros(0),
            ax: DVector::zeros(0),
            px: DVector::zeros(0),
            normal: DVector::zeros(0),
            row: DVector::zeros(0),
            aty: DVector::zeros(0),
            residual: DVector::zeros(0),
            kkt: Kkt::default(),
            span: Span::default(),
            active: Vec::new(),
            multipliers: Vec::new(),
            met: Vec::new(),
            pending: Vec::new(),
            warm_left: Vec::new(),
        }
    }
}

impl Workspace {
    /// Sizes the `n`- and `m`-long buffers (allocating only when the size changes).
    pub(super) fn resize(&mut self, n: usize, m: usize) {
        if self.chol.shape() != (n, n) {
            self.chol = DMatrix::zeros(n, n);
        }
        // At most min(n, m) constraints are active (a normal in the span of
        // the active ones is never added), and each side of a row is met at most once.
        let k = n.min(m);
        reserve(&mut self.row_norms, m);
        reserve(&mut self.active, k);
        reserve(&mut self.multipliers, k);
        reserve(&mut self.met, 2 * m);
        reserve(&mut self.pending, m);
        reserve(&mut self.warm_left, k);
        reserve(&mut self.kkt.lu, (n + k) * (n + k));
        reserve(&mut self.kkt.swaps, n + k);
        reserve(&mut self.kkt.rhs, n + k);
        reserve(&mut self.kkt.r, k);
        reserve(&mut self.span.qr, n * k);
        reserve(&mut self.span.w, n);
        for (v, len) in [
            (&mut self.x, n),
            (&mut self.px, n),
            (&mut self.normal, n),
            (&mut self.row, n),
            (&mut self.aty, n),
            (&mut self.residual, n),
            (&mut self.ax, m),
        ] {
            if v.len() != len {
                *v = DVector::zeros(len);
            }
        }
    }
}

/// Grows `v`'s capacity to at least `capacity` (no allocation when it has it).
pub(super) fn reserve<T>(v: &mut Vec<T>, capacity: usize) {
    v.reserve(capacity.saturating_sub(v.len()));
}

/// The proximal iterations' previous iterate, linear cost, last two steps
/// (`n` each) and `Ã·step` (`m`).
#[derive(Debug, Clone)]
pub(super) struct Proximal {
    pub(super) x: DVector<f64>,
    pub(super) linear: DVector<f64>,
    pub(super) step: DVector<f64>,
    pub(super) last_step: DVector<f64>,
    pub(super) a_step: DVector<f64>,
}

impl Default for Proximal {
    fn default() -> Self {
        Self {
            x: DVector::zeros(0),
            linear: DVector::zeros(0),
            step: DVector::zeros(0),
            last_step: DVector::zeros(0),
            a_step: DVector::zeros(0),
        }
    }
}
