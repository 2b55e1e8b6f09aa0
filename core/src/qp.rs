//! The one QP form every stage builds and every backend solves:
//! minimise `½xᵀPx + qᵀx` subject to `l ≤ Ax ≤ u` (`l = u` for equalities,
//! `±∞` for a missing bound), and the [`QpSolver`] backend trait.

use nalgebra::{DMatrix, DVector};
use std::time::Duration;
use thiserror::Error;

/// A validated convex QP (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct QpProblem {
    p: DMatrix<f64>,
    q: DVector<f64>,
    a: DMatrix<f64>,
    l: DVector<f64>,
    u: DVector<f64>,
}

/// Why a QP is malformed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum QpError {
    /// A matrix or vector of the wrong size.
    #[error("{what}: expected {expected}, got {found}")]
    Dimension {
        /// Which part.
        what: &'static str,
        /// The size needed.
        expected: String,
        /// The size given.
        found: String,
    },
    /// NaN (anywhere) or an infinite entry in `P`, `q` or `A`.
    #[error("{what}[{index}] is {value}, not a finite number")]
    NonFinite {
        /// Which part.
        what: &'static str,
        /// Entry (row-major for matrices).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A lower bound of `+∞` or an upper bound of `−∞`: no finite `x`
    /// meets it (an absent side is `−∞` below, `+∞` above).
    #[error("row {row}: a {side} bound of {value} cannot be met; an absent bound is {absent}")]
    UnmeetableBound {
        /// The row.
        row: usize,
        /// `lower` or `upper`.
        side: &'static str,
        /// The bound.
        value: f64,
        /// How to write an absent bound on that side.
        absent: &'static str,
    },
    /// `l[row] > u[row]`.
    #[error("row {row}: lower bound {lower} > upper bound {upper}")]
    BoundsCrossed {
        /// The row.
        row: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// `P` is not symmetric.
    #[error("P is not symmetric: P[{row}][{col}] = {a} but P[{col}][{row}] = {b}")]
    NotSymmetric {
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// `P[row][col]`.
        a: f64,
        /// `P[col][row]`.
        b: f64,
    },
    /// `P` has a negative eigenvalue: the problem is not convex.
    #[error("P is not positive semidefinite (smallest eigenvalue {min_eigenvalue:.3e}): the QP is not convex")]
    NotConvex {
        /// The smallest eigenvalue.
        min_eigenvalue: f64,
    },
}

impl QpProblem {
    /// Validates and builds a QP: sizes agree, `P`, `q`, `A` finite, bounds
    /// not NaN and ordered, `P` symmetric and positive semidefinite.
    pub fn new(
        p: DMatrix<f64>,
        q: DVector<f64>,
        a: DMatrix<f64>,
        l: DVector<f64>,
        u: DVector<f64>,
    ) -> Result<Self, QpError> {
        let n = q.len();
        let dim = |what, expected: (usize, usize), found: (usize, usize)| QpError::Dimension {
            what,
            expected: format!("{}×{}", expected.0, expected.1),
            found: format!("{}×{}", found.0, found.1),
        };
        if p.shape() != (n, n) {
            return Err(dim("P", (n, n), p.shape()));
        }
        let m = a.nrows();
        if a.ncols() != n {
            return Err(dim("A", (m, n), a.shape()));
        }
        for (what, v) in [("l", &l), ("u", &u)] {
            if v.len() != m {
                return Err(dim(what, (m, 1), (v.len(), 1)));
            }
        }
        check_finite("P", &p)?;
        check_finite_vector("q", &q)?;
        check_finite("A", &a)?;
        check_bounds(&l, &u)?;
        check_symmetric(&p)?;
        let scale = p.amax().max(1.0);
        // PSD to 1e-10 of P's scale ⇔ P + 1e-10·scale·I is positive
        // definite: one Cholesky, far cheaper than eigenvalues; those are
        // computed only to report a failure.
        let shifted = &p + DMatrix::identity(n, n) * (1e-10 * scale.max(f64::MIN_POSITIVE));
        if n > 0 && shifted.cholesky().is_none() {
            let min_eigenvalue = p.clone().symmetric_eigenvalues().min();
            if min_eigenvalue < -1e-10 * scale {
                return Err(QpError::NotConvex { min_eigenvalue });
            }
        }
        Ok(Self { p, q, a, l, u })
    }

    /// The QP of `n` variables and `m` rows with every number zero (`P = 0`,
    /// `q = 0`, `A = 0`, `0 ≤ Ax ≤ 0`): valid, and the storage that
    /// [`refresh`](Self::refresh) rewrites in place.
    pub fn zeros(n: usize, m: usize) -> Self {
        Self {
            p: DMatrix::zeros(n, n),
            q: DVector::zeros(n),
            a: DMatrix::zeros(m, n),
            l: DVector::zeros(m),
            u: DVector::zeros(m),
        }
    }

    /// Gives the problem `n` variables and `m` rows, all numbers zero, keeping
    /// the storage when the shape is already that (no allocation then).
    pub fn reshape(&mut self, n: usize, m: usize) {
        if (self.n(), self.m()) == (n, m) {
            // Over slices: nalgebra's `fill` walks a generic strided iterator.
            for v in [&mut self.p, &mut self.a] {
                v.as_mut_slice().fill(0.0);
            }
            for v in [&mut self.q, &mut self.l, &mut self.u] {
                v.as_mut_slice().fill(0.0);
            }
        } else {
            *self = Self::zeros(n, m);
        }
    }

    /// Rewrites the numbers in place, the shape staying what
    /// [`reshape`](Self::reshape) or [`zeros`](Self::zeros) gave: `write` gets
    /// `P`, `q`, `A`, `l`, `u` as they are, then the problem is checked as
    /// [`new`](Self::new) checks it except for `P`'s semidefiniteness, which
    /// is the writer's duty (a stage's `P` is a sum of Gram matrices
    /// `2w(GN)ᵀGN`, slack weights `2w` and the objectives' reduced Hessian
    /// `NᵀHN`; a backend given a non-convex `P` fails with a [`SolveError`]).
    /// The checks are one pass, without allocation. On an error the problem is
    /// reset to zeros (still valid) and the error says what was wrong.
    pub fn refresh(&mut self, write: impl FnOnce(QpData<'_>)) -> Result<(), QpError> {
        let shape = (self.n(), self.m());
        write(QpData {
            p: &mut self.p,
            q: &mut self.q,
            a: &mut self.a,
            l: &mut self.l,
            u: &mut self.u,
        });
        let checked = self.check(shape);
        if checked.is_err() {
            *self = Self::zeros(shape.0, shape.1);
        }
        checked
    }

    /// The checks of [`refresh`](Self::refresh) for the shape `(n, m)`.
    fn check(&self, (n, m): (usize, usize)) -> Result<(), QpError> {
        let dim = |what, expected: (usize, usize), found: (usize, usize)| QpError::Dimension {
            what,
            expected: format!("{}×{}", expected.0, expected.1),
            found: format!("{}×{}", found.0, found.1),
        };
        for (what, expected, found) in [
            ("P", (n, n), self.p.shape()),
            ("q", (n, 1), self.q.shape()),
            ("A", (m, n), self.a.shape()),
            ("l", (m, 1), self.l.shape()),
            ("u", (m, 1), self.u.shape()),
        ] {
            if found != expected {
                return Err(dim(what, expected, found));
            }
        }
        check_finite("P", &self.p)?;
        check_finite_vector("q", &self.q)?;
        check_finite("A", &self.a)?;
        check_bounds(&self.l, &self.u)?;
        check_symmetric(&self.p)
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.q.len()
    }

    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.a.nrows()
    }

    /// The quadratic cost `P` (symmetric).
    pub fn p(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// The linear cost `q`.
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }

    /// The constraint matrix `A`.
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }

    /// Lower bounds `l` (`-∞` where none).
    pub fn l(&self) -> &DVector<f64> {
        &self.l
    }

    /// Upper bounds `u` (`+∞` where none).
    pub fn u(&self) -> &DVector<f64> {
        &self.u
    }

    /// The cost `½xᵀPx + qᵀx` (without allocating).
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        let n = self.n();
        let quadratic: f64 = (0..n)
            .map(|i| x[i] * (0..n).fold(0.0, |s, j| s + self.p[(i, j)] * x[j]))
            .sum();
        0.5 * quadratic + self.q.dot(x)
    }

    /// `(Ax)_row` (without allocating).
    pub fn row_dot(&self, row: usize, x: &DVector<f64>) -> f64 {
        (0..self.n()).fold(0.0, |s, j| s + self.a[(row, j)] * x[j])
    }

    /// The largest constraint violation `max(l − Ax, Ax − u, 0)` (without
    /// allocating); NaN when a row of `Ax` is NaN, so no check passes it.
    pub fn violation(&self, x: &DVector<f64>) -> f64 {
        crate::numeric::worst((0..self.m()).map(|i| {
            let ax = self.row_dot(i, x);
            if ax.is_nan() {
                f64::NAN
            } else {
                (self.l[i] - ax).max(ax - self.u[i]).max(0.0)
            }
        }))
    }
}

