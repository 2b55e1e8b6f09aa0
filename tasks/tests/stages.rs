//! Stages and stacks solved with every built backend, checked against closed
//! forms and KKT systems: hard and soft rows, priorities, known velocities,
//! failures.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod common;

use nalgebra::{DMatrix, DVector};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::jacobian::JointGroup;
use qpstack_core::numeric::NanAmax;
use qpstack_core::spatial::{Pose, Wrench};
use qpstack_core::{
    Constraint, Context, Frame, Inputs, Stack, Stage, StageError, Task, TaskError, Variables,
    World, DEFAULT_DAMPING,
};
use qpstack_robots::{PR2_GRIPPERS, PR2_TORSO};
use qpstack_solvers::Backend;
use qpstack_tasks::*;

fn clarabel() -> Box<dyn qpstack_core::QpSolver> {
    Backend::Clarabel.solver().unwrap()
}

fn group(w: &World, name: &str, range: std::ops::Range<usize>) -> JointGroup {
    let names: Vec<&str> = w.state.tree().variable_names()[range].to_vec();
    JointGroup::new(w.state.tree(), name, &names).unwrap()
}

fn link(w: &World, name: &str) -> qpstack_core::LinkId {
    w.state.tree().link(name).unwrap()
}

fn reach(w: &World) -> FrameTracking {
    let target = Target::Trajectory(Trajectory::Fixed(Pose::from_xyz_rpy(
        [0.7, 0.3, 0.9],
        [0.0; 3],
    )));
    let root = w.state.tree().root();
    FrameTracking::new(
        Frame::link(link(w, PR2_GRIPPERS[0])),
        root,
        target,
        Part::Position,
    )
}

fn rule(relation: Relation, gain: f64, w: Option<f64>) -> ConstraintRule {
    ConstraintRule::new(relation, gain, 0.0, w).unwrap()
}

/// The rows `G` (over the stage columns) and right-hand side `b` of an equality task.
fn rows(task: &mut dyn Task, w: &World, cols: &[usize], gain: f64) -> (DMatrix<f64>, DVector<f64>) {
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: w,
        inputs: &inputs,
    };
    task.update(&ctx).unwrap();
    let mut v = DVector::zeros(task.dim());
    task.value(&ctx, &mut v).unwrap();
    let mut g = DMatrix::zeros(task.dim(), w.width());
    task.gradient(&ctx, &mut g).unwrap();
    (g.select_columns(cols), -v * gain)
}

fn solve_stage(stage: &mut Stage, w: &World, backend: Backend) -> qpstack_core::StageResult {
    let inputs = Inputs::at(0.0);
    stage
        .solve(
            &Context {
                world: w,
                inputs: &inputs,
            },
            &DVector::zeros(w.width()),
            backend.solver().unwrap().as_mut(),
        )
        .unwrap_or_else(|e| panic!("{}: {e}", backend.name()))
}

/// A stage of the left arm: `reach` (an equality at gain 2, hard or of
/// `weight`) and a regularisation of weight 1; and the arm's columns.
fn left_reach_stage(w: &World, weight: Option<f64>) -> (Stage, Vec<usize>) {
    let left = group(w, "left", 3..10);
    let cols = left.variables().to_vec();
    let mut stage = Stage::new("s", w, &[Variables::Joints(left)]).unwrap();
    stage
        .add_constraint(Constraint::new(
            "reach",
            Box::new(reach(w)),
            rule(Relation::Equal, 2.0, weight),
        ))
        .unwrap();
    stage.add_objective(Box::new(
        Regularisation::new("reg", cols.clone(), 1.0).unwrap(),
    ));
    (stage, cols)
}

#[test]
fn a_hard_equality_with_regularisation_gives_the_minimum_norm_solution() {
    for backend in Backend::built() {
        let w = common::pr2_world(2);
        let (mut stage, cols) = left_reach_stage(&w, None);
        let r = solve_stage(&mut stage, &w, backend);
        let (g, b) = rows(&mut reach(&w), &w, &cols, 2.0);
        let expected = g.transpose() * (&g * g.transpose()).try_inverse().unwrap() * b;
        assert!(
            (&r.velocities - &expected).nan_amax() < 1e-8,
            "{}",
            (&r.velocities - &expected).nan_amax()
        );
        assert!(r.tasks[0].active && r.tasks[0].score.is_none());
    }
}

