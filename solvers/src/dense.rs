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

/// One active constraint `nᵀx = b`: its row, sign (+1 for a lower bound,
/// −1 for an upper one, so it reads `s·aᵀx ≥ s·bound`) and whether it is an equality.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    row: usize,
    sign: f64,
    equality: bool,
}

/// The active inequalities a solve ended with, for the next solve of the
/// same size `(n, m)`.
#[derive(Debug, Clone, Default)]
struct WarmStart {
    size: Option<(usize, usize)>,
    set: Vec<Active>,
}

/// Buffers of the active-set iterations, reused from solve to solve.
#[derive(Debug, Clone)]
struct Workspace {
    /// Cholesky factor of `P + δI` (lower triangle; the upper one is garbage).
    chol: DMatrix<f64>,
    /// Norms of `A`'s rows.
    row_norms: Vec<f64>,
    /// The iterate (`n`).
    x: DVector<f64>,
    /// `Ax` (`m`).
    ax: DVector<f64>,
    /// `Px` (`n`), for the objective.
    px: DVector<f64>,
    /// The signed normal of the constraint being added (`n`).
    normal: DVector<f64>,
    /// A row of `A` as a column (`n`), for [`row_dot`].
    row: DVector<f64>,
    /// `Ãᵀỹ` and the stationarity residual of the answer (`n` each), for [`kkt_error`].
    aty: DVector<f64>,
    residual: DVector<f64>,
    /// The KKT system of [`directions`] and its factors.
    kkt: Kkt,
    /// The QR factorisation of [`dependent`].
    span: Span,
    /// Active constraints and their multipliers.
    active: Vec<Active>,
    multipliers: Vec<f64>,
    /// Violated sides met to rounding by a combination of the active ones.
    met: Vec<(usize, f64)>,
    /// Equalities still to add.
    pending: Vec<usize>,
    /// The warm start's constraints not yet tried in this run.
    warm_left: Vec<Active>,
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
    fn resize(&mut self, n: usize, m: usize) {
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
fn reserve<T>(v: &mut Vec<T>, capacity: usize) {
    v.reserve(capacity.saturating_sub(v.len()));
}

/// The proximal iterations' previous iterate, linear cost, last two steps
/// (`n` each) and `Ã·step` (`m`).
#[derive(Debug, Clone)]
struct Proximal {
    x: DVector<f64>,
    linear: DVector<f64>,
    step: DVector<f64>,
    last_step: DVector<f64>,
    a_step: DVector<f64>,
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

/// The problem as the iterations see it: `P̃ = DPD`, `q̃ = Dq`, `Ã = EAD`,
/// `l̃ = El`, `ũ = Eu` for the diagonal powers of two `D` (`d`) and `E` (`e`)
/// of Ruiz equilibration, so that `x = Dx̃` and the multipliers `y = Eỹ`.
#[derive(Debug, Clone)]
struct Scaled {
    p: DMatrix<f64>,
    q: DVector<f64>,
    a: DMatrix<f64>,
    l: DVector<f64>,
    u: DVector<f64>,
    d: DVector<f64>,
    e: DVector<f64>,
    /// One pass's factors (`n`, `m`).
    step_d: Vec<f64>,
    step_e: Vec<f64>,
    /// The previous pass's factors (`n`, `m`), to see a pass undo it.
    last_d: Vec<f64>,
    last_e: Vec<f64>,
    /// One pass's column and row ∞-norms (`n`, `m`); once equilibrated,
    /// those of `[P̃; Ã]`'s columns and `Ã`'s rows (the last pass measures
    /// the data as left).
    norm_d: Vec<f64>,
    norm_e: Vec<f64>,
    /// The part of `P̃`'s columns in `norm_d`: a pass whose column factors
    /// are all 1 leaves `P̃` as it was, and its sweep skips `P̃`.
    norm_p: Vec<f64>,
    /// The rows of `P`'s and `A`'s nonzero entries, column after column,
    /// and each column's range in them (`None` for a column of `P` without
    /// zeros): found by the copy, swept by the passes after it (a zero stays
    /// zero and never sets a norm; a bounds row of `A` has one entry in `n`).
    nonzero_p: Vec<usize>,
    nonzero_a: Vec<usize>,
    columns: Vec<Listed>,
}

/// Where one column's nonzero rows are in [`Scaled`]'s lists: `p` in
/// `nonzero_p` (`None`: the column of `P` has no zero), `a` in `nonzero_a`.
#[derive(Debug, Clone, Copy)]
struct Listed {
    p: Option<(usize, usize)>,
    a: (usize, usize),
}

impl Default for Scaled {
    fn default() -> Self {
        Self {
            p: DMatrix::zeros(0, 0),
            q: DVector::zeros(0),
            a: DMatrix::zeros(0, 0),
            l: DVector::zeros(0),
            u: DVector::zeros(0),
            d: DVector::zeros(0),
            e: DVector::zeros(0),
            step_d: Vec::new(),
            step_e: Vec::new(),
            last_d: Vec::new(),
            last_e: Vec::new(),
            norm_d: Vec::new(),
            norm_e: Vec::new(),
            norm_p: Vec::new(),
            nonzero_p: Vec::new(),
            nonzero_a: Vec::new(),
            columns: Vec::new(),
        }
    }
}

/// The power of two nearest `1/√norm` (1 for a zero or non-finite norm),
/// within `2^±RUIZ_STEP`: `2^k`, `k = round(−½·log2 norm)`.
fn ruiz_factor(norm: f64) -> f64 {
    // round(−½·log2 norm) is 0 exactly on (½, 2): the common case, no log.
    if (norm > 0.5 && norm < 2.0) || norm == 0.0 || !norm.is_finite() {
        return 1.0;
    }
    // norm = 2^e·(1 + f), f ∈ [0, 1): −½·log2 norm = −(e + log2(1 + f))/2
    // rounds to −⌈e/2⌉ while log2(1 + f) is inside (0, 1). Away from its ends
    // (f within 1e-10 of 0 or 1) the rounding error of `log2`, below 1e-12
    // for any exponent, cannot cross a rounding boundary, so the exponent
    // bits give the same k as the formula without a log; so do they for an
    // exact power of two (log2 of it is exact); near the ends, and for
    // subnormal norms, the formula decides.
    let bits = norm.to_bits();
    let (biased, fraction) = ((bits >> 52) & 0x7ff, bits & ((1 << 52) - 1));
    const EDGE: u64 = 450_360; // ≈ 1e-10 · 2^52
    let e = biased as i32 - 1023;
    let k = if biased != 0 && fraction > EDGE && fraction < (1 << 52) - EDGE {
        -(e + 1).div_euclid(2)
    } else if biased != 0 && fraction == 0 {
        // norm = 2^e exactly, log2 = e: −e/2, a half rounded away from zero.
        if e % 2 == 0 {
            -e / 2
        } else if e > 0 {
            -(e + 1) / 2
        } else {
            (1 - e) / 2
        }
    } else {
        // A finite norm's log2 is within ±1075, so k is an integer in ±538:
        // the conversion is exact.
        (-0.5 * norm.log2()).round() as i32
    };
    let k = k.clamp(-RUIZ_STEP, RUIZ_STEP);
    // 2^k for |k| ≤ 32 from its exponent bits (exactly `2f64.powi(k)`).
    f64::from_bits(((1023 + k) as u64) << 52)
}

impl Scaled {
    /// Equilibrates `qp` into these buffers (allocating only when its size
    /// changes): passes of Ruiz scaling of `[P Aᵀ; A 0]` until every row and
    /// column has an ∞-norm within a factor 2 of 1 (or `RUIZ_PASSES`). The
    /// factors are powers of two, so the scaled data are exact. (Starting
    /// from the last tick's factors saves passes, but drifts to equilibria
    /// on which the squeeze spec's answers miss the optimality check.)
    fn equilibrate(&mut self, qp: &QpProblem) {
        let (n, m) = (qp.n(), qp.m());
        if self.p.shape() != (n, n) {
            self.p = DMatrix::zeros(n, n);
        }
        if self.a.shape() != (m, n) {
            self.a = DMatrix::zeros(m, n);
        }
        for (v, len) in [
            (&mut self.q, n),
            (&mut self.d, n),
            (&mut self.l, m),
            (&mut self.u, m),
            (&mut self.e, m),
        ] {
            if v.len() != len {
                *v = DVector::zeros(len);
            }
        }
        for (v, len) in [
            (&mut self.step_d, n),
            (&mut self.norm_d, n),
            (&mut self.norm_p, n),
            (&mut self.last_d, n),
            (&mut self.step_e, m),
            (&mut self.norm_e, m),
            (&mut self.last_e, m),
        ] {
            v.resize(len, 0.0);
        }
        // Room for every entry, so a pattern that fills in never allocates.
        self.nonzero_p.clear();
        self.nonzero_a.clear();
        self.columns.clear();
        reserve(&mut self.nonzero_p, n * n);
        reserve(&mut self.nonzero_a, m * n);
        reserve(&mut self.columns, n);
        self.d.as_mut_slice().fill(1.0);
        self.e.as_mut_slice().fill(1.0);
        // The copy is the first pass's scaling (by 1); each sweep scales by
        // the last pass's factors and measures the result's norms at once.
        self.step_d.fill(1.0);
        self.step_e.fill(1.0);
        let (mut copy, mut last_sweep) = (true, false);
        // Column-major slices: column j of P̃ and Ã is contiguous; after the
        // copy a sweep visits only the entries it listed as nonzero.
        let (p_in, a_in) = (qp.p().as_slice(), qp.a().as_slice());
        for pass in 0..=RUIZ_PASSES {
            let Self {
                p,
                a,
                step_d,
                step_e,
                norm_d,
                norm_e,
                norm_p,
                nonzero_p,
                nonzero_a,
                columns,
                ..
            } = self;
            let (p, a) = (p.as_mut_slice(), a.as_mut_slice());
            // Factors of 1 on every column leave P̃ unchanged (D̃ P̃ D̃ = P̃).
            let sweep_p = step_d.iter().any(|&f| f != 1.0);
            norm_e.fill(0.0);
            for j in 0..n {
                let (pc, ac) = (&mut p[j * n..(j + 1) * n], &mut a[j * m..(j + 1) * m]);
                // `if x > w { w = x }` is `w = w.max(x)` (a NaN is skipped by
                // both) without max's NaN handling per entry.
                let mut norm = 0.0f64;
                if copy {
                    pc.copy_from_slice(&p_in[j * n..(j + 1) * n]);
                    ac.copy_from_slice(&a_in[j * m..(j + 1) * m]);
                    let mut zeros = 0;
                    for v in pc.iter() {
                        let x = v.abs();
                        zeros += usize::from(x == 0.0);
                        if x > norm {
                            norm = x;
                        }
                    }
                    norm_p[j] = norm;
                    let p_range = (zeros > 0).then(|| {
                        let from = nonzero_p.len();
                        nonzero_p.extend((0..n).filter(|&i| pc[i] != 0.0));
                        (from, nonzero_p.len())
                    });
                    let a_from = nonzero_a.len();
                    for (r, v) in ac.iter().enumerate() {
                        if *v == 0.0 {
                            continue;
                        }
                        nonzero_a.push(r);
                        let x = v.abs();
                        if x > norm {
                            norm = x;
                        }
                        if x > norm_e[r] {
                            norm_e[r] = x;
                        }
                    }
                    columns.push(Listed {
                        p: p_range,
                        a: (a_from, nonzero_a.len()),
                    });
                } else {
                    let dj = step_d[j];
                    let Listed {
                        p: p_range,
                        a: (a_from, a_to),
                    } = columns[j];
                    if !sweep_p {
                        norm = norm_p[j];
                    } else if let Some((p_from, p_to)) = p_range {
                        for &i in &nonzero_p[p_from..p_to] {
                            let v = &mut pc[i];
                            *v *= step_d[i] * dj;
                            let x = v.abs();
                            if x > norm {
                                norm = x;
                            }
                        }
                    } else {
                        // A column without zeros (a Gram matrix's): straight through.
                        for (v, &di) in pc.iter_mut().zip(step_d.iter()) {
                            *v *= di * dj;
                            let x = v.abs();
                            if x > norm {
                                norm = x;
                            }
                        }
                    }
                    norm_p[j] = norm;
                    for &r in &nonzero_a[a_from..a_to] {
                        let v = &mut ac[r];
                        *v *= step_e[r] * dj;
                        let x = v.abs();
                        if x > norm {
                            norm = x;
                        }
                        if x > norm_e[r] {
                            norm_e[r] = x;
                        }
                    }
                }
                norm_d[j] = norm;
            }
            copy = false;
            for (d, f) in self.d.as_mut_slice().iter_mut().zip(&self.step_d) {
                *d *= f;
            }
            for (e, f) in self.e.as_mut_slice().iter_mut().zip(&self.step_e) {
                *e *= f;
            }
            if pass == RUIZ_PASSES || last_sweep {
                break;
            }
            self.last_d.copy_from_slice(&self.step_d);
            self.last_e.copy_from_slice(&self.step_e);
            for (f, &norm) in self.step_d.iter_mut().zip(&self.norm_d) {
                *f = ruiz_factor(norm);
            }
            for (f, &norm) in self.step_e.iter_mut().zip(&self.norm_e) {
                *f = ruiz_factor(norm);
            }
            if self.step_d.iter().chain(&self.step_e).all(|&f| f == 1.0) {
                break;
            }
            // A pass that undoes the last one (powers of two: exactly)
            // returns to the state before it, and from there the passes
            // alternate between two states: the one the last pass reaches is
            // known by parity, so the passes left are skipped, with the same
            // result to the bit (on a serial chain one column's factor flips
            // between ½ and 2, and every solve ran all the passes).
            let undoes = pass > 0
                && (self.step_d.iter().zip(&self.last_d))
                    .chain(self.step_e.iter().zip(&self.last_e))
                    .all(|(s, l)| s * l == 1.0);
            if undoes && (RUIZ_PASSES - pass).is_multiple_of(2) {
                break;
            }
            last_sweep = undoes;
        }
        for (to, from, factor) in [
            (&mut self.q, qp.q(), &self.d),
            (&mut self.l, qp.l(), &self.e),
            (&mut self.u, qp.u(), &self.e),
        ] {
            let pairs = from.as_slice().iter().zip(factor.as_slice());
            for (t, (v, f)) in to.as_mut_slice().iter_mut().zip(pairs) {
                *t = v * f;
            }
        }
    }

    /// `ax = a x` for `a` the equilibrated `Ã` or the problem's own `A`
    /// (their zeros are the same), over the nonzero entries found by
    /// [`equilibrate`](Self::equilibrate): the sums of nalgebra's `gemv`
    /// (column after column) without their zero terms.
    fn a_mul(&self, a: &DMatrix<f64>, x: &DVector<f64>, ax: &mut DVector<f64>) {
        let (m, a, ax) = (a.nrows(), a.as_slice(), ax.as_mut_slice());
        ax.fill(0.0);
        for (j, listed) in self.columns.iter().enumerate() {
            let (from, to) = listed.a;
            let xj = x[j];
            for &r in &self.nonzero_a[from..to] {
                ax[r] += a[j * m + r] * xj;
            }
        }
    }

    /// The 2-norms of `Ã`'s rows into `norms`, summed column by column in
    /// the order of nalgebra's `row(r).norm()`, over the nonzero entries
    /// (a zero adds an exact zero).
    fn row_norms_into(&self, norms: &mut Vec<f64>) {
        let (m, a) = (self.a.nrows(), self.a.as_slice());
        norms.clear();
        norms.resize(m, 0.0);
        for (j, listed) in self.columns.iter().enumerate() {
            let (from, to) = listed.a;
            for &r in &self.nonzero_a[from..to] {
                let v = a[j * m + r];
                norms[r] += v * v;
            }
        }
        for w in norms.iter_mut() {
            *w = w.sqrt();
        }
    }

    /// How far `x + t·d`, `t ≥ 0`, goes before it reaches a row of `Ã` not in
    /// `active` (`None` when none stops it; a row `d` runs along, to 1e-9 of
    /// the row's and the step's size, is not one), with `Ãx` and `Ãd` left in
    /// the buffers.
    fn blocking(
        &self,
        x: &DVector<f64>,
        d: &DVector<f64>,
        active: &[Active],
        ax: &mut DVector<f64>,
        ad: &mut DVector<f64>,
    ) -> Option<f64> {
        self.a_mul(&self.a, x, ax);
        self.a_mul(&self.a, d, ad);
        let d_size = amax(d);
        let mut nearest: Option<f64> = None;
        for r in 0..self.a.nrows() {
            let along = ad[r];
            if along.abs() <= 1e-9 * self.norm_e[r] * d_size || active.iter().any(|c| c.row == r) {
                continue;
            }
            let bound = if along > 0.0 { self.u[r] } else { self.l[r] };
            if bound.is_finite() {
                let t = ((bound - ax[r]) / along).max(0.0);
                nearest = Some(nearest.map_or(t, |s: f64| s.min(t)));
            }
        }
        nearest
    }
}

/// The QP being solved with what every step reuses: its equilibrated data,
/// the damping `δ` added to `P̃`, the Cholesky factor of `P̃ + δI`, the norms
/// of `Ã`'s rows, and when the solve must end.
struct System<'a> {
    /// The problem as given (for the errors).
    qp: &'a QpProblem,
    data: &'a Scaled,
    /// The linear cost of this run: `q̃`, or the proximal step's.
    linear: &'a DVector<f64>,
    damping: f64,
    chol: &'a DMatrix<f64>,
    row_norms: &'a [f64],
    /// The start of the solve and its time limit.
    start: Instant,
    time_limit: Option<Duration>,
}

/// The mutable state of one active-set run (the [`Workspace`] but its
/// factor and norms, which [`System`] holds).
struct Run<'a> {
    x: &'a mut DVector<f64>,
    ax: &'a mut DVector<f64>,
    normal: &'a mut DVector<f64>,
    row: &'a mut DVector<f64>,
    kkt: &'a mut Kkt,
    span: &'a mut Span,
    active: &'a mut Vec<Active>,
    multipliers: &'a mut Vec<f64>,
    met: &'a mut Vec<(usize, f64)>,
    pending: &'a mut Vec<usize>,
    warm_left: &'a mut Vec<Active>,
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

/// The outer loop of Goldfarb–Idnani: add constraints until none is violated.
fn iterate(system: &System, run: &mut Run, settings: &DenseSettings) -> Result<u32, SolveError> {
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
const REFINE_ROUNDS: usize = 3;

/// Iterative refinement of the answer on its final active set: the
/// Goldfarb–Idnani updates `x += t·z` accumulate the error of each
/// direction (`cond(P̃) · ε` on a nearly singular `P̃`), so the KKT system of
/// the active set, `[P̃+δI N; Nᵀ 0][x; −μ] = [−linear; b]`, is factored once
/// and its residual corrected away, for as long as it shrinks. `x` and the
/// multipliers are updated in place; nothing changes when the system is
/// singular.
fn refine(system: &System, run: &mut Run) {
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
fn kkt_residual(system: &System, run: &mut Run) -> f64 {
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
fn next_constraint(system: &System, run: &mut Run, tol: f64) -> Option<Active> {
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
fn add(system: &System, run: &mut Run, p: Active) -> Result<(), SolveError> {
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

/// A numerical failure of the dense backend on `qp`.
fn failed(qp: &QpProblem, reason: String) -> SolveError {
    SolveError::Failed {
        backend: "dense",
        reason,
        problem: Box::new(qp.clone()),
    }
}

/// Factors `P` into `chol` (`n × n`) and returns the damping used: 0, or
/// `δ` when `P` is only semidefinite (then `chol` holds `P + δI`'s factor).
fn factor(p: &DMatrix<f64>, chol: &mut DMatrix<f64>) -> Option<f64> {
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
struct Kkt {
    /// `(n + k)²` entries, column-major: the matrix, then its LU factors.
    lu: Vec<f64>,
    /// The row swaps of partial pivoting, in order.
    swaps: Vec<(usize, usize)>,
    /// Right-hand side, then solution (`n + k`).
    rhs: Vec<f64>,
    /// The primal direction (`n`).
    z: DVector<f64>,
    /// The dual direction (`k`).
    r: Vec<f64>,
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
fn directions(system: &System, active: &[Active], normal: &DVector<f64>, kkt: &mut Kkt) -> bool {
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
fn kkt_matrix(system: &System, active: &[Active], kkt: &mut Kkt) {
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
fn lu_in_place(lu: &mut [f64], d: usize, swaps: &mut Vec<(usize, usize)>) {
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
fn lu_solve(lu: &[f64], d: usize, swaps: &[(usize, usize)], b: &mut [f64]) -> bool {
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

/// Householder QR of the active normals, for [`dependent`].
#[derive(Debug, Clone, Default)]
struct Span {
    /// `n × k`, column-major: the normals, then the reflectors below the diagonal.
    qr: Vec<f64>,
    /// The normal being tested, reflected (`n`).
    w: Vec<f64>,
}

/// Whether `normal` lies in the span of the active normals (to 1e-10):
/// the residual of its projection, `‖(Qᵀn)ₖ..‖` through a Householder QR of them.
fn dependent(a: &DMatrix<f64>, active: &[Active], normal: &DVector<f64>, span: &mut Span) -> bool {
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
fn row_dot(a: &DMatrix<f64>, row: usize, x: &DVector<f64>, buffer: &mut DVector<f64>) -> f64 {
    for (dst, src) in buffer.as_mut_slice().iter_mut().zip(self::row(a, row)) {
        *dst = src;
    }
    buffer.dot(x)
}

/// The entries of row `r` of a column-major matrix, in column order (every
/// `nrows`-th entry from `r`).
fn row(a: &DMatrix<f64>, r: usize) -> impl Iterator<Item = f64> + '_ {
    a.as_slice()
        .iter()
        .skip(r)
        .step_by(a.nrows().max(1))
        .copied()
}

/// The most violated inequality side not already active, signed so it
/// reads `nᵀx ≥ b` (`ax` is a buffer for `Ax`).
fn most_violated(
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

/// [`QpProblem::objective`] `½xᵀPx + qᵀx` with a buffer for `Px` (`n`).
fn objective(p: &DMatrix<f64>, q: &DVector<f64>, x: &DVector<f64>, px: &mut DVector<f64>) -> f64 {
    p.mul_to(x, px);
    0.5 * x.dot(px) + q.dot(x)
}

/// [`QpProblem::violation`] of `x` with a buffer for `Ax` (`m`), over `A`'s nonzeros.
fn violation(data: &Scaled, qp: &QpProblem, x: &DVector<f64>, ax: &mut DVector<f64>) -> f64 {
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
fn kkt_error(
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
fn amax(v: &DVector<f64>) -> f64 {
    v.as_slice().iter().fold(0.0, |w: f64, x| w.max(x.abs()))
}

/// `value ≤ limit`, false when either is NaN (a NaN fails every test).
fn at_most(value: f64, limit: f64) -> bool {
    value <= limit
}

/// `value < limit`, false when either is NaN.
fn below(value: f64, limit: f64) -> bool {
    value < limit
}

#[cfg(test)]
mod tests {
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
