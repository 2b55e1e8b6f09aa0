//! Priority levels (strict priorities): the QP of one level, with the
//! higher levels' soft equalities eliminated through their null space and
//! their other rows held at the slack they needed.

use super::linearise::{ensure_len, Linearised};
use crate::qp::{QpData, QpError, QpProblem};
use nalgebra::{DMatrix, DVector};

/// How far a held higher-priority equality may move while lower levels are
/// optimised (the constraint accuracy every backend must meet).
const HELD_TOLERANCE: f64 = 1e-7;

/// A stage's QP data at one instant: inspect it, or turn a level into a
/// [`QpProblem`] with [`qp`](Self::qp) (or, reusing storage, [`qp_into`](Self::qp_into)).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StageQp {
    /// The constraints, in the stage's order.
    pub constraints: Vec<Linearised>,
    /// Objectives' Hessian over the decision vector.
    pub hessian: DMatrix<f64>,
    /// Objectives' linear term over the decision vector.
    pub linear: DVector<f64>,
    /// Velocity bounds of the decision variables.
    pub bounds: Vec<(f64, f64)>,
    /// The priority levels present, highest first (`[0]` if none is soft).
    pub levels: Vec<usize>,
    /// The objectives are part of the cost from this level on.
    pub objective_level: usize,
    /// The damping `λ²` of every level ([`Stage::set_damping`](super::Stage::set_damping)).
    pub damping: f64,
}

/// The slacks `ν*` the solved levels needed, per constraint of a stage:
/// what a lower level holds them to. Kept from tick to tick (no allocation
/// once sized).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Held {
    slacks: Vec<DVector<f64>>,
    held: Vec<bool>,
}

impl Held {
    /// Nothing held yet, for `count` constraints.
    pub fn none(count: usize) -> Self {
        let mut held = Self::default();
        held.clear(count);
        held
    }

    /// The given slacks (`Some` per solved constraint).
    pub fn from_slacks(slacks: Vec<Option<DVector<f64>>>) -> Self {
        Self {
            held: slacks.iter().map(Option::is_some).collect(),
            slacks: slacks
                .into_iter()
                .map(|s| s.unwrap_or_else(|| DVector::zeros(0)))
                .collect(),
        }
    }

    /// Nothing held, for `count` constraints; the storage is kept.
    pub fn clear(&mut self, count: usize) {
        self.held.clear();
        self.held.resize(count, false);
        self.slacks.truncate(count);
        while self.slacks.len() < count {
            self.slacks.push(DVector::zeros(0));
        }
    }

    /// Holds constraint `index` at the slack it needs at `x` ([`Linearised::slack_into`]).
    pub fn hold(&mut self, index: usize, c: &Linearised, x: &DVector<f64>) {
        c.slack_into(x, &mut self.slacks[index]);
        self.held[index] = true;
    }

    /// The slack constraint `index` is held at, if its level was solved.
    pub fn get(&self, index: usize) -> Option<&DVector<f64>> {
        if *self.held.get(index)? {
            self.slacks.get(index)
        } else {
            None
        }
    }
}

impl StageQp {
    /// Number of decision variables.
    pub fn n(&self) -> usize {
        self.linear.len()
    }

    /// The QP of level `levels[index]`, as [`qp_into`](Self::qp_into) writes
    /// it, in fresh storage.
    pub fn qp(
        &self,
        index: usize,
        held: &Held,
        previous: &DVector<f64>,
    ) -> Result<LevelQp, QpError> {
        let mut level = LevelQp::default();
        self.qp_into(index, held, previous, &mut level)?;
        Ok(level)
    }