#[test]
fn a_soft_equality_is_the_weighted_least_squares_it_should_be() {
    for backend in Backend::built() {
        let w = common::pr2_world(4);
        let left = group(&w, "left", 3..10);
        let cols = left.variables().to_vec();
        let (weight, lambda) = (50.0, 0.3);
        let mut stage = Stage::new("s", &w, &[Variables::Joints(left)]).unwrap();
        stage
            .add_constraint(Constraint::new(
                "reach",
                Box::new(reach(&w)),
                rule(Relation::Equal, 2.0, Some(weight)),
            ))
            .unwrap();
        stage.add_objective(Box::new(
            Regularisation::new("reg", cols.clone(), lambda).unwrap(),
        ));
        let r = solve_stage(&mut stage, &w, backend);
        // min w‖Gx − b‖² + ½λ‖x‖² + wλ_d²‖x‖² (the level's damping, its lightest
        // task's weight times λ_d²)  ⇒  (2w GᵀG + (λ + 2wλ_d²) I) x = 2w Gᵀb.
        let (g, b) = rows(&mut reach(&w), &w, &cols, 2.0);
        let diagonal = lambda + 2.0 * weight * DEFAULT_DAMPING;
        let lhs = g.transpose() * &g * (2.0 * weight) + DMatrix::identity(7, 7) * diagonal;
        let expected = lhs
            .lu()
            .solve(&(g.transpose() * &b * (2.0 * weight)))
            .unwrap();
        assert!((&r.velocities - &expected).nan_amax() < 1e-8);
        let slack = &b - &g * &expected;
        let report = &r.tasks[0];
        assert!((&report.slack - &slack).nan_amax() < 1e-8);
        assert!((report.score.unwrap() - weight * slack.norm()).abs() < 1e-7);
    }
}

