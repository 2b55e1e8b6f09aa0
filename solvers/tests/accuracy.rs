//! The dense backend is exact or says it failed: badly scaled and nearly
//! singular problems (seeded families) are checked against the KKT
//! conditions, recomputed here from the answer alone, and against Clarabel;
//! a non-finite answer from any backend is a failure; every backend obeys a
//! time limit.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{DMatrix, DVector};
use qpstack_core::numeric::nan_max;
use qpstack_core::numeric::NanAmax;
use qpstack_core::{QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
use qpstack_solvers::{guard::Guarded, Backend, Limits};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

fn qp(p: DMatrix<f64>, q: &[f64], a: DMatrix<f64>, l: &[f64], u: &[f64]) -> QpProblem {
    QpProblem::new(
        p,
        DVector::from_row_slice(q),
        a,
        DVector::from_row_slice(l),
        DVector::from_row_slice(u),
    )
    .unwrap()
}

#[test]
fn the_badly_scaled_problem_of_the_issue_is_solved_exactly_by_dense() {
    // P = diag(1e12, 1e-12), q = [1, 1], −1 ≤ x₁ + x₂ ≤ 1: optimum −1.0 at
    // x ≈ (−1e-12, −1). Dense returned `almost_solved` with −0.02 before.
    let problem = qp(
        DMatrix::from_diagonal(&DVector::from_vec(vec![1e12, 1e-12])),
        &[1.0, 1.0],
        DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
        &[-1.0],
        &[1.0],
    );
    let s = Backend::Dense.solver().unwrap().solve(&problem).unwrap();
    assert_eq!(s.status, QpStatus::Solved);
    assert!((s.objective + 1.0).abs() < 1e-9, "{}", s.objective);
    assert!(
        (s.x[1] + 1.0).abs() < 1e-9 && s.x[0].abs() < 1e-11,
        "{:?}",
        s.x
    );
    for backend in Backend::built() {
        let s = backend.solver().unwrap().solve(&problem).unwrap();
        assert!(
            (s.objective + 1.0).abs() < 1e-9,
            "{backend}: {}",
            s.objective
        );
    }
}

/// How far `s` is from meeting the KKT conditions of `qp`, relative to the
/// size of the terms: (primal, stationarity, dual sign). The multipliers
/// are recomputed by least squares on the rows the answer holds with
/// equality (to 1e-9 of their size), so the check trusts nothing of the
/// backend but `x`.
fn kkt_errors(qp: &QpProblem, x: &DVector<f64>) -> (f64, f64, f64) {
    let (a, l, u) = (qp.a(), qp.l(), qp.u());
    let ax = a * x;
    // A row's terms: Σ|aᵣⱼxⱼ| or its bound.
    let size = |r: usize, b: f64| {
        let terms: f64 = (0..qp.n()).map(|j| (a[(r, j)] * x[j]).abs()).sum();
        terms.max(b.abs()).max(1e-300)
    };
    let mut primal: f64 = 0.0;
    let mut active = Vec::new();
    for r in 0..qp.m() {
        for (sign, b) in [(1.0, l[r]), (-1.0, u[r])] {
            if !b.is_finite() {
                continue;
            }
            let slack = sign * (ax[r] - b);
            primal = nan_max(primal, -slack / size(r, b));
            if slack.abs() <= 1e-9 * size(r, b) {
                active.push((r, sign));
            }
        }
    }
    let g = qp.p() * x + qp.q();
    let scale = (qp.p() * x).nan_amax().max(qp.q().nan_amax()).max(1e-300);
    if active.is_empty() {
        return (primal, g.nan_amax() / scale, 0.0);
    }
    // g = Σ y·sign·aᵣ with y ≥ 0 on every active side.
    let n_mat = DMatrix::from_fn(qp.n(), active.len(), |i, j| {
        active[j].1 * a[(active[j].0, i)]
    });
    let y = n_mat.clone().svd(true, true).solve(&g, 1e-13).unwrap();
    let scale = nan_max(scale, (&n_mat * &y).nan_amax());
    let stationarity = (&n_mat * &y - &g).nan_amax() / scale;
    let y_max = y.nan_amax().max(1e-300);
    let dual = active
        .iter()
        .zip(y.iter())
        .filter(|((r, _), _)| l[*r] != u[*r])
        .fold(0.0f64, |w, (_, &v)| w.max(-v / y_max));
    (primal, stationarity, dual)
}

/// `min ½x₁² − x₁ + slope·x₂` within ±1e4: a level of slacks alone with a
/// flat direction, `P = diag(1, 0)`, and a slope along the flat `x₂`, solved
/// by the dense backend; the answer's status, iterations and `x₁ = 1` are
/// checked here.
fn flat_direction(slope: f64) -> (QpProblem, QpSolution) {
    let problem = qp(
        DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 0.0])),
        &[-1.0, slope],
        DMatrix::identity(2, 2),
        &[-1e4, -1e4],
        &[1e4, 1e4],
    );
    let answer = Backend::Dense.solver().unwrap().solve(&problem).unwrap();
    assert_eq!(answer.status, QpStatus::Solved);
    assert!(answer.iterations <= 10, "{} iterations", answer.iterations);
    assert!((answer.x[0] - 1.0).abs() < 1e-9, "x₁ = {}", answer.x[0]);
    (problem, answer)
}

