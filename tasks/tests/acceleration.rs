//! Acceleration limits on a stage (hard bounds around the previous command)
//! and the braking-consistent position damper, on a one-joint arm solved in
//! closed loop by the dense backend.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{DVector, Vector3};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::jacobian::JointGroup;
use qpstack_core::numeric::nan_max;
use qpstack_core::tree::{JointKind, JointLimits, JointSpec, KinematicTree};
use qpstack_core::{
    Constraint, Context, Inputs, KinematicState, Pose, Stage, Task, Variables, World,
};
use qpstack_solvers::Backend;
use qpstack_tasks::{PositionLimits, Posture};
use std::sync::Arc;

/// One revolute joint, limits ±1 rad, 2 rad/s, started at `q0`.
fn world(q0: f64) -> World {
    let links = ["base".to_string(), "tip".to_string()];
    let mut j = JointSpec::new(
        "j",
        JointKind::Revolute,
        "base",
        "tip",
        Pose::identity(),
        Vector3::z(),
    );
    j.limits = JointLimits::new(-1.0, 1.0, 2.0);
    let tree = Arc::new(KinematicTree::new(&links, vec![j]).unwrap());
    World::new(KinematicState::new(tree, &[q0]).unwrap(), vec![]).unwrap()
}

/// A stage over the joint: hard position dampers (gain `k`, margin 0.05)
/// and a soft pull towards `goal`, acceleration `a` at period `dt`.
fn stage(w: &World, k: f64, goal: f64, a: f64, dt: f64) -> Stage {
    let group = JointGroup::all(w.state.tree());
    let mut s = Stage::new("arm", w, &[Variables::Joints(group)]).unwrap();
    s.limit_velocities(w, 1.0);
    s.limit_accelerations(&[a], dt).unwrap();
    let limits = PositionLimits::new(w, &[0], false);
    let hard = ConstraintRule::new(Relation::AtMost, k, 0.05, None).unwrap();
    s.add_constraint(Constraint::new("limits", Box::new(limits), hard))
        .unwrap();
    let pull = ConstraintRule::new(Relation::Equal, 10.0, 0.0, Some(1.0)).unwrap();
    let posture = Posture::new(vec![0], vec![goal]).unwrap();
    s.add_constraint(Constraint::new("pull", Box::new(posture), pull))
        .unwrap();
    s
}

/// Runs `ticks` ticks: the positions and the commands sent.
fn simulate(mut w: World, mut s: Stage, dt: f64, ticks: usize) -> (Vec<f64>, Vec<f64>) {
    let mut solver = Backend::Dense.solver().unwrap();
    let (mut q, mut v) = (Vec::new(), Vec::new());
    let mut previous: Option<DVector<f64>> = None;
    for k in 0..ticks {
        let inputs = Inputs::at(k as f64 * dt);
        s.set_previous_command(previous.as_ref());
        let known = DVector::zeros(w.width());
        let ctx = Context {
            world: &w,
            inputs: &inputs,
        };
        let r = s
            .solve(&ctx, &known, solver.as_mut())
            .unwrap_or_else(|e| panic!("tick {k} (q = {:?}): {e}", q.last()));
        let cmd = r.velocities[0];
        let x = w.state.q()[0] + cmd * dt;
        w.state.update(&[x]).unwrap();
        q.push(x);
        v.push(cmd);
        previous = Some(DVector::from_element(1, cmd));
    }
    (q, v)
}

fn max_change(v: &[f64]) -> f64 {
    let first = v.first().map_or(0.0, |x| x.abs()); // from rest
    v.windows(2)
        .map(|p| (p[1] - p[0]).abs())
        .fold(first, nan_max)
}

#[test]
fn the_command_changes_by_at_most_a_dt_and_the_joint_stops_before_its_limit() {
    let (a, dt) = (4.0, 0.01);
    // A goal beyond the upper limit: the joint speeds up, then must brake.
    let w = world(-0.8);
    let s = stage(&w, 20.0, 2.0, a, dt);
    let (q, v) = simulate(w, s, dt, 300);
    let change = max_change(&v);
    assert!(change <= a * dt + 1e-9, "largest change {change}");
    let top = q.iter().fold(f64::NEG_INFINITY, |m, x| nan_max(m, *x));
    // Stopped at the margin (0.95): the discrete-time braking bound never
    // lets it pass (the continuous √(2aD) would overshoot by about v Δt / 2).
    assert!(top <= 0.95 + 1e-9, "reached {top}");
    assert!(top > 0.9, "it got there: {top}");
    assert!(v.iter().all(|x| x.abs() <= 2.0 + 1e-9));
}