    /// Writes the QP of level `levels[index]` into `out`, given the slacks
    /// `held` of the constraints already solved and the previous level's
    /// decision `previous`; `out`'s storage is reused while the level's shape
    /// stays the same (every steady-state tick), and only finiteness and
    /// order of the numbers are checked ([`QpProblem::refresh`]: `P` is PSD
    /// by construction). Its own soft constraints are costs or slack rows,
    /// hard rows and bounds are always there, the objectives from the
    /// objective level on.
    ///
    /// Held soft equalities are eliminated rather than added as rows (a
    /// closed loop and two coordinations are redundant, and an interior
    /// point stalls on such thin sets): `x = x* + N z` with `N` a basis of
    /// their null space, and the QP is over `z` (then the level's slacks).
    /// Every other row of a lower level is widened by the accuracy rule
    /// (1e-7), so `x*` stays feasible despite the backend's tolerance.
    ///
    /// Every level is damped: its cost gains `w_min λ² ‖z‖² = w_min λ² ‖x − x*‖²`,
    /// `w_min` the lightest weight of the level's own soft tasks (1 when it
    /// has none), `λ² =` [`damping`](Self::damping). For a task of weight
    /// `w_min` this is damped least squares with damping `λ` (a heavier task
    /// sees less): a direction of singular value `σ` of its gradient is
    /// followed at `σ²/(σ² + λ²)` and never faster than `1/(2λ)` times the
    /// task's rate, and the level has one answer, which moves continuously
    /// with the state.
    pub fn qp_into(
        &self,
        index: usize,
        held: &Held,
        previous: &DVector<f64>,
        out: &mut LevelQp,
    ) -> Result<(), QpError> {
        let level = self.levels[index];
        let with_objectives = level >= self.objective_level;
        let n = self.n();
        let is_fixed = |i: usize, c: &Linearised| {
            c.is_equality() && c.weight.is_some() && c.activation >= 1.0 && held.get(i).is_some()
        };
        // Without held equalities x = z: the products with N = I are skipped.
        let reduced = self
            .constraints
            .iter()
            .enumerate()
            .any(|(i, c)| is_fixed(i, c));
        let LevelQp {
            problem,
            offset,
            basis,
            scratch,
        } = out;
        ensure_len(offset, n);
        if reduced {
            offset.copy_from(previous);
            let fixed = self
                .constraints
                .iter()
                .enumerate()
                .filter(|&(i, c)| is_fixed(i, c))
                .map(|(_, c)| c);
            null_space_into(fixed, n, &mut scratch.span, basis);
        } else {
            offset.as_mut_slice().fill(0.0);
            if basis.shape() != (n, n) {
                *basis = DMatrix::identity(n, n);
            } else {
                basis.as_mut_slice().fill(0.0);
                basis.fill_diagonal(1.0);
            }
        }
        // Each level may use up the tolerance the one before was given: the
        // band grows with the depth, so x* stays feasible however many levels.
        let widen = HELD_TOLERANCE * index as f64;
        let band = |b: f64| {
            if b.is_finite() {
                widen * (1.0 + b.abs())
            } else {
                0.0
            }
        };
        let k = basis.ncols();
        // What each constraint contributes at this level.
        let role = |c: &Linearised, held: Option<&DVector<f64>>| match (c.weight, held) {
            (None, _) => Role::Rows,
            (Some(_), _) if c.activation == 0.0 => Role::Later,
            // Being switched: held softly, at its weight, so a lower level
            // moves continuously as it comes and goes.
            (Some(w), Some(_)) if c.activation < 1.0 && c.is_equality() => {
                Role::Cost(w * c.activation)
            }
            (Some(w), Some(_)) if c.activation < 1.0 => Role::SlackRows(w * c.activation),
            (Some(_), Some(_)) if c.is_equality() => Role::Eliminated,
            (Some(_), Some(_)) => Role::HeldRows,
            (Some(w), None) if c.level == level && c.is_equality() => Role::Cost(w * c.activation),
            (Some(w), None) if c.level == level => Role::SlackRows(w * c.activation),
            _ => Role::Later,
        };
        let (mut rows, mut slacks) = (n, 0);
        for (i, c) in self.constraints.iter().enumerate() {
            match role(c, held.get(i)) {
                Role::Rows | Role::HeldRows => rows += c.value.len(),
                Role::SlackRows(_) => {
                    rows += c.value.len();
                    slacks += c.value.len();
                }
                _ => {}
            }
        }
        let width = k + slacks;
        // Over the level's soft tasks as given, switched off or not, so a
        // switch changes no other task's damping.
        let lightest = self
            .constraints
            .iter()
            .enumerate()
            .filter(|&(i, c)| c.level == level && held.get(i).is_none())
            .filter_map(|(_, c)| c.weight)
            .fold(None, |m: Option<f64>, w| Some(m.map_or(w, |m| m.min(w))));
        // ½zᵀ(2μI)z = μ‖z‖² with μ = w_min λ².
        let damping = 2.0 * self.damping * lightest.unwrap_or(1.0);
        problem.reshape(width, rows);
        if scratch.rows.len() < self.constraints.len() {
            scratch
                .rows
                .resize_with(self.constraints.len(), RowScratch::default);
        }
        let (hb, grad, row_scratch) = (&mut scratch.hb, &mut scratch.grad, &mut scratch.rows);
        let (offset, basis) = (&*offset, &*basis);
        problem.refresh(|qp| {
            let QpData { p, q, a, l, u } = qp;
            if with_objectives {
                if reduced {
                    if hb.shape() != (n, k) {
                        *hb = DMatrix::zeros(n, k);
                    }
                    mul_into(&self.hessian, basis, hb);
                    p.view_mut((0, 0), (k, k)).gemm_tr(1.0, basis, &*hb, 0.0);
                    ensure_len(grad, n);
                    self.hessian.mul_to(offset, grad);
                    *grad += &self.linear;
                    q.rows_mut(0, k).gemv_tr(1.0, basis, &*grad, 0.0);
                } else {
                    p.view_mut((0, 0), (k, k)).copy_from(&self.hessian);
                    q.rows_mut(0, k).copy_from(&self.linear);
                }
            }
            for j in 0..k {
                p[(j, j)] += damping;
            }
            let m = a.nrows();
            // Rows of A written through its column-major slice.
            let copy_row = |a: &mut DMatrix<f64>, to: usize, from: &DMatrix<f64>, r: usize| {
                let (a, from_rows) = (a.as_mut_slice(), from.nrows());
                for (j, v) in from
                    .as_slice()
                    .iter()
                    .skip(r)
                    .step_by(from_rows)
                    .enumerate()
                {
                    a[j * m + to] = *v;
                }
            };
            for (i, &(lo, hi)) in self.bounds.iter().enumerate() {
                copy_row(a, i, basis, i);
                let (lo, hi) = (lo - offset[i], hi - offset[i]);
                l[i] = lo - band(lo);
                u[i] = hi + band(hi);
            }
            let (mut row, mut slack_at) = (n, k);
            for (i, (c, rs)) in self
                .constraints
                .iter()
                .zip(row_scratch.iter_mut())
                .enumerate()
            {
                let held = held.get(i);
                let role = role(c, held);
                if matches!(role, Role::Eliminated | Role::Later) {
                    continue;
                }
                let dim = c.value.len();
                // G N and G x* (G and 0 at the first level).
                let (gn, gx) = if reduced {
                    if rs.gn.shape() != (dim, k) {
                        rs.gn = DMatrix::zeros(dim, k);
                    }
                    ensure_len(&mut rs.gx, dim);
                    mul_into(&c.gradient, basis, &mut rs.gn);
                    c.gradient.mul_to(offset, &mut rs.gx);
                    (&rs.gn, Some(&rs.gx))
                } else {
                    (&c.gradient, None)
                };
                let gx_at = |r: usize| gx.map_or(0.0, |g| g[r]);
                if let Role::Cost(w) = role {
                    // w‖G(x* + Nz) − b‖² = ½zᵀ(2w(GN)ᵀGN)z − 2w(b − Gx*)ᵀGN z + const.
                    add_gram(p, k, 2.0 * w, gn, &mut rs.nonzero);
                    ensure_len(&mut rs.b, dim);
                    rs.b.copy_from(&c.lower);
                    if let Some(gx) = gx {
                        rs.b -= gx;
                    }
                    if let Some(nu) = held {
                        rs.b -= nu;
                    }
                    q.rows_mut(0, k).gemv_tr(-2.0 * w, gn, &rs.b, 1.0);
                    continue;
                }
                for r in 0..dim {
                    copy_row(a, row, gn, r);
                    if let Role::SlackRows(w) = role {
                        a[(row, slack_at)] = 1.0;
                        p[(slack_at, slack_at)] = 2.0 * w;
                        slack_at += 1;
                    }
                    let s = held.map_or(0.0, |nu| nu[r]);
                    let (lo, hi) = (c.lower[r] - s - gx_at(r), c.upper[r] - s - gx_at(r));
                    l[row] = lo - band(lo);
                    u[row] = hi + band(hi);
                    row += 1;
                }
            }
        })
    }
}