#[test]
fn a_higher_priority_level_is_held_and_the_lower_one_optimised_in_its_nullspace() {
    for backend in Backend::built() {
        let w = common::pr2_world(6);
        let left = group(&w, "left", 3..10);
        let cols = left.variables().to_vec();
        // Level 1: a posture that pulls every joint, conflicting with the reach.
        let posture = || Posture::new(cols.clone(), vec![0.5; 7]).unwrap();
        let (ga, ba) = rows(&mut reach(&w), &w, &cols, 2.0);
        let (gb, bb) = rows(&mut posture(), &w, &cols, 1.0);
        let make = |levels: (usize, usize), damping: f64| {
            let mut stage = Stage::new("s", &w, &[Variables::Joints(left.clone())]).unwrap();
            stage.set_damping(damping).unwrap();
            stage
                .add_constraint(
                    Constraint::new(
                        "reach",
                        Box::new(reach(&w)),
                        rule(Relation::Equal, 2.0, Some(1.0)),
                    )
                    .at_level(levels.0),
                )
                .unwrap();
            stage
                .add_constraint(
                    Constraint::new(
                        "posture",
                        Box::new(posture()),
                        rule(Relation::Equal, 1.0, Some(1.0)),
                    )
                    .at_level(levels.1),
                )
                .unwrap();
            stage.add_objective(Box::new(
                Regularisation::new("reg", cols.clone(), 1e-3).unwrap(),
            ));
            stage
        };
        // Level 1 is the equality-constrained least squares, damped towards the
        // level-0 answer x₀ with weight 1 (the posture's): the KKT system of
        // min ‖G_b x − b_b‖² + ½λ‖x‖² + λ_d²‖x − x₀‖²  s.t.  G_a x = G_a x₀.
        let (lambda, n) = (1e-3, 7);
        let level_1 = |x0: &DVector<f64>, damping: f64| {
            let mut kkt = DMatrix::zeros(n + 3, n + 3);
            let diagonal = lambda + 2.0 * damping;
            kkt.view_mut((0, 0), (n, n))
                .copy_from(&(gb.transpose() * &gb * 2.0 + DMatrix::identity(n, n) * diagonal));
            kkt.view_mut((0, n), (n, 3)).copy_from(&ga.transpose());
            kkt.view_mut((n, 0), (3, n)).copy_from(&ga);
            let mut rhs = DVector::zeros(n + 3);
            rhs.rows_mut(0, n)
                .copy_from(&(gb.transpose() * &bb * 2.0 + x0 * (2.0 * damping)));
            rhs.rows_mut(n, 3).copy_from(&(&ga * x0));
            kkt.lu().solve(&rhs).unwrap().rows(0, n).into_owned()
        };
        // Exact levels (damping 0): the reach is met exactly and held.
        let exact = solve_stage(&mut make((0, 1), 0.0), &w, backend);
        assert_eq!(exact.solutions.len(), 2);
        assert!(
            exact.tasks[0].slack.nan_amax() < 1e-8,
            "level 0 kept: {}",
            exact.tasks[0].slack
        );
        // (any x₀ with G_a x₀ = b_a gives the same level-1 answer)
        let x0 = ga.transpose() * (&ga * ga.transpose()).lu().solve(&ba).unwrap();
        let expected = level_1(&x0, 0.0);
        let gap = (&exact.velocities - &expected).nan_amax();
        assert!(gap < 1e-6, "{gap}");
        // Damped levels: level 0 is the reach's damped least squares
        // x₀ = Gᵀ(GGᵀ + λ_d²)⁻¹b, which level 1 holds.
        let damped = solve_stage(&mut make((0, 1), DEFAULT_DAMPING), &w, backend);
        let x0 = ga.transpose()
            * (&ga * ga.transpose() + DMatrix::identity(3, 3) * DEFAULT_DAMPING)
                .lu()
                .solve(&ba)
                .unwrap();
        let held = &ba - &ga * &x0;
        assert!(
            (&damped.tasks[0].slack - &held).nan_amax() < 1e-8,
            "level 0 held"
        );
        let gap = (&damped.velocities - &level_1(&x0, DEFAULT_DAMPING)).nan_amax();
        assert!(gap < 1e-6, "{gap}");
        // On one level the two trade off: the reach is no longer met exactly.
        let flat = solve_stage(&mut make((0, 0), 0.0), &w, backend);
        assert_eq!(flat.solutions.len(), 1);
        assert!(flat.tasks[0].slack.nan_amax() > 1e-3);
    }
}

#[test]
fn a_soft_inequality_reports_its_slack_score_and_activity() {
    for backend in Backend::built() {
        let w = common::pr2_world(1);
        let left = group(&w, "left", 3..10);
        let cols = left.variables().to_vec();
        let torso = link(&w, PR2_TORSO);
        let e1 = Frame::link(link(&w, PR2_GRIPPERS[0]));
        let z = w.pose(&e1, torso).unwrap().translation.z;
        let mut stage = Stage::new("s", &w, &[Variables::Joints(left)]).unwrap();
        // Hard: stay where you are (all 7 joints still) — so the height limit below cannot be met.
        stage
            .add_constraint(Constraint::new(
                "hold",
                Box::new(
                    Posture::new(
                        cols.clone(),
                        w.positions().select_rows(&cols).iter().copied().collect(),
                    )
                    .unwrap(),
                ),
                rule(Relation::Equal, 0.0, None),
            ))
            .unwrap();
        let height = ConstraintRule::new(Relation::AtMost, 1.0, 0.0, Some(20.0)).unwrap();
        stage
            .add_constraint(Constraint::new(
                "height",
                Box::new(Height::new(e1, torso, z - 0.1).unwrap()),
                height,
            ))
            .unwrap();
        stage.add_objective(Box::new(Regularisation::new("reg", cols, 1.0).unwrap()));
        let r = solve_stage(&mut stage, &w, backend);
        let h = r.task("height").unwrap();
        // Row: ż + ν ≤ −1·(z − (z − 0.1)) = −0.1 with ż = 0, so ν = −0.1.
        assert!((h.slack[0] + 0.1).abs() < 1e-7, "{}", h.slack);
        assert!((h.score.unwrap() - 20.0 * 0.1).abs() < 1e-6);
        assert!((h.residual - 0.1).abs() < 1e-12 && h.active);
        assert!(r.velocities.nan_amax() < 1e-8);
    }
}

