//! Damped priority levels (`Stage::set_damping`) on every built backend,
//! against the closed form of damped least squares: a level near a
//! singularity is bounded and continuous, a level with a null space has one
//! answer, and `damping: 0` gives back the exact (and jumping) level.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod common;

use nalgebra::{DMatrix, DVector, Matrix2};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::{
    Constraint, Context, Inputs, Stage, StageResult, Task, TaskError, Variables, World,
    DEFAULT_DAMPING,
};
use qpstack_solvers::Backend;

/// `γ = G x_c − c` over two columns `cols` of the world, with `G` and `c`
/// given: a linear task whose gradient is whatever the test needs.
struct Linear {
    g: DMatrix<f64>,
    c: DVector<f64>,
    cols: [usize; 2],
}

impl Task for Linear {
    fn dim(&self) -> usize {
        self.g.nrows()
    }
    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let x = DVector::from_iterator(2, self.cols.iter().map(|&c| ctx.world.position(c)));
        out.copy_from(&(&self.g * x - &self.c));
        Ok(())
    }
    fn gradient(&self, _ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        out.fill(0.0);
        for (j, &c) in self.cols.iter().enumerate() {
            out.column_mut(c).copy_from(&self.g.column(j));
        }
        Ok(())
    }
}

/// The first two variables of the PR2 world (the base's x and y).
fn world() -> (World, [usize; 2]) {
    (common::pr2_world(3), [0, 1])
}

/// One stage over `cols` with the soft equality `γ = 0` (weight `w`, gain
/// `k`) and no velocity bounds, solved by `backend` at damping `lambda2`.
fn solve(
    w: &World,
    cols: [usize; 2],
    g: DMatrix<f64>,
    c: DVector<f64>,
    lambda2: f64,
    backend: Backend,
) -> StageResult {
    let names = w.state.tree().variable_names();
    let group = qpstack_core::jacobian::JointGroup::new(
        w.state.tree(),
        "two",
        &[names[cols[0]], names[cols[1]]],
    )
    .unwrap();
    let mut stage = Stage::new("s", w, &[Variables::Joints(group)]).unwrap();
    stage.set_damping(lambda2).unwrap();
    let rule = ConstraintRule::new(Relation::Equal, K, 0.0, Some(WEIGHT)).unwrap();
    let task = Linear { g, c, cols };
    stage
        .add_constraint(Constraint::new("task", Box::new(task), rule))
        .unwrap();
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: w,
        inputs: &inputs,
    };
    stage
        .solve(
            &ctx,
            &DVector::zeros(w.width()),
            backend.solver().unwrap().as_mut(),
        )
        .unwrap()
}

const K: f64 = 2.0;
const WEIGHT: f64 = 1e3;

/// The damped least-squares answer `(GᵀG + λ²I)⁻¹Gᵀb` for the rate `b = −k γ`.
fn damped_least_squares(g: &DMatrix<f64>, gamma: &DVector<f64>, lambda2: f64) -> DVector<f64> {
    let b = -gamma * K;
    let normal = g.transpose() * g + DMatrix::identity(2, 2) * lambda2;
    normal.lu().solve(&(g.transpose() * b)).unwrap()
}

/// `γ` at the world's state for `G`, `c`.
fn gamma(w: &World, cols: [usize; 2], g: &DMatrix<f64>, c: &DVector<f64>) -> DVector<f64> {
    let x = DVector::from_iterator(2, cols.iter().map(|&k| w.position(k)));
    g * x - c
}

fn near_singular(eps: f64) -> DMatrix<f64> {
    DMatrix::from_column_slice(2, 2, Matrix2::new(1.0, 0.0, 0.0, eps).as_slice())
}

