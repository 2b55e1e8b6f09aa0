//! The controller API as a real robot would use it, and its safe outcomes:
//! bad sensor values, an unreachable target and a failing solver.

use crate::{load, scratch_dir};
use nalgebra::Vector6;
use qpstack_core::numeric::nan_max;
use qpstack_specs::controller::{Controller, ControllerError};
use qpstack_specs::load::load_spec;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions};

#[test]
fn bad_sensor_values_are_errors_and_the_command_is_to_stop() {
    let spec = load("pr2_vkc", &[]);
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let q = c.initial_positions();
    let h = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut nan_q = q.clone();
    nan_q[5] = f64::NAN;
    assert!(matches!(
        c.step(nan_q.as_slice(), 0.0, Some(&h)),
        Err(ControllerError::Positions(_))
    ));
    assert!(matches!(
        c.step(&q.as_slice()[..3], 0.0, Some(&h)),
        Err(ControllerError::Positions(_))
    ));
    let nan_h = Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert!(matches!(
        c.step(q.as_slice(), 0.0, Some(&nan_h)),
        Err(ControllerError::Wrench)
    ));
    assert!(c.stop_command().iter().all(|v| *v == 0.0) && c.stop_command().len() == q.len());
    // After refusing bad input the controller works on.
    let tick = c.step(q.as_slice(), 0.0, Some(&h)).unwrap();
    assert!(tick.joint_velocities().norm() > 0.0);
    assert!(
        matches!(
            c.step(q.as_slice(), 0.0, Some(&h)),
            Err(ControllerError::Time { .. })
        ),
        "time must advance"
    );
    assert!(c.step(q.as_slice(), 0.005, Some(&h)).is_ok());
}

#[test]
fn an_unreachable_target_is_followed_as_far_as_it_goes_within_the_limits() {
    let path = format!(
        "{}/specs/track_moving_target.ron",
        env!("CARGO_MANIFEST_DIR")
    );
    let set = vec![
        "stages.arm.tasks.track.kind.target.position=[5,0,1]".to_string(),
        "stages.arm.tasks.track.kind.target.velocity=[0,0,0,0,0,0]".to_string(),
        "stages.arm.tasks.joint_limits_guard=1".to_string(),
    ];
    // A path to a field that does not exist is refused…
    assert!(load_spec(path.as_ref(), &set).is_err());
    // …and the real one runs: the arm reaches towards the target, stays in its limits, never fails.
    let loaded = load_spec(path.as_ref(), &set[..2]).unwrap();
    let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(out.summary.failed_ticks, 0);
    assert_eq!(out.summary.joint_limit_violations, 0);
    let value = out.series.column("arm/track/value").unwrap();
    assert!(
        value.last().unwrap() < &value[0] && *value.last().unwrap() > 3.0,
        "closer, never there"
    );
    assert!(
        out.series
            .column("arm/track/score")
            .unwrap()
            .last()
            .unwrap()
            > &1.0,
        "the slack says so"
    );
}