/// The numbers of a [`QpProblem`] lent to [`QpProblem::refresh`] to rewrite
/// in place (the shape must stay as it is).
pub struct QpData<'a> {
    /// `P` (`n × n`, symmetric positive semidefinite).
    pub p: &'a mut DMatrix<f64>,
    /// `q` (`n`).
    pub q: &'a mut DVector<f64>,
    /// `A` (`m × n`).
    pub a: &'a mut DMatrix<f64>,
    /// `l` (`m`, `−∞` where none).
    pub l: &'a mut DVector<f64>,
    /// `u` (`m`, `+∞` where none).
    pub u: &'a mut DVector<f64>,
}

/// The first non-finite entry of a matrix, counted row-major.
fn check_finite(what: &'static str, m: &DMatrix<f64>) -> Result<(), QpError> {
    if crate::numeric::all_finite(m.as_slice()) {
        return Ok(());
    }
    let cols = m.ncols();
    for index in 0..m.len() {
        let value = m[(index / cols, index % cols)];
        if !value.is_finite() {
            return Err(QpError::NonFinite { what, index, value });
        }
    }
    Ok(())
}

/// The first non-finite entry of a vector.
fn check_finite_vector(what: &'static str, v: &DVector<f64>) -> Result<(), QpError> {
    if crate::numeric::all_finite(v.as_slice()) {
        return Ok(());
    }
    match v.as_slice().iter().position(|v| !v.is_finite()) {
        Some(index) => Err(QpError::NonFinite {
            what,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Bounds not NaN and `l ≤ u`, row by row.
fn check_bounds(l: &DVector<f64>, u: &DVector<f64>) -> Result<(), QpError> {
    for (row, (&lower, &upper)) in l.as_slice().iter().zip(u.as_slice()).enumerate() {
        if lower.is_nan() || upper.is_nan() {
            let (what, value) = if lower.is_nan() {
                ("l", lower)
            } else {
                ("u", upper)
            };
            return Err(QpError::NonFinite {
                what,
                index: row,
                value,
            });
        }
        if lower == f64::INFINITY || upper == f64::NEG_INFINITY {
            let (side, value, absent) = if lower == f64::INFINITY {
                ("lower", lower, "-inf")
            } else {
                ("upper", upper, "+inf")
            };
            return Err(QpError::UnmeetableBound {
                row,
                side,
                value,
                absent,
            });
        }
        if lower > upper {
            return Err(QpError::BoundsCrossed { row, lower, upper });
        }
    }
    Ok(())
}

/// `P` symmetric to 1e-12 of its largest entry (the worst pair is named).
fn check_symmetric(p: &DMatrix<f64>) -> Result<(), QpError> {
    let n = p.nrows();
    let s = p.as_slice();
    // Column-major: (r, c) is at c·n + r. A stage writes both triangles with
    // the same numbers: exactly symmetric, no scale needed.
    let exact = (0..n).all(|c| (0..c).all(|r| s[c * n + r] == s[r * n + c]));
    if exact {
        return Ok(());
    }
    let scale = s.iter().fold(1.0f64, |w, v| w.max(v.abs()));
    let mut worst = (0.0, 0, 0);
    for r in 0..n {
        for c in r + 1..n {
            let d = (s[c * n + r] - s[r * n + c]).abs();
            if d > worst.0 {
                worst = (d, r, c);
            }
        }
    }
    if worst.0 > 1e-12 * scale {
        let (_, row, col) = worst;
        return Err(QpError::NotSymmetric {
            row,
            col,
            a: p[(row, col)],
            b: p[(col, row)],
        });
    }
    Ok(())
}

/// How a successful solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the backend's tolerances.
    Solved,
    /// Solved to the backend's reduced tolerances only.
    AlmostSolved,
}

impl QpStatus {
    /// The status as printed (`"solved"`, `"almost_solved"`).
    pub fn as_str(self) -> &'static str {
        match self {
            QpStatus::Solved => "solved",
            QpStatus::AlmostSolved => "almost_solved",
        }
    }
}

/// A backend's answer to a QP.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The minimiser.
    pub x: DVector<f64>,
    /// How the solve ended.
    pub status: QpStatus,
    /// `½xᵀPx + qᵀx` at `x`.
    pub objective: f64,
    /// Backend iterations.
    pub iterations: u32,
    /// Wall time of the solve.
    pub solve_time: Duration,
}

impl Default for QpSolution {
    /// An empty answer (no variables, zero cost), to be filled by
    /// [`QpSolver::solve_into`].
    fn default() -> Self {
        Self {
            x: DVector::zeros(0),
            status: QpStatus::Solved,
            objective: 0.0,
            iterations: 0,
            solve_time: Duration::ZERO,
        }
    }
}

/// A failed solve. Carries the problem so it can be dumped and replayed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    /// No `x` satisfies the constraints.
    #[error("{backend}: the QP is infeasible")]
    Infeasible {
        /// Backend name.
        backend: &'static str,
        /// The problem.
        problem: Box<QpProblem>,
    },
    /// The cost is unbounded below.
    #[error("{backend}: the QP is unbounded")]
    Unbounded {
        /// Backend name.
        backend: &'static str,
        /// The problem.
        problem: Box<QpProblem>,
    },
    /// The solve ran out of its time limit (see the backends' settings).
    #[error("{backend}: time limit of {} s reached", limit.as_secs_f64())]
    TimeLimit {
        /// Backend name.
        backend: &'static str,
        /// The limit that was reached.
        limit: Duration,
        /// The problem.
        problem: Box<QpProblem>,
    },
    /// Iteration limit, a numerical failure, or an answer that does not
    /// meet the optimality conditions.
    #[error("{backend}: no solution ({reason})")]
    Failed {
        /// Backend name.
        backend: &'static str,
        /// What the backend reported.
        reason: String,
        /// The problem.
        problem: Box<QpProblem>,
    },
}