#[test]
fn a_later_stage_follows_what_an_earlier_one_solved() {
    for backend in Backend::built() {
        // Algorithm 1 in small: stage 1 moves base + VKC under (7); stage 2 moves
        // the arms so both grippers follow J_tv χ̇ (8), rigid-body consistent.
        let w = common::pr2_world(7);
        let (root, torso) = (w.state.tree().root(), link(&w, PR2_TORSO));
        let (e1, e2) = (link(&w, PR2_GRIPPERS[0]), link(&w, PR2_GRIPPERS[1]));
        let base = group(&w, "base", 0..3);
        let arms = group(&w, "arms", 3..17);
        let vkc_cols: Vec<usize> = (17..23).collect();
        let vkc = w.chain_id("vkc").unwrap();
        let mut s1 = Stage::new(
            "vkc",
            &w,
            &[Variables::Joints(base.clone()), Variables::Chain(vkc)],
        )
        .unwrap();
        let adm = Admittance::new(Frame::VirtualTip { chain: vkc }, root, [20.0; 6]).unwrap();
        s1.add_constraint(Constraint::new(
            "admittance",
            Box::new(adm),
            rule(Relation::Equal, 0.0, None),
        ))
        .unwrap();
        let mut all = base.variables().to_vec();
        all.extend(&vkc_cols);
        s1.add_objective(Box::new(Regularisation::new("reg", all, 1.0).unwrap()));
        let mut s2 = Stage::new("arms", &w, &[Variables::Joints(arms.clone())]).unwrap();
        // Exact levels, so that (8) holds to the solver's accuracy, not to the damping's.
        s2.set_damping(0.0).unwrap();
        for (name, e) in [("coord left", e1), ("coord right", e2)] {
            s2.add_constraint(Constraint::new(
                name,
                Box::new(coordination(&w, e, vkc).unwrap()),
                rule(Relation::Equal, 0.0, Some(1e6)),
            ))
            .unwrap();
        }
        s2.add_objective(Box::new(
            Regularisation::new("reg", arms.variables().to_vec(), 1e-4).unwrap(),
        ));
        let mut stack = Stack::new();
        stack.push(s1, backend.solver().unwrap());
        stack.push(s2, backend.solver().unwrap());
        let inputs = Inputs {
            time: 0.0,
            wrench: Wrench::from_row_slice(&[2.0, 1.0, -1.0, 0.3, 0.2, -0.4]),
        };
        let r = stack
            .solve(&Context {
                world: &w,
                inputs: &inputs,
            })
            .unwrap();
        let v = &r.velocities;
        assert!(
            v.rows(17, 6).nan_amax() > 1e-3,
            "the VKC moves: {}",
            v.rows(17, 6)
        );
        assert_eq!(r.disagreement, None, "no variable is solved twice");
        // Both carried F_v points move with the VKC tip: J_A v = J_tip v, 6 rows each.
        let tip = w
            .jacobian(&Frame::VirtualTip { chain: vkc }, torso)
            .unwrap()
            * v;
        for f in carried_midpoints(&w, e1, e2) {
            let carried = w.jacobian(&f, torso).unwrap() * v;
            assert!((carried - tip).nan_amax() < 1e-6, "coordination (8) holds");
        }
        // And the VKC tip moves with the admittance twist in the world frame.
        let tip_world = w.jacobian(&Frame::VirtualTip { chain: vkc }, root).unwrap() * v;
        let g = w.pose(&Frame::VirtualTip { chain: vkc }, root).unwrap();
        let body = inputs.wrench / 20.0;
        let expected_v = g.rotation * body.fixed_rows::<3>(0);
        assert!((tip_world.fixed_rows::<3>(0) - expected_v).nan_amax() < 1e-6);
    }
}