#[test]
fn a_failing_solver_stops_the_robot_and_the_run_says_so() {
    // A hard tracking equality the velocity bounds cannot meet: every solve is infeasible.
    let (path, set) = crate::failing();
    let loaded = load_spec(path.as_ref(), &set).unwrap();
    let dir = scratch_dir("failing-solver");
    let out = run(
        &loaded,
        &Registry::new(),
        &RunOptions {
            out: Some(&dir),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert_eq!(out.summary.failed_ticks, 20);
    assert!(
        out.summary
            .first_failure
            .as_ref()
            .unwrap()
            .contains("infeasible"),
        "{:?}",
        out.summary.first_failure
    );
    let dq = out.series.column("failed").unwrap();
    assert!(dq.iter().all(|f| *f == 1.0));
    // The robot did not move, and the failing QP was dumped for solve-qp.
    let margin = out.series.column("joint_limit_margin").unwrap();
    assert!(margin.iter().all(|m| *m == margin[0]));
    // Fed back to solve-qp, the dump is the same infeasible problem.
    let dump = dir.join("failures/tick_0.json");
    let replayed = crate::qpstack(&["solve-qp", dump.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&replayed.stderr);
    assert!(
        !replayed.success && said.contains("(status infeasible)"),
        "{said}"
    );
    assert!(dir.join("summary.json").exists());
}

/// The UR5e's tool following a target that a program sets every tick, the
/// controller built from code: a world, a stage, a stack, no RON at all.
#[test]
fn a_controller_built_from_code_follows_a_target_set_between_ticks() {
    use qpstack_core::constraint::{ConstraintRule, Relation};
    use qpstack_core::{Constraint, Frame, JointGroup, KinematicState, Stack, Stage, Twist};
    use qpstack_core::{Variables, World};
    use qpstack_solvers::Backend;
    use qpstack_tasks::{FrameTracking, Part, Regularisation, Target, Trajectory};
    use std::sync::Arc;

    let tree = Arc::new(qpstack_robots::ur5e().unwrap());
    let h = std::f64::consts::FRAC_PI_2;
    let q0 = [0.0, -h, h, -h, -h, 0.0];
    let world = World::new(KinematicState::new(tree.clone(), &q0).unwrap(), vec![]).unwrap();
    let arm = JointGroup::all(&tree);
    let mut stage = Stage::new("arm", &world, &[Variables::Joints(arm.clone())]).unwrap();
    stage.limit_velocities(&world, 1.0);
    stage.set_objective_level(1);
    let tool = Frame::link(tree.link("tool0").unwrap());
    let start = world.pose(&tool, tree.root()).unwrap();
    let target = Target::Trajectory(Trajectory::Fixed(start));
    let track = FrameTracking::new(tool, tree.root(), target, Part::Pose);
    let rule = ConstraintRule::new(Relation::Equal, 10.0, 0.0, Some(1e3)).unwrap();
    stage
        .add_constraint(Constraint::new("tool", Box::new(track), rule))
        .unwrap();
    let reg = Regularisation::new("regularisation", arm.variables().to_vec(), 1e-3).unwrap();
    stage.add_objective(Box::new(reg));
    let mut stack = Stack::new();
    stack.push(stage, Backend::Dense.solver().unwrap());
    let mut c = Controller::new(world, stack);
    let handle = c.target("tool").unwrap();
    assert_eq!(c.task_name(handle), "arm/tool");
    assert_eq!(c.target("arm/tool").unwrap(), handle);

    // A target sliding along y at 5 cm/s, set each tick with its twist.
    let (dt, speed) = (0.002, 0.05);
    let mut q = c.initial_positions();
    let mut worst_late: f64 = 0.0;
    for k in 0..1000 {
        let t = k as f64 * dt;
        let mut pose = start;
        pose.translation.y += speed * t;
        let twist = Twist::new(0.0, speed, 0.0, 0.0, 0.0, 0.0);
        c.set_target(handle, &pose, &twist).unwrap();
        let tick = c.step(q.as_slice(), t, None).unwrap();
        let report = tick.report(handle).unwrap();
        if t > 0.5 {
            worst_late = nan_max(worst_late, report.value.norm());
        }
        q += tick.joint_velocities() * dt;
    }
    assert!(worst_late < 1e-4, "tracking error {worst_late:.2e}");
    // The tool went where the targets went: 5 cm/s for 2 s.
    let tree = c.world().state.tree().clone();
    let s = KinematicState::new(tree.clone(), q.as_slice()).unwrap();
    let end = s.relative_pose(tree.root(), tree.link("tool0").unwrap());
    assert!((end.translation.y - start.translation.y - speed * 1.998).abs() < 1e-3);

    // Bad values are typed errors and leave the last good target in place.
    let mut nan = start;
    nan.translation.z = f64::NAN;
    let zero = Twist::zeros();
    assert!(matches!(
        c.set_target(handle, &nan, &zero),
        Err(ControllerError::Target { .. })
    ));
    let skew = qpstack_core::Pose::new(
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_diagonal_element(2.0)),
        start.translation,
    );
    let err = c.set_target(handle, &skew, &zero).unwrap_err().to_string();
    assert!(err.contains("arm/tool"), "{err}");
    assert!(matches!(
        c.target("tol"),
        Err(ControllerError::UnknownTask(m)) if m.contains("arm/tool")
    ));
}

#[test]
fn a_task_without_a_target_says_so_and_the_spec_s_names_find_their_tasks() {
    let spec = load("pr2_vkc", &[]);
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let h = c.target("closed_loop_translation").unwrap();
    assert_eq!(c.task_name(h), "arms/closed_loop_translation");
    let pose = qpstack_core::Pose::identity();
    let err = c
        .set_target(h, &pose, &qpstack_core::Twist::zeros())
        .unwrap_err();
    assert!(
        matches!(
            &err,
            ControllerError::Target {
                source: qpstack_core::TaskError::NoTarget,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn time_must_be_finite_and_go_forward_even_after_a_failed_solve() {
    let (path, set) = crate::failing();
    let spec = load_spec(path.as_ref(), &set).unwrap();
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let q = c.initial_positions();
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = c.step(q.as_slice(), t, None).unwrap_err();
        assert!(matches!(err, ControllerError::NonFiniteTime(_)), "{err}");
        assert!(err.to_string().contains("is not a finite number"), "{err}");
    }
    // Every solve of this spec fails: the tick at 1 s fails in its solve…
    let failed = c.step(q.as_slice(), 1.0, None).unwrap_err();
    assert!(matches!(failed, ControllerError::Stage(_)), "{failed}");
    // …and still counts: a tick before it is refused.
    let err = c.step(q.as_slice(), 0.5, None).unwrap_err();
    assert!(
        matches!(err, ControllerError::Time { time, previous } if time == 0.5 && previous == 1.0),
        "{err}"
    );
}
