//! Priority levels (strict priorities): the QP of one level, with the
//! higher levels' soft equalities eliminated through their null space and
//! their other rows held at the slack they needed.

use super::linearise::{ensure_len, Linearised};
use super::null_space::{add_gram, mul_into, null_space_into, Span};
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