#[test]
fn two_stages_solving_the_same_joints_are_averaged_and_their_disagreement_reported() {
    for backend in Backend::built() {
        let w = common::pr2_world(3);
        let base = group(&w, "base", 0..3);
        let bcols = base.variables().to_vec();
        let root = w.state.tree().root();
        let mut stages = Vec::new();
        for (i, x) in [(0, 0.5), (1, -0.5)] {
            let mut s =
                Stage::new(&format!("s{i}"), &w, &[Variables::Joints(base.clone())]).unwrap();
            let target = Target::Trajectory(Trajectory::Fixed(Pose::from_xyz_rpy(
                [x, 0.0, 0.0],
                [0.0; 3],
            )));
            let t = FrameTracking::new(
                Frame::link(link(&w, "base_link")),
                root,
                target,
                Part::Position,
            );
            s.add_constraint(Constraint::new(
                "go",
                Box::new(t),
                rule(Relation::Equal, 1.0, Some(1.0)),
            ))
            .unwrap();
            s.add_objective(Box::new(
                Regularisation::new("reg", bcols.clone(), 1e-6).unwrap(),
            ));
            stages.push(s);
        }
        let mut stack = Stack::new();
        for s in stages {
            stack.push(s, backend.solver().unwrap());
        }
        let inputs = Inputs::at(0.0);
        let r = stack
            .solve(&Context {
                world: &w,
                inputs: &inputs,
            })
            .unwrap();
        let (a, b) = (&r.stages[0].velocities, &r.stages[1].velocities);
        assert!(((a + b) * 0.5 - r.velocities.select_rows(&bcols)).nan_amax() < 1e-12);
        let d = r.disagreement.unwrap();
        assert!((d - (a - b).norm()).abs() < 1e-12 && d > 0.5);
    }
}

#[test]
fn contradictory_hard_rows_fail_with_the_qp_attached() {
    let w = common::pr2_world(0);
    let base = group(&w, "base", 0..1);
    let mut s = Stage::new("s", &w, &[Variables::Joints(base)]).unwrap();
    for x in [1.0, -1.0] {
        let p = Posture::new(vec![0], vec![w.positions()[0] - x]).unwrap();
        s.add_constraint(Constraint::new(
            &format!("to {x}"),
            Box::new(p),
            rule(Relation::Equal, 1.0, None),
        ))
        .unwrap();
    }
    let inputs = Inputs::at(0.0);
    let err = s
        .solve(
            &Context {
                world: &w,
                inputs: &inputs,
            },
            &DVector::zeros(w.width()),
            clarabel().as_mut(),
        )
        .unwrap_err();
    match err {
        StageError::Solve { source, .. } => match source {
            qpstack_core::SolveError::Infeasible { problem, .. } => assert_eq!(problem.n(), 1),
            other => panic!("expected infeasible, got {other}"),
        },
        other => panic!("expected a solve error, got {other}"),
    }
}

/// A task that returns NaN: the stage must refuse it.
struct Broken;
impl Task for Broken {
    fn dim(&self) -> usize {
        1
    }
    fn value(&self, _: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = f64::NAN;
        Ok(())
    }
    fn gradient(&self, _: &Context, _: &mut DMatrix<f64>) -> Result<(), TaskError> {
        Ok(())
    }
}

#[test]
fn bad_layouts_and_nan_tasks_are_errors() {
    let w = common::pr2_world(0);
    let base = group(&w, "base", 0..3);
    assert!(matches!(
        Stage::new(
            "s",
            &w,
            &[
                Variables::Joints(base.clone()),
                Variables::Joints(base.clone())
            ]
        ),
        Err(StageError::Layout { .. })
    ));
    assert!(matches!(
        Stage::new("s", &w, &[]),
        Err(StageError::Layout { .. })
    ));
    let mut s = Stage::new("s", &w, &[Variables::Joints(base)]).unwrap();
    s.add_constraint(Constraint::new(
        "to -1",
        Box::new(Broken),
        rule(Relation::Equal, 1.0, None),
    ))
    .unwrap();
    let inputs = Inputs::at(0.0);
    let err = s
        .solve(
            &Context {
                world: &w,
                inputs: &inputs,
            },
            &DVector::zeros(w.width()),
            clarabel().as_mut(),
        )
        .unwrap_err();
    assert!(
        matches!(err, StageError::NonFinite { what: "value", .. }),
        "{err}"
    );
}

/// A task whose gradient is finite but too large to square.
struct Huge;

impl Task for Huge {
    fn dim(&self) -> usize {
        1
    }
    fn value(&self, _: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = 1.0;
        Ok(())
    }
    fn gradient(&self, _: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        out[(0, 1)] = 1e300;
        Ok(())
    }
}