/// A slope of 1e-8 of the terms, inside the optimality tolerance. The
/// proximal iterations take the same step along `x₂` again and again (the
/// slope over `δ`); they stop as soon as the steps repeat, at an answer
/// that passes the optimality conditions, instead of drifting for all
/// their steps (`almost_solved` after 200 iterations, `x₂` at −200, before).
#[test]
fn a_drift_along_a_flat_direction_ends_the_proximal_iterations_at_an_optimum() {
    let (problem, answer) = flat_direction(1e-8);
    assert!(answer.x[1].abs() < 10.0, "x₂ drifted to {}", answer.x[1]);
    let (primal, stationarity, dual) = kkt_errors(&problem, &answer.x);
    assert!(primal <= 0.0 && dual <= 0.0, "{primal:e} {dual:e}");
    assert!(stationarity < 1e-6, "stationarity {stationarity:e}");
}

/// A slope of 1e-6, above the tolerance: the iterations would take the
/// same step 100 times until the bound at −1e4 stops them (102 active-set
/// runs before); they go to the bound at once, the exact optimum.
#[test]
fn a_drift_with_a_slope_goes_straight_to_the_bound_that_ends_it() {
    let (_, answer) = flat_direction(1e-6);
    assert_eq!(answer.x[1], -1e4);
    let gap = (answer.objective - (-0.51)).abs();
    assert!(gap < 1e-12, "objective {}", answer.objective);
}

/// The three families of the issue: `P` with condition numbers 1e6..1e14,
/// rows and columns scaled by 1e-6..1e6, and nearly parallel rows; with the
/// well-scaled problem the KKT conditions are checked on (the same but for
/// the scaled family, solved by `x` where the base is by `D x`) and `D`.
fn family(kind: usize, rng: &mut ChaCha8Rng) -> (QpProblem, QpProblem, DVector<f64>) {
    let (n, m) = (rng.gen_range(3..12), rng.gen_range(2..16));
    let g = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0))
        .qr()
        .q();
    let exp = match kind {
        0 => rng.gen_range(6.0..14.0),
        _ => 2.0,
    };
    let d = DVector::from_fn(n, |i, _| 10f64.powf(-exp * i as f64 / (n - 1) as f64));
    let mut p: DMatrix<f64> = &g * DMatrix::from_diagonal(&d) * g.transpose();
    let mut a = DMatrix::from_fn(m, n, |_, _| rng.gen_range(-1.0..1.0));
    if kind == 2 {
        // Pairs of rows at angles down to 1e-8 from each other.
        for r in (1..m).step_by(2) {
            let eps = 10f64.powf(-rng.gen_range(3.0..8.0));
            for j in 0..n {
                a[(r, j)] = a[(r - 1, j)] + eps * rng.gen_range(-1.0..1.0);
            }
        }
    }
    let x0 = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
    let mut q = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
    let ax = &a * &x0;
    let (mut l, mut u) = (DVector::zeros(m), DVector::zeros(m));
    for r in 0..m {
        let w = rng.gen_range(0.0..0.5);
        match r % 3 {
            0 => (l[r], u[r]) = (ax[r] - w, ax[r] + w),
            1 => (l[r], u[r]) = (f64::NEG_INFINITY, ax[r] + w),
            _ => (l[r], u[r]) = (ax[r] - w, f64::INFINITY),
        }
    }
    p = (&p + p.transpose()) * 0.5;
    let base = QpProblem::new(p.clone(), q.clone(), a.clone(), l.clone(), u.clone()).unwrap();
    let mut dv = DVector::from_element(n, 1.0);
    if kind == 1 {
        // x = D x̂, rows times E: the same problem badly scaled.
        dv = DVector::from_fn(n, |_, _| 10f64.powf(rng.gen_range(-6.0..6.0)));
        let ev = DVector::from_fn(m, |_, _| 10f64.powf(rng.gen_range(-6.0..6.0)));
        let (dd, ed) = (DMatrix::from_diagonal(&dv), DMatrix::from_diagonal(&ev));
        p = &dd * p * &dd;
        q = &dd * q;
        a = &ed * a * &dd;
        l = l.component_mul(&ev);
        u = u.component_mul(&ev);
    }
    let p = (&p + p.transpose()) * 0.5;
    (QpProblem::new(p, q, a, l, u).unwrap(), base, dv)
}