#[test]
fn every_backend_gives_damped_least_squares_at_the_first_level() {
    let (w, cols) = world();
    let c = DVector::from_row_slice(&[0.3, -0.2]);
    for eps in [1.0, 0.3, 1e-2, 1e-4, 0.0, -1e-4] {
        let g = near_singular(eps);
        let expected = damped_least_squares(&g, &gamma(&w, cols, &g, &c), DEFAULT_DAMPING);
        for backend in Backend::built() {
            let x = solve(&w, cols, g.clone(), c.clone(), DEFAULT_DAMPING, backend).velocities;
            let gap = (&x - &expected).norm() / expected.norm();
            assert!(
                gap < 1e-7,
                "{}: ε = {eps}: {x} vs {expected} ({gap:e} relative)",
                backend.name()
            );
        }
    }
}

#[test]
fn a_damped_level_is_bounded_and_continuous_through_a_singularity() {
    let (w, cols) = world();
    let c = DVector::from_row_slice(&[0.3, -0.2]);
    let lambda = DEFAULT_DAMPING.sqrt();
    let weak = |eps: f64, lambda2: f64| {
        solve(
            &w,
            cols,
            near_singular(eps),
            c.clone(),
            lambda2,
            Backend::Dense,
        )
        .velocities[1]
    };
    // The rate asked along the weak direction: −k γ₂ with γ₂ = ε x₁ − c₂ ≈ 0.2.
    let asked = |eps: f64| (K * gamma(&w, cols, &near_singular(eps), &c)[1]).abs();
    for eps in [1e-1, 1e-2, 1e-3, 1e-5] {
        // Never faster than 1/(2λ) times the asked rate…
        let (plus, minus) = (weak(eps, DEFAULT_DAMPING), weak(-eps, DEFAULT_DAMPING));
        assert!(plus.abs() <= asked(eps) / (2.0 * lambda) * (1.0 + 1e-9));
        // …and continuous across ε = 0: ±ε give answers 2ε/λ²-close, not ±∞.
        let most = asked(eps).max(asked(-eps));
        assert!(
            (plus - minus).abs() <= 2.0 * eps / DEFAULT_DAMPING * most + 1e-12,
            "ε = {eps}: {plus} and {minus}"
        );
    }
    // The exact level follows 1/ε: at ε = ±1e-5 it asks for ±2·10⁴ rad/s.
    let (plus, minus) = (weak(1e-5, 0.0), weak(-1e-5, 0.0));
    assert!(plus * minus < 0.0 && plus.abs() > 1e4, "{plus}, {minus}");
}

#[test]
fn a_damped_level_with_a_null_space_has_one_answer_the_nearest_to_rest() {
    // One row over two variables: every x on a line is optimal for the exact
    // level; the damped one is the minimum-norm point Gᵀ(GGᵀ + λ²)⁻¹b.
    let (w, cols) = world();
    let g = DMatrix::from_row_slice(1, 2, &[0.6, 0.8]);
    let c = DVector::from_row_slice(&[0.25]);
    let b = -gamma(&w, cols, &g, &c) * K;
    let expected = g.transpose() * (&b / ((&g * g.transpose())[0] + DEFAULT_DAMPING));
    for backend in Backend::built() {
        let x = solve(&w, cols, g.clone(), c.clone(), DEFAULT_DAMPING, backend).velocities;
        assert!(
            (&x - &expected).norm() < 1e-8 * expected.norm(),
            "{}: {x} vs {expected}",
            backend.name()
        );
    }
}

#[test]
fn a_negative_or_non_finite_damping_is_refused() {
    let (w, cols) = world();
    let names = w.state.tree().variable_names();
    let group = qpstack_core::jacobian::JointGroup::new(
        w.state.tree(),
        "two",
        &[names[cols[0]], names[cols[1]]],
    )
    .unwrap();
    let mut stage = Stage::new("s", &w, &[Variables::Joints(group)]).unwrap();
    for bad in [-1e-6, f64::NAN, f64::INFINITY] {
        let e = stage.set_damping(bad).unwrap_err().to_string();
        assert!(e.contains("finite number ≥ 0"), "{e}");
    }
    assert_eq!(
        stage.damping(),
        DEFAULT_DAMPING,
        "a refused value changes nothing"
    );
}