#[test]
fn without_acceleration_limits_the_same_stage_stops_the_joint_in_one_tick() {
    // The plain damper (k = 20) allows 20·D rad/s near the limit, far more
    // than a joint limited to 4 rad/s² can brake from: the braking bound is
    // what bound the run above.
    let dt = 0.01;
    let w = world(-0.8);
    let s = stage(&w, 20.0, 2.0, f64::INFINITY, dt);
    let (_, v) = simulate(w, s, dt, 300);
    assert!(max_change(&v) > 1.0, "{}", max_change(&v));
}

#[test]
fn a_joint_started_outside_its_limit_is_driven_back_without_an_infeasible_tick() {
    let (a, dt) = (2.0, 0.01);
    // 0.3 rad past the upper margin, the damper (k = 5) asks for −1.5 rad/s
    // at once: unreachable from rest, so it is relaxed to −a dt each tick.
    let w = world(1.25);
    let s = stage(&w, 5.0, 0.0, a, dt);
    let (q, v) = simulate(w, s, dt, 400);
    assert!(max_change(&v) <= a * dt + 1e-9);
    assert!(v[0] < 0.0 && v[0] >= -a * dt - 1e-12, "first {}", v[0]);
    let last = *q.last().unwrap();
    assert!((-0.95..=0.95).contains(&last), "back inside: {last}");
}

#[test]
fn the_bounds_intersect_velocity_and_acceleration_and_bad_limits_are_refused() {
    let w = world(0.0);
    let group = JointGroup::all(w.state.tree());
    let mut s = Stage::new("arm", &w, &[Variables::Joints(group)]).unwrap();
    s.limit_velocities(&w, 1.0);
    assert!(s.limit_accelerations(&[-1.0], 0.01).is_err());
    // 0 is refused here as a spec refuses it (it would freeze the velocity).
    assert!(s.limit_accelerations(&[0.0], 0.01).is_err());
    assert!(s.limit_accelerations(&[f64::INFINITY], 0.01).is_ok());
    assert!(s.limit_accelerations(&[f64::NAN], 0.01).is_err());
    assert!(s.limit_accelerations(&[1.0, 2.0], 0.01).is_err());
    assert!(s.limit_accelerations(&[1.0], 0.0).is_err());
    assert!(s.acceleration_limits().is_none());
    s.limit_accelerations(&[10.0], 0.01).unwrap();
    assert_eq!(s.acceleration_limits().unwrap().0, &[10.0]);
    let posture = Posture::new(vec![0], vec![0.5]).unwrap();
    let rule = ConstraintRule::new(Relation::Equal, 1.0, 0.0, Some(1.0)).unwrap();
    s.add_constraint(Constraint::new("p", Box::new(posture), rule))
        .unwrap();
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    let known = DVector::zeros(1);
    s.set_previous_command(Some(&DVector::from_element(1, 1.95)));
    let (lo, hi) = s.build(&ctx, &known).unwrap().bounds[0];
    assert!((lo - 1.85).abs() < 1e-12 && hi == 2.0, "{lo} {hi}");
    s.set_previous_command(None);
    assert_eq!(s.build(&ctx, &known).unwrap().bounds, vec![(-0.1, 0.1)]);
}

#[test]
fn position_limit_rows_name_their_variable_as_the_gradient_does() {
    let w = world(0.3);
    let limits = PositionLimits::new(&w, &[0], true);
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    let mut g = nalgebra::DMatrix::zeros(limits.dim(), w.width());
    limits.gradient(&ctx, &mut g).unwrap();
    for r in 0..limits.dim() {
        let (col, sign) = limits.limit_row(r).unwrap();
        assert_eq!(g[(r, col)], sign);
        assert_eq!(g.row(r).iter().filter(|x| **x != 0.0).count(), 1);
    }
    assert_eq!(limits.limit_row(limits.dim()), None);
}