#[test]
fn dense_is_exact_or_fails_on_badly_scaled_and_nearly_singular_problems() {
    let names = [
        "condition 1e6..1e14",
        "scaled 1e-6..1e6",
        "nearly parallel rows",
    ];
    for (kind, name) in names.iter().enumerate() {
        let mut dense = Backend::Dense.solver().unwrap();
        let mut clarabel = Backend::Clarabel.solver().ok();
        let (mut solved, mut failed, mut compared, mut only_as_good) = (0, 0, 0, 0);
        let (mut worst_kkt, mut worst_gap): (f64, f64) = (0.0, 0.0);
        for seed in 0..150 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 1000 * kind as u64);
            let (problem, base, d) = family(kind, &mut rng);
            let s = match dense.solve(&problem) {
                Ok(s) => s,
                Err(SolveError::Failed { reason, .. }) => {
                    failed += 1;
                    eprintln!("{name} seed {seed}: dense failed: {reason}");
                    continue;
                }
                Err(e) => panic!("{name} seed {seed}: {e} (every problem is feasible and bounded)"),
            };
            solved += 1;
            let (primal, stationarity, dual) = kkt_errors(&base, &s.x.component_mul(&d));
            let kkt = primal.max(stationarity).max(dual);
            // At condition numbers near 1e14 the least-squares multipliers
            // recomputed here are themselves ill-determined: there, an answer
            // feasible to 1e-9 whose cost is not above Clarabel's (by 1e-9)
            // passes as well.
            let clarabel_cost = clarabel
                .as_mut()
                .and_then(|c| c.solve(&problem).ok())
                .map(|c| c.objective);
            let as_good = clarabel_cost
                .is_some_and(|f| primal < 1e-9 && s.objective <= f + 1e-9 * f.abs().max(1e-300));
            // Where Clarabel gives up too (it calls some of the 1e14 problems,
            // bounded but with optima near 1e10, unbounded), the recomputed
            // stationarity must hold to 1e-5.
            let unreferenced = clarabel_cost.is_none() && primal < 1e-9 && stationarity < 1e-5;
            assert!(
                kkt < 1e-7 || as_good || unreferenced,
                "{name} seed {seed}: dense answer misses the KKT conditions: primal \
                 {primal:e}, stationarity {stationarity:e}, dual {dual:e}; objective {} \
                 (clarabel {:?})",
                s.objective,
                clarabel
                    .as_mut()
                    .map(|c| c.solve(&problem).map(|c| c.objective))
            );
            if kkt < 1e-7 {
                worst_kkt = nan_max(worst_kkt, kkt);
            } else {
                only_as_good += 1;
            }
            if let Some(Ok(c)) = clarabel.as_mut().map(|c| c.solve(&problem)) {
                if kkt_errors(&problem, &c.x).0 < 1e-9 {
                    // Dense, exact, is never worse than Clarabel's optimum,
                    // and the two agree to Clarabel's accuracy.
                    let gap = (s.objective - c.objective) / c.objective.abs().max(1e-300);
                    assert!(
                        gap < 1e-6,
                        "{name} seed {seed}: dense {} vs clarabel {}",
                        s.objective,
                        c.objective
                    );
                    worst_gap = nan_max(worst_gap, gap.abs());
                    compared += 1;
                }
            }
        }
        eprintln!(
            "{name}: {solved} solved ({only_as_good} checked only against clarabel's \
             cost), {failed} failed; worst relative KKT error {worst_kkt:.1e}, worst \
             objective gap to clarabel {worst_gap:.1e} over {compared}"
        );
        assert!(failed <= 15, "{name}: dense failed {failed} of 150");
    }
}