/// `out = a b` for the `n × n` Hessian or a task's gradient `a` and the
/// null-space basis `b`, allocating nothing and skipping `a`'s zeros: the
/// joint limits' gradient is an identity and a regularisation's Hessian
/// diagonal, so their products cost `O(n k)`, not `O(n² k)`. The sums run
/// in the order of nalgebra's `gemv` (`out[:, j] += a[:, l] b[l, j]`, `l`
/// rising), and a skipped term adds an exact zero, so the values are those
/// of the column-wise `gemv`s nalgebra does for small products. (nalgebra's
/// `mul_to` hands products with every dimension above 5 to matrixmultiply,
/// which allocates packing buffers at each call.)
fn mul_into(a: &DMatrix<f64>, b: &DMatrix<f64>, out: &mut DMatrix<f64>) {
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
fn add_gram(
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
fn dot(a: &[f64], b: &[f64]) -> f64 {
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

/// What a constraint is at the priority level being solved.
#[derive(Clone, Copy)]
enum Role {
    /// Hard: rows of `A`.
    Rows,
    /// A soft equality of a higher level: eliminated through the null space.
    Eliminated,
    /// A soft inequality of a higher level: rows shifted by its slack.
    HeldRows,
    /// A soft equality of this level: a least-squares cost of this weight.
    Cost(f64),
    /// A soft inequality of this level: rows with a slack of this weight.
    SlackRows(f64),
    /// A lower level's (not yet present), or switched off.
    Later,
}

/// The Householder QR (with column pivoting) of the held rows `Gᵀ`, for
/// [`null_space_into`].
#[derive(Debug, Clone, PartialEq)]
struct Span {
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
fn null_space_into<'a>(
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

/// One constraint's products with the level's `N` and `x*`.
#[derive(Debug, Clone, PartialEq)]
struct RowScratch {
    /// `G N`.
    gn: DMatrix<f64>,
    /// `G x*`.
    gx: DVector<f64>,
    /// `b − G x*` of a least-squares cost.
    b: DVector<f64>,
    /// The nonzero columns of `G N` and their rows' ranges, for [`add_gram`].
    nonzero: Vec<(usize, usize, usize)>,
}

impl Default for RowScratch {
    fn default() -> Self {
        Self {
            gn: DMatrix::zeros(0, 0),
            gx: DVector::zeros(0),
            b: DVector::zeros(0),
            nonzero: Vec::new(),
        }
    }
}

/// What building a level's QP reuses from tick to tick.
#[derive(Debug, Clone, PartialEq)]
struct LevelScratch {
    /// `H N`.
    hb: DMatrix<f64>,
    /// `H x* + g`.
    grad: DVector<f64>,
    /// `N z`.
    nz: DVector<f64>,
    /// Per constraint.
    rows: Vec<RowScratch>,
    /// The null space's factorisation.
    span: Span,
}

impl Default for LevelScratch {
    fn default() -> Self {
        Self {
            hb: DMatrix::zeros(0, 0),
            grad: DVector::zeros(0),
            nz: DVector::zeros(0),
            rows: Vec::new(),
            span: Span::default(),
        }
    }
}

/// One priority level's QP in reduced coordinates: the decision is
/// `x = offset + basis · z`, with `z` the first `basis.ncols()` variables of
/// `problem` (the level's slacks follow). A stage keeps one per level and
/// rewrites it every tick ([`StageQp::qp_into`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LevelQp {
    /// The QP over `[z; ν]`.
    pub problem: QpProblem,
    /// `x*` of the level before (zero at the first level).
    pub offset: DVector<f64>,
    /// `N` (the identity at the first level).
    pub basis: DMatrix<f64>,
    scratch: LevelScratch,
}

impl Default for LevelQp {
    /// An empty level (no variables), to be written by [`StageQp::qp_into`].
    fn default() -> Self {
        Self {
            problem: QpProblem::zeros(0, 0),
            offset: DVector::zeros(0),
            basis: DMatrix::zeros(0, 0),
            scratch: LevelScratch::default(),
        }
    }
}

impl LevelQp {
    /// The decision `x` for a solution `[z; ν]` of the problem.
    pub fn decision(&self, solution: &DVector<f64>) -> DVector<f64> {
        &self.offset + &self.basis * solution.rows(0, self.basis.ncols())
    }

    /// [`decision`](Self::decision) into `out` (length `offset.len()`), without allocating.
    pub fn decision_into(&mut self, solution: &DVector<f64>, out: &mut DVector<f64>) {
        let nz = &mut self.scratch.nz;
        ensure_len(nz, self.basis.nrows());
        self.basis.mul_to(&solution.rows(0, self.basis.ncols()), nz);
        ensure_len(out, self.offset.len());
        out.copy_from(&self.offset);
        *out += &*nz;
    }
}

#[cfg(test)]
mod tests {
    //! The level logic on hand-built linearised tasks: no robot, no solver.
    #![allow(clippy::unwrap_used)] // tests fail by panicking

    use super::*;
    use crate::constraint::Relation;
    use crate::numeric::NanAmax;

    /// A linearised constraint `lower ≤ G x ≤ upper` at `level`.
    fn row(
        g: &[f64],
        (lower, upper): (f64, f64),
        relation: Relation,
        weight: Option<f64>,
        level: usize,
    ) -> Linearised {
        let n = g.len();
        let mut c = Linearised::sized(1, n);
        c.gradient = DMatrix::from_row_slice(1, n, g);
        c.lower[0] = lower;
        c.upper[0] = upper;
        c.relation = relation;
        c.weight = weight;
        c.level = level;
        c
    }

    /// Three variables: a soft equality `x₀ + x₁ = 1` (w = 2) at level 0, a
    /// soft inequality `x₂ ≤ −0.5` (w = 3) at level 1, a hard `x₀ − x₂ ≥ 0`,
    /// bounds ±1, objectives `½ xᵀ diag(1, 2, 3) x + [0.1, 0, 0] x` at the last level.
    fn stage_qp() -> StageQp {
        StageQp {
            constraints: vec![
                row(&[1.0, 1.0, 0.0], (1.0, 1.0), Relation::Equal, Some(2.0), 0),
                row(
                    &[0.0, 0.0, 1.0],
                    (f64::NEG_INFINITY, -0.5),
                    Relation::AtMost,
                    Some(3.0),
                    1,
                ),
                row(
                    &[1.0, 0.0, -1.0],
                    (0.0, f64::INFINITY),
                    Relation::AtLeast,
                    None,
                    0,
                ),
            ],
            hessian: DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 2.0, 3.0])),
            linear: DVector::from_row_slice(&[0.1, 0.0, 0.0]),
            bounds: vec![(-1.0, 1.0); 3],
            levels: vec![0, 1],
            objective_level: 1,
            damping: 0.0,
        }
    }

    #[test]
    fn the_first_level_is_its_soft_equality_as_least_squares_with_hard_rows_and_bounds() {
        let s = stage_qp();
        let level = s.qp(0, &Held::none(3), &DVector::zeros(3)).unwrap();
        let qp = &level.problem;
        // No held equality yet: x = z, N = I, no objectives (they join at level 1).
        assert_eq!(level.basis, DMatrix::identity(3, 3));
        assert_eq!(level.offset, DVector::zeros(3));
        // w‖Gx − b‖² = ½xᵀ(2w GᵀG)x − 2w bGx + const, w = 2, b = 1.
        let g = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 0.0]);
        assert_eq!(*qp.p(), g.transpose() * &g * 4.0);
        assert_eq!(*qp.q(), DVector::from_row_slice(&[-4.0, -4.0, 0.0]));
        // Rows: the three bounds, then the hard row; level 1's inequality is absent.
        assert_eq!(qp.m(), 4);
        assert_eq!(
            qp.a().row(3),
            DMatrix::from_row_slice(1, 3, &[1.0, 0.0, -1.0]).row(0)
        );
        assert_eq!(
            (qp.l()[0], qp.u()[0]),
            (-1.0, 1.0),
            "not widened at level 0"
        );
        assert_eq!((qp.l()[3], qp.u()[3]), (0.0, f64::INFINITY));
    }

    #[test]
    fn a_lower_level_works_in_the_null_space_of_the_held_equality() {
        let s = stage_qp();
        let x_star = DVector::from_row_slice(&[0.6, 0.4, 0.1]);
        let held = Held::from_slacks(vec![Some(DVector::zeros(1)), None, None]);
        let level = s.qp(1, &held, &x_star).unwrap();
        let (n, qp) = (&level.basis, &level.problem);
        // N spans {x : x₀ + x₁ = 0}: two orthonormal columns with G N = 0.
        assert_eq!(n.shape(), (3, 2));
        let g = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 0.0]);
        assert!((&g * n).nan_amax() < 1e-12);
        assert!((n.transpose() * n - DMatrix::identity(2, 2)).nan_amax() < 1e-12);
        assert_eq!(level.offset, x_star);
        // Variables [z; ν]: two of z, one slack for the soft inequality.
        assert_eq!(qp.n(), 3);
        assert_eq!(qp.p()[(2, 2)], 6.0, "the slack's cost 2w, w = 3");
        // Objectives in reduced form: Nᵀ H N and Nᵀ (H x* + g).
        let h = &s.hessian;
        let expected_p = n.transpose() * h * n;
        assert!((qp.p().view((0, 0), (2, 2)) - &expected_p).nan_amax() < 1e-12);
        let expected_q = n.transpose() * (h * &x_star + &s.linear);
        assert!((qp.q().rows(0, 2) - &expected_q).nan_amax() < 1e-12);
        // Rows: bounds shifted by x* and widened by the accuracy rule 1e-7 (1 + |b|).
        let band = |b: f64| 1e-7 * (1.0 + b.abs());
        assert!((qp.u()[0] - (1.0 - 0.6 + band(0.4))).abs() < 1e-15);
        assert!((qp.l()[0] - (-1.0 - 0.6 - band(1.6))).abs() < 1e-15);
        // Rows in the stage's order after the bounds: the soft inequality
        // G N z + ν ≤ −0.5 − G x* with its slack in the last column, then the hard row.
        assert_eq!(qp.m(), 5);
        assert_eq!(qp.a()[(3, 2)], 1.0);
        assert_eq!(qp.a()[(4, 2)], 0.0);
        let upper = -0.5 - 0.1;
        assert!((qp.u()[3] - (upper + band(upper))).abs() < 1e-15);
        // A decision maps back: x = x* + N z keeps the held equality.
        let x = level.decision(&DVector::from_row_slice(&[0.3, -0.2, 0.0]));
        assert!(((&g * &x)[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn every_level_is_damped_by_its_lightest_weight_times_lambda_squared() {
        let mut s = stage_qp();
        s.damping = 0.01;
        let exact = stage_qp();
        // Level 0: the soft equality of weight 2 is its only soft task, μ = 2·2·0.01.
        let (damped, plain) = (
            s.qp(0, &Held::none(3), &DVector::zeros(3)).unwrap(),
            exact.qp(0, &Held::none(3), &DVector::zeros(3)).unwrap(),
        );
        let added = damped.problem.p() - plain.problem.p();
        assert!((added - DMatrix::identity(3, 3) * 0.04).nan_amax() < 1e-15);
        assert_eq!(
            damped.problem.q(),
            plain.problem.q(),
            "‖z‖² adds no linear term"
        );
        // Level 1, in the null space of the held equality: the soft
        // inequality's weight 3 sets μ = 2·3·0.01 on z, and its slack keeps 2w.
        let held = Held::from_slacks(vec![Some(DVector::zeros(1)), None, None]);
        let x_star = DVector::from_row_slice(&[0.6, 0.4, 0.1]);
        let (damped, plain) = (
            s.qp(1, &held, &x_star).unwrap(),
            exact.qp(1, &held, &x_star).unwrap(),
        );
        let added = damped.problem.p() - plain.problem.p();
        let mut expected = DMatrix::zeros(3, 3);
        expected[(0, 0)] = 0.06;
        expected[(1, 1)] = 0.06;
        assert!((added - expected).nan_amax() < 1e-15);
        // A level without soft tasks of its own is damped with weight 1.
        let mut only_objectives = s.clone();
        only_objectives.constraints[1].level = 0;
        let held = Held::from_slacks(vec![Some(DVector::zeros(1)), Some(DVector::zeros(1)), None]);
        let mut plain = only_objectives.clone();
        plain.damping = 0.0;
        let added = only_objectives
            .qp(1, &held, &x_star)
            .unwrap()
            .problem
            .p()
            .clone()
            - plain.qp(1, &held, &x_star).unwrap().problem.p();
        assert!((added - DMatrix::identity(2, 2) * 0.02).nan_amax() < 1e-15);
    }

    #[test]
    fn an_activation_scales_the_weight_and_zero_removes_the_task_but_not_its_damping() {
        let mut s = stage_qp();
        s.damping = 0.01;
        // Both soft tasks at level 0, the inequality of weight 3 the heavier.
        s.constraints[1].level = 0;
        let at = |s: &StageQp| s.qp(0, &Held::none(3), &DVector::zeros(3)).unwrap();
        let mut half = s.clone();
        half.constraints[1].activation = 0.5;
        let mut weighed = s.clone();
        weighed.constraints[1].weight = Some(1.5);
        // 0.5 · 3 = 1.5 < 2: the lightest as given stays 2, the slack costs 2 · 1.5.
        let (h, w) = (at(&half), at(&weighed));
        assert_eq!(h.problem.p()[(3, 3)], 3.0);
        let damping = h.problem.p() - w.problem.p();
        let mut expected = DMatrix::zeros(4, 4);
        for j in 0..3 {
            expected[(j, j)] = 2.0 * 0.01 * (2.0 - 1.5);
        }
        assert!(
            (damping - expected).nan_amax() < 1e-15,
            "damped with w_min = 2"
        );
        // Off: no slack and no row, the damping that of the task on.
        let mut off = s.clone();
        off.constraints[1].activation = 0.0;
        let mut removed = s.clone();
        removed.constraints.remove(1);
        let removed_qp = removed.qp(0, &Held::none(2), &DVector::zeros(3)).unwrap();
        let off_qp = at(&off);
        assert_eq!(off_qp.problem.n(), 3);
        assert_eq!(off_qp.problem.m(), removed_qp.problem.m());
        assert_eq!(off_qp.problem.p(), removed_qp.problem.p());
        assert_eq!(off_qp.problem.a(), removed_qp.problem.a());
        assert_eq!(off_qp.problem.q(), removed_qp.problem.q());
    }

    #[test]
    fn a_held_inequality_stays_as_rows_shifted_by_its_slack() {
        let mut s = stage_qp();
        s.constraints[1].level = 0;
        s.levels = vec![0, 1];
        s.objective_level = 1;
        // Level 0 solved with the inequality needing slack ν = −0.2 (x₂ = −0.3 > −0.5).
        let held = Held::from_slacks(vec![
            Some(DVector::zeros(1)),
            Some(DVector::from_element(1, -0.2)),
            None,
        ]);
        let x_star = DVector::from_row_slice(&[0.5, 0.5, -0.3]);
        let level = s.qp(1, &held, &x_star).unwrap();
        let qp = &level.problem;
        // No slack variable left: the held inequality is a row, −0.5 − ν − G x* = 0.
        assert_eq!(qp.n(), 2);
        let rows: Vec<f64> = (0..qp.m()).map(|r| qp.u()[r]).collect();
        let shifted: f64 = -0.5 + 0.2 + 0.3;
        assert!(
            rows.iter()
                .any(|u| (u - (shifted + 1e-7 * (1.0 + shifted.abs()))).abs() < 1e-15),
            "{rows:?}"
        );
    }
}