impl SolveError {
    /// The problem the backend failed on.
    pub fn problem(&self) -> &QpProblem {
        match self {
            SolveError::Infeasible { problem, .. }
            | SolveError::Unbounded { problem, .. }
            | SolveError::TimeLimit { problem, .. }
            | SolveError::Failed { problem, .. } => problem,
        }
    }

    /// The outcome as `solve-qp` prints it: `infeasible`, `unbounded`,
    /// `time_limit_reached`, `failed`.
    pub fn status(&self) -> &'static str {
        match self {
            SolveError::Infeasible { .. } => "infeasible",
            SolveError::Unbounded { .. } => "unbounded",
            SolveError::TimeLimit { .. } => "time_limit_reached",
            SolveError::Failed { .. } => "failed",
        }
    }
}

/// A QP backend. `&mut self` lets a backend keep its workspace and warm-start
/// from one control tick to the next.
pub trait QpSolver: Send {
    /// The backend's name (`"clarabel"`, ...).
    fn name(&self) -> &'static str;
    /// Solves `qp`.
    fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, SolveError>;
    /// Solves `qp` into `out`, reusing its storage: a backend that keeps its
    /// workspace writes the answer without allocating (the dense one does).
    /// On an error `out` is left as it was or partly written. Default:
    /// [`solve`](Self::solve), then the answer moved into `out`.
    fn solve_into(&mut self, qp: &QpProblem, out: &mut QpSolution) -> Result<(), SolveError> {
        *out = self.solve(qp)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Parts = (
        DMatrix<f64>,
        DVector<f64>,
        DMatrix<f64>,
        DVector<f64>,
        DVector<f64>,
    );

    fn ok() -> Parts {
        (
            DMatrix::identity(2, 2),
            DVector::from_vec(vec![1.0, -1.0]),
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            DVector::from_vec(vec![f64::NEG_INFINITY]),
            DVector::from_vec(vec![1.0]),
        )
    }

    #[test]
    fn malformed_problems_are_named() {
        let (p, q, a, l, u) = ok();
        assert!(QpProblem::new(p.clone(), q.clone(), a.clone(), l.clone(), u.clone()).is_ok());
        let e = QpProblem::new(
            DMatrix::identity(3, 3),
            q.clone(),
            a.clone(),
            l.clone(),
            u.clone(),
        );
        assert!(matches!(e, Err(QpError::Dimension { what: "P", .. })));
        let e = QpProblem::new(
            p.clone(),
            q.clone(),
            a.clone(),
            DVector::from_vec(vec![2.0]),
            u.clone(),
        );
        assert!(matches!(e, Err(QpError::BoundsCrossed { row: 0, .. })));
        // +∞ below or −∞ above is no bound anyone can meet (Clarabel said
        // "solved" with x = 1e20 for it).
        for (lower, upper, side) in [
            (f64::INFINITY, f64::INFINITY, "lower"),
            (f64::NEG_INFINITY, f64::NEG_INFINITY, "upper"),
        ] {
            let e = QpProblem::new(
                p.clone(),
                q.clone(),
                a.clone(),
                DVector::from_vec(vec![lower]),
                DVector::from_vec(vec![upper]),
            )
            .unwrap_err();
            assert!(
                matches!(e, QpError::UnmeetableBound { row: 0, side: s, .. } if s == side),
                "{e}"
            );
        }
        let mut bad = p.clone();
        bad[(0, 1)] = 0.5;
        let e = QpProblem::new(bad, q.clone(), a.clone(), l.clone(), u.clone());
        assert!(matches!(
            e,
            Err(QpError::NotSymmetric { row: 0, col: 1, .. })
        ));
        let e = QpProblem::new(-p.clone(), q.clone(), a.clone(), l.clone(), u.clone());
        assert!(matches!(e, Err(QpError::NotConvex { .. })));
        let e = QpProblem::new(
            p.clone(),
            DVector::from_vec(vec![f64::NAN, 0.0]),
            a.clone(),
            l.clone(),
            u.clone(),
        );
        assert!(matches!(
            e,
            Err(QpError::NonFinite {
                what: "q",
                index: 0,
                ..
            })
        ));
        let e = QpProblem::new(p, q, a, DVector::from_vec(vec![f64::NAN]), u);
        assert!(matches!(e, Err(QpError::NonFinite { what: "l", .. })));
    }

    #[test]
    fn a_time_limit_prints_its_seconds_and_status() {
        let (p, q, a, l, u) = ok();
        let e = SolveError::TimeLimit {
            backend: "dense",
            limit: Duration::from_millis(1500),
            problem: Box::new(QpProblem::new(p, q, a, l, u).unwrap()),
        };
        assert_eq!(e.to_string(), "dense: time limit of 1.5 s reached");
        assert_eq!(e.status(), "time_limit_reached");
    }

    #[test]
    fn objective_and_violation() {
        let (p, q, a, l, u) = ok();
        let qp = QpProblem::new(p, q, a, l, u).unwrap();
        let x = DVector::from_vec(vec![1.0, 2.0]);
        assert_eq!(qp.objective(&x), 0.5 * 5.0 + 1.0 - 2.0);
        assert_eq!(qp.violation(&x), 2.0);
    }

    #[test]
    fn a_nan_answer_violates_every_check() {
        let (p, q, a, l, u) = ok();
        let qp = QpProblem::new(p, q, a, l, u).unwrap();
        for at in 0..2 {
            let mut x = DVector::from_vec(vec![0.0, 0.0]);
            x[at] = f64::NAN;
            // `NaN.max(0.0)` is 0: the fold used to read a NaN answer as feasible.
            assert!(qp.violation(&x).is_nan(), "NaN at {at}");
        }
        let x = DVector::from_vec(vec![f64::INFINITY, 0.0]);
        let v = qp.violation(&x);
        assert!(v.is_nan() || v == f64::INFINITY, "an infinite answer: {v}");
    }
}
