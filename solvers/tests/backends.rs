//! Every backend against QPs whose optimum is known by construction (KKT
//! conditions), including degenerate (zero-multiplier active) rows, and
//! against infeasible and unbounded problems.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{DMatrix, DVector};
use qpstack_core::numeric::{nan_max, objective_gap, NanAmax};
use qpstack_core::{QpProblem, QpSolver, SolveError};
use qpstack_solvers::Backend;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A strictly convex QP with optimum `x*`: rows are active at the upper bound
/// (multiplier > 0), at the lower bound (multiplier < 0), degenerate (active,
/// multiplier 0), equalities, or inactive; `q = −P x* − Aᵀλ`.
fn known_qp(rng: &mut ChaCha8Rng, n: usize, m: usize) -> (QpProblem, DVector<f64>) {
    let g = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
    // Condition number up to ~1e4, like a weighted control QP.
    let d = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| {
        10f64.powf(-2.0 + 4.0 * i as f64 / n as f64)
    }));
    let p = &g * d * g.transpose() + DMatrix::identity(n, n) * 1e-3;
    let p = (&p + p.transpose()) * 0.5;
    let a = DMatrix::from_fn(m, n, |_, _| rng.gen_range(-1.0..1.0));
    let x = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
    let ax = &a * &x;
    let (mut l, mut u, mut lambda) = (DVector::zeros(m), DVector::zeros(m), DVector::zeros(m));
    for r in 0..m {
        match r % 5 {
            0 => {
                lambda[r] = rng.gen_range(0.1..2.0);
                u[r] = ax[r];
                l[r] = f64::NEG_INFINITY;
            }
            1 => {
                lambda[r] = -rng.gen_range(0.1..2.0);
                l[r] = ax[r];
                u[r] = ax[r] + rng.gen_range(0.1..1.0);
            }
            2 => {
                u[r] = ax[r];
                l[r] = ax[r] - 1.0;
            }
            3 => {
                lambda[r] = rng.gen_range(-1.0..1.0);
                l[r] = ax[r];
                u[r] = ax[r];
            }
            _ => {
                l[r] = ax[r] - rng.gen_range(0.1..1.0);
                u[r] = f64::INFINITY;
            }
        }
    }
    let q = -(&p * &x) - a.transpose() * &lambda;
    (QpProblem::new(p, q, a, l, u).unwrap(), x)
}

#[test]
fn every_backend_finds_the_known_optimum() {
    for backend in Backend::built() {
        let name = backend.name();
        let mut solver = backend.solver().unwrap();
        let mut worst_dx: f64 = 0.0;
        for seed in 0..200 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (n, m) = (rng.gen_range(2..18), rng.gen_range(0..30));
            let (qp, x_star) = known_qp(&mut rng, n, m);
            let s = solver
                .solve(&qp)
                .unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            let f_star = qp.objective(&x_star);
            let gap = objective_gap(s.objective, f_star);
            assert!(gap < 1e-6, "{name} seed {seed}: objective gap {gap:e}");
            assert!(
                qp.violation(&s.x) < 1e-7,
                "{name} seed {seed}: violation {:e}",
                qp.violation(&s.x)
            );
            // An interior-point method meets the rule above, but near degenerate
            // rows (active with a zero multiplier) its x is only ~√tolerance exact.
            let dx = (&s.x - &x_star).nan_amax();
            assert!(
                dx < 1e-4,
                "{name} seed {seed}: |x − x*| = {dx:e} ({:?})",
                s.status
            );
            // The active-set method is exact to rounding (condition numbers here
            // reach ~1e4): it is the reference the others are measured against.
            if name == "dense" {
                assert!(dx < 1e-9, "dense seed {seed}: |x − x*| = {dx:e}");
            }
            worst_dx = nan_max(worst_dx, dx);
        }
        eprintln!("{name}: worst |x − x*| over 200 QPs = {worst_dx:.2e}");
    }
}

#[test]
fn infeasible_and_unbounded_problems_are_typed_errors_carrying_the_problem() {
    for backend in Backend::built() {
        let name = backend.name();
        let mut solver = backend.solver().unwrap();
        // x ≥ 1 and x ≤ −1.
        let infeasible = QpProblem::new(
            DMatrix::identity(1, 1),
            DVector::zeros(1),
            DMatrix::from_row_slice(2, 1, &[1.0, 1.0]),
            DVector::from_vec(vec![1.0, f64::NEG_INFINITY]),
            DVector::from_vec(vec![f64::INFINITY, -1.0]),
        )
        .unwrap();
        match solver.solve(&infeasible) {
            Err(SolveError::Infeasible { problem, .. }) => assert_eq!(*problem, infeasible),
            other => panic!("{name}: expected Infeasible, got {other:?}"),
        }
        // min −x with P = 0 and no bound.
        let unbounded = QpProblem::new(
            DMatrix::zeros(1, 1),
            DVector::from_vec(vec![-1.0]),
            DMatrix::zeros(0, 1),
            DVector::zeros(0),
            DVector::zeros(0),
        )
        .unwrap();
        assert!(
            matches!(solver.solve(&unbounded), Err(SolveError::Unbounded { .. })),
            "{name}"
        );
    }
}

#[test]
fn an_unknown_backend_name_lists_the_known_ones() {
    let e = Backend::from_name("gurobi").unwrap_err().to_string();
    assert!(e.contains("clarabel"), "{e}");
    assert!("gurobi".parse::<Backend>().is_err());
}