#[test]
fn a_gradient_too_large_to_square_names_its_task() {
    // It made the level's P infinite: "P[0] is inf", naming nothing.
    let w = common::pr2_world(0);
    let base = group(&w, "base", 0..3);
    let mut s = Stage::new("s", &w, &[Variables::Joints(base)]).unwrap();
    s.add_constraint(Constraint::new(
        "huge",
        Box::new(Huge),
        rule(Relation::Equal, 1.0, Some(1.0)),
    ))
    .unwrap();
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    let err = s
        .solve(&ctx, &DVector::zeros(w.width()), clarabel().as_mut())
        .unwrap_err();
    assert!(
        matches!(&err, StageError::TooLarge { task, what: "gradient", value, .. }
            if task == "huge" && *value == 1e300),
        "{err}"
    );
    assert!(err.to_string().contains("would overflow"), "{err}");
}

#[test]
fn a_second_task_of_the_same_name_is_refused() {
    let w = common::pr2_world(0);
    let base = group(&w, "base", 0..3);
    let mut s = Stage::new("s", &w, &[Variables::Joints(base)]).unwrap();
    let posture = || Box::new(Posture::new(vec![0], vec![0.0]).unwrap());
    let r = || rule(Relation::Equal, 1.0, None);
    s.add_constraint(Constraint::new("p", posture(), r()))
        .unwrap();
    assert!(matches!(
        s.add_constraint(Constraint::new("p", posture(), r())),
        Err(StageError::Layout { .. })
    ));
    assert_eq!(s.constraint_index("p").unwrap(), 0);
    assert!(matches!(
        s.constraint_index("q"),
        Err(StageError::NoTask { .. })
    ));
}

/// A backend that solves exactly but says it only almost did.
struct AlmostSolving(Box<dyn qpstack_core::QpSolver>);

impl qpstack_core::QpSolver for AlmostSolving {
    fn name(&self) -> &'static str {
        "almost"
    }

    fn solve(
        &mut self,
        qp: &qpstack_core::QpProblem,
    ) -> Result<qpstack_core::QpSolution, qpstack_core::SolveError> {
        let mut s = self.0.solve(qp)?;
        s.status = qpstack_core::QpStatus::AlmostSolved;
        Ok(s)
    }
}

#[test]
fn a_level_a_backend_only_almost_solved_is_reported_as_degraded() {
    let w = common::pr2_world(2);
    let (mut stage, _) = left_reach_stage(&w, Some(1.0));
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    let known = DVector::zeros(w.width());
    let exact = stage.solve(&ctx, &known, clarabel().as_mut()).unwrap();
    assert!(exact.degraded.is_none(), "{:?}", exact.degraded);
    let mut almost = AlmostSolving(clarabel());
    let r = stage.solve(&ctx, &known, &mut almost).unwrap();
    let why = r.degraded.expect("an almost-solved level is degraded");
    assert!(why.contains("level 0") && why.contains("almost"), "{why}");
    // The answer is still sent: the same as the exact one.
    assert!((&r.velocities - &exact.velocities).nan_amax() < 1e-12);
}

#[test]
fn a_name_with_a_slash_or_a_control_character_is_refused() {
    let w = common::pr2_world(1);
    let left = group(&w, "left", 3..10);
    assert!(Stage::new("a/b", &w, &[Variables::Joints(left.clone())]).is_err());
    assert!(Stage::new("", &w, &[Variables::Joints(left.clone())]).is_err());
    let mut stage = Stage::new("a", &w, &[Variables::Joints(left)]).unwrap();
    for name in ["b/c", "b\nc", ""] {
        let err = stage
            .add_constraint(Constraint::new(
                name,
                Box::new(reach(&w)),
                rule(Relation::Equal, 1.0, None),
            ))
            .unwrap_err();
        assert!(matches!(err, StageError::Layout { .. }), "{name:?}: {err}");
    }
    assert!(stage
        .add_constraint(Constraint::new(
            "b.c",
            Box::new(reach(&w)),
            rule(Relation::Equal, 1.0, None)
        ))
        .is_ok());
}