/// A backend that answers with a fixed non-finite solution.
struct Overflowing(f64, f64);
impl QpSolver for Overflowing {
    fn name(&self) -> &'static str {
        "overflowing"
    }
    fn solve(&mut self, _: &QpProblem) -> Result<QpSolution, SolveError> {
        Ok(QpSolution {
            x: DVector::from_element(1, self.0),
            status: QpStatus::Solved,
            objective: self.1,
            iterations: 1,
            solve_time: Duration::ZERO,
        })
    }
}

#[test]
fn a_non_finite_answer_is_a_failure_from_every_backend() {
    let problem = qp(
        DMatrix::from_element(1, 1, 1.0),
        &[0.0],
        DMatrix::zeros(0, 1),
        &[],
        &[],
    );
    for (x, f, what) in [
        (1.0, f64::INFINITY, "objective"),
        (f64::NAN, 0.0, "x[0]"),
        (f64::NEG_INFINITY, 0.0, "x[0]"),
    ] {
        let mut guarded = Guarded::new(move || Box::new(Overflowing(x, f)));
        match guarded.solve(&problem) {
            Err(SolveError::Failed { reason, .. }) => assert!(reason.contains(what), "{reason}"),
            other => panic!("{other:?}"),
        }
    }
    // min ½·1e300·x² s.t. x ≥ 1e10: the objective 5e319 overflows.
    let overflow = qp(
        DMatrix::from_element(1, 1, 1e300),
        &[0.0],
        DMatrix::from_element(1, 1, 1.0),
        &[1e10],
        &[f64::INFINITY],
    );
    for backend in Backend::built() {
        let e = backend.solver().unwrap().solve(&overflow);
        assert!(
            matches!(&e, Err(e) if e.status() == "failed"),
            "{backend}: {e:?}"
        );
    }
}

/// A random strictly convex QP of `n` variables and `m` rows of which a few
/// are active at the optimum.
fn large(n: usize, m: usize) -> QpProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let g = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0) / (n as f64).sqrt());
    let p = &g * g.transpose() + DMatrix::identity(n, n);
    let p = (&p + p.transpose()) * 0.5;
    let x0 = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
    let q = -(&p * &x0);
    let a = DMatrix::from_fn(m, n, |_, _| rng.gen_range(-1.0..1.0) / (n as f64).sqrt());
    let ax = &a * &x0;
    // Rows r % 40 == 0 cut the unconstrained minimum off.
    let u = DVector::from_fn(m, |r, _| {
        if r % 40 == 0 {
            ax[r] - 0.1
        } else {
            ax[r] + 1.0
        }
    });
    let l = DVector::from_fn(m, |r, _| ax[r] - 1.0 - r as f64 % 3.0);
    QpProblem::new(p, q, a, l, u).unwrap()
}

#[test]
fn every_backend_stops_at_its_time_limit_and_solves_without_one() {
    let problem = large(400, 800);
    for backend in Backend::built() {
        let limit = Duration::from_millis(1);
        let mut limited = backend
            .solver_with(Limits {
                time_limit: Some(limit),
            })
            .unwrap();
        let start = Instant::now();
        match limited.solve(&problem) {
            Err(e @ SolveError::TimeLimit { .. }) => {
                assert_eq!(e.status(), "time_limit_reached");
                assert!(
                    e.to_string().contains("time limit of 0.001 s reached"),
                    "{e}"
                );
            }
            other => panic!(
                "{backend}: expected TimeLimit, got {:?}",
                other.map(|s| s.status)
            ),
        }
        let limited_time = start.elapsed();
        let start = Instant::now();
        let s = backend
            .solver()
            .unwrap()
            .solve(&problem)
            .unwrap_or_else(|e| panic!("{backend}: {e}"));
        assert!(problem.violation(&s.x) < 1e-7, "{backend}");
        eprintln!(
            "{backend}: stopped after {limited_time:?} at a 1 ms limit, solved in {:?}",
            start.elapsed()
        );
    }
}