#[test]
fn a_backend_parses_from_and_prints_its_name() {
    for b in Backend::ALL {
        assert_eq!(b.to_string(), b.name());
        assert_eq!(b.name().parse::<Backend>().unwrap(), b);
    }
    assert_eq!(Backend::default(), Backend::Dense);
}

#[test]
fn a_backend_reused_across_ticks_of_one_size_answers_like_a_fresh_one() {
    // Consecutive control ticks: the same structure with drifting numbers.
    for backend in Backend::built() {
        let name = backend.name();
        let mut warm = backend.solver().unwrap();
        for tick in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + tick % 3);
            let (qp, x_star) = known_qp(&mut rng, 12, 20);
            let s = warm.solve(&qp).unwrap();
            let dx = (&s.x - &x_star).nan_amax();
            assert!(dx < 1e-4, "{name} tick {tick}: |x − x*| = {dx:e}");
            let fresh = backend.solver().unwrap().solve(&qp).unwrap();
            let gap = objective_gap(s.objective, fresh.objective);
            assert!(
                gap < 1e-6,
                "{name} tick {tick}: warm and fresh differ by {gap:e}"
            );
        }
    }
}

#[test]
fn a_problem_without_variables_is_answered_by_every_backend_without_calling_it() {
    // Clarabel panicked on these (index out of bounds) before the guard.
    let empty = |l: f64, u: f64| {
        QpProblem::new(
            DMatrix::zeros(0, 0),
            DVector::zeros(0),
            DMatrix::zeros(1, 0),
            DVector::from_element(1, l),
            DVector::from_element(1, u),
        )
        .unwrap()
    };
    for backend in Backend::built() {
        let mut solver = backend.solver().unwrap();
        let s = solver.solve(&empty(-1.0, 1.0)).unwrap();
        assert_eq!((s.x.len(), s.objective), (0, 0.0), "{}", backend.name());
        assert!(matches!(
            solver.solve(&empty(1.0, 2.0)),
            Err(SolveError::Infeasible { .. })
        ));
    }
}

/// A backend that panics on its first solve of the process and solves after.
struct Flaky;
static PANICKED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
impl QpSolver for Flaky {
    fn name(&self) -> &'static str {
        "flaky"
    }
    fn solve(&mut self, qp: &QpProblem) -> Result<qpstack_core::QpSolution, SolveError> {
        if !PANICKED.swap(true, std::sync::atomic::Ordering::SeqCst) {
            panic!("a bug in a dependency");
        }
        qpstack_solvers::dense::Dense::default().solve(qp)
    }
}

#[test]
fn a_panic_inside_a_backend_is_a_solve_error_and_the_next_solve_works() {
    let mut solver = qpstack_solvers::guard::Guarded::new(|| Box::new(Flaky));
    let qp = QpProblem::new(
        DMatrix::identity(2, 2),
        DVector::from_row_slice(&[1.0, -1.0]),
        DMatrix::zeros(0, 2),
        DVector::zeros(0),
        DVector::zeros(0),
    )
    .unwrap();
    let err = solver.solve(&qp).unwrap_err();
    match &err {
        SolveError::Failed { reason, .. } => {
            assert!(
                reason.contains("panicked: a bug in a dependency"),
                "{reason}"
            )
        }
        other => panic!("{other}"),
    }
    let s = solver.solve(&qp).unwrap();
    assert!((s.x - DVector::from_row_slice(&[-1.0, 1.0])).nan_amax() < 1e-12);
}

#[cfg(feature = "clarabel")]
#[test]
fn clarabel_keeps_a_solver_per_shape_and_answers_like_a_fresh_one() {
    use qpstack_solvers::clarabel::Clarabel;
    // Two shapes in turn (a stage's two levels), and a P whose (0, 1)
    // entry is zero on the first ticks and not after (the kept pattern grows).
    let mut kept = Clarabel::default();
    for tick in 0..12 {
        let mut rng = ChaCha8Rng::seed_from_u64(2000 + tick % 4);
        let (mut qp, _) = known_qp(&mut rng, 6, 8);
        if tick < 6 {
            let (q, a, l, u) = (
                qp.q().clone(),
                qp.a().clone(),
                qp.l().clone(),
                qp.u().clone(),
            );
            // Still positive definite: the diagonal outweighs the entry taken out.
            let mut p = qp.p() + DMatrix::identity(6, 6) * 10.0;
            p[(0, 1)] = 0.0;
            p[(1, 0)] = 0.0;
            qp = QpProblem::new(p, q, a, l, u).unwrap();
        }
        let (other, _) = known_qp(&mut rng, 4, 5);
        for problem in [&qp, &other] {
            // As close to the exact answer as a fresh set-up gets.
            let exact = Backend::Dense.solver().unwrap().solve(problem).unwrap().x;
            let off = |x: &DVector<f64>| (x - &exact).nan_amax();
            let (s, fresh) = (
                kept.solve(problem).unwrap(),
                Clarabel::default().solve(problem).unwrap(),
            );
            assert!(
                off(&s.x) <= (10.0 * off(&fresh.x)).max(1e-6),
                "tick {tick}: kept {:e}, fresh {:e} from the exact answer",
                off(&s.x),
                off(&fresh.x)
            );
        }
    }
    // One solver per shape was kept.
    assert!(format!("{kept:?}").contains("kept: 2"), "{kept:?}");
}
