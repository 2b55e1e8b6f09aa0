//! Every library task's gradient and time derivative against finite
//! differences, on the PR2 with its VKC at seeded random configurations.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod common;

use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::fd::{check_task, numerical_jacobian, FdSettings};
use qpstack_core::jacobian::{JacobianKind, JointGroup};
use qpstack_core::numeric::NanAmax;
use qpstack_core::spatial::{Pose, Twist, Wrench};
use qpstack_core::{ChainId, Context, Frame, Inputs, Objective, Task, World};
use qpstack_robots::{PR2_GRIPPERS, PR2_TORSO};
use qpstack_tasks::*;

const SEEDS: u64 = 8;

fn settings() -> FdSettings {
    FdSettings {
        step: 1e-6,
        tolerance: 2e-6,
    }
}

fn inputs() -> Inputs {
    Inputs {
        time: 0.7,
        wrench: Wrench::from_row_slice(&[1.0, -2.0, 0.5, 0.3, -0.2, 0.1]),
    }
}

struct Names {
    root: qpstack_core::LinkId,
    torso: qpstack_core::LinkId,
    e1: qpstack_core::LinkId,
    e2: qpstack_core::LinkId,
    base: qpstack_core::LinkId,
}

fn names(w: &World) -> Names {
    let t = w.state.tree();
    Names {
        root: t.root(),
        torso: t.link(PR2_TORSO).unwrap(),
        e1: t.link(PR2_GRIPPERS[0]).unwrap(),
        e2: t.link(PR2_GRIPPERS[1]).unwrap(),
        base: t.link("base_link").unwrap(),
    }
}

fn vkc(w: &World) -> ChainId {
    w.chain_id("vkc").unwrap()
}

/// The library's tasks with their names, built at `w` (so grasp offsets
/// are taken there), then checked at a nearby state where their errors are
/// not zero. Tracking is checked against every kind of trajectory.
fn library(w: &World) -> Vec<(&'static str, Box<dyn Task>)> {
    let n = names(w);
    let [c1, c2] = carried_midpoints(w, n.e1, n.e2);
    let start = Pose::from_xyz_rpy([0.6, 0.2, 0.9], [0.1, -0.2, 0.3]);
    let moving = Trajectory::Constant {
        start,
        velocity: Twist::from_row_slice(&[0.1, -0.05, 0.02, 0.3, -0.1, 0.2]),
        from: 0.2,
    };
    let waypoint = |time, xyz, rpy| Waypoint {
        time,
        pose: Pose::from_xyz_rpy(xyz, rpy),
    };
    let points = vec![
        waypoint(0.0, [0.6, 0.2, 0.9], [0.1, -0.2, 0.3]),
        waypoint(0.5, [0.7, 0.1, 1.0], [0.3, 0.1, -0.2]),
        waypoint(1.5, [0.5, 0.3, 0.8], [-0.2, 0.4, 0.5]),
    ];
    let circle = Circle::new(
        Vector3::new(0.6, 0.1, 0.9),
        0.1,
        3.0,
        Vector3::new(0.2, 0.1, 1.0),
        Vector3::new(1.0, 0.0, 0.0),
        start.rotation,
    )
    .unwrap();
    let trajectories = [
        moving,
        Trajectory::Waypoints(Waypoints::new(points.clone(), Interpolation::Linear).unwrap()),
        Trajectory::Waypoints(Waypoints::new(points, Interpolation::Cubic).unwrap()),
        Trajectory::Circle(circle),
    ];
    let all: Vec<usize> = (0..w.width()).collect();
    let mut tasks: Vec<(&'static str, Box<dyn Task>)> = Vec::new();
    for trajectory in trajectories {
        for part in [Part::Pose, Part::Position, Part::Orientation] {
            let target = Target::Trajectory(trajectory.clone());
            let t = FrameTracking::new(Frame::link(n.e1), n.root, target, part);
            tasks.push(("track", Box::new(t)));
        }
    }
    let fixed = Trajectory::Fixed(Pose::from_xyz_rpy([0.5, 0.0, 0.1], [0.0, 0.4, 0.0]));
    tasks.push((
        "track offset frame",
        Box::new(FrameTracking::new(
            c2,
            n.torso,
            Target::Trajectory(fixed),
            Part::Pose,
        )),
    ));
    let d = [40.0, 40.0, 40.0, 8.0, 8.0, 8.0];
    let tip = Frame::VirtualTip { chain: vkc(w) };
    tasks.push((
        "admittance (7)",
        Box::new(Admittance::new(tip, n.root, d).unwrap()),
    ));
    tasks.push((
        "master (6)",
        Box::new(Admittance::new(c1, n.root, d).unwrap()),
    ));
    tasks.push((
        "naive (5), right",
        Box::new(Admittance::new(c2, n.root, d).unwrap()),
    ));
    tasks.push((
        "closed loop (2)",
        Box::new(closed_loop_orientation(w, n.e1, n.e2, n.torso)),
    ));
    tasks.push((
        "closed loop (3)",
        Box::new(ClosedLoopTranslation::new(w, n.e1, n.e2, n.torso)),
    ));
    tasks.push((
        "coordination (8), left",
        Box::new(coordination(w, n.e1, vkc(w)).unwrap()),
    ));
    tasks.push((
        "coordination (8), right",
        Box::new(coordination(w, n.e2, vkc(w)).unwrap()),
    ));
    let base = Frame::link(n.base);
    tasks.push((
        "obstacle (10)",
        Box::new(ObstacleKeepOut::new(base, Vector3::new(1.0, 0.5, 0.0), 0.6, true).unwrap()),
    ));
    tasks.push((
        "obstacle 3-D",
        Box::new(ObstacleKeepOut::new(base, Vector3::new(1.0, 0.5, 0.3), 0.6, false).unwrap()),
    ));
    tasks.push((
        "height (11)",
        Box::new(Height::new(c1, n.torso, 0.4).unwrap()),
    ));
    let tree = w.state.tree();
    let bodies = qpstack_robots::pr2_collision_bodies(tree).unwrap();
    let damper = Damper::new(0.02, 10.0, 0.5).unwrap();
    tasks.push((
        "self-collision",
        Box::new(SelfCollision::new(tree, bodies.clone(), damper).unwrap()),
    ));
    let pole = qpstack_core::collision::Shape::Capsule {
        a: Vector3::new(0.8, 0.0, 0.0),
        b: Vector3::new(0.8, 0.0, 1.5),
        radius: 0.05,
    };
    let pole = qpstack_core::collision::Body::fixed(tree, Pose::identity(), pole).unwrap();
    tasks.push((
        "collision",
        Box::new(Collision::new(tree, bodies, vec![pole], damper).unwrap()),
    ));
    tasks.push(("limits", Box::new(PositionLimits::new(w, &all, true))));
    for (what, min, max) in [
        ("distance ≥", Some(0.3), None),
        ("distance band", Some(0.2), Some(0.6)),
        ("distance =", Some(0.4), Some(0.4)),
    ] {
        tasks.push((
            what,
            Box::new(Distance::new(c1, Frame::link(n.e2), min, max).unwrap()),
        ));
    }
    for axis in ['x', 'y', 'z'] {
        tasks.push((
            "axis align",
            Box::new(AxisAlign::new(c1, axis, Vector3::new(0.3, -0.2, 1.0)).unwrap()),
        ));
    }
    let point = Frame::Link {
        link: n.root,
        offset: Pose::from_xyz_rpy([1.2, -0.3, 0.5], [0.0; 3]),
    };
    tasks.push((
        "look at a point",
        Box::new(LookAt::new(c1, 'x', point).unwrap()),
    ));
    tasks.push((
        "look at a frame",
        Box::new(LookAt::new(c1, 'z', Frame::link(n.e2)).unwrap()),
    ));
    tasks.push((
        "half-space",
        Box::new(HalfSpace::new(c1, Vector3::new(0.2, -1.0, 0.4), 0.1).unwrap()),
    ));
    tasks.push((
        "box",
        Box::new(InBox::new(c1, Vector3::new(0.5, 0.1, 0.9), Vector3::new(0.2, 0.3, 0.1)).unwrap()),
    ));
    tasks.push((
        "cone",
        Box::new(
            InCone::new(
                c1,
                Vector3::new(0.0, 0.0, 0.3),
                Vector3::new(1.0, 0.2, 0.3),
                0.6,
            )
            .unwrap(),
        ),
    ));
    tasks.push((
        "joint coupling",
        Box::new(JointCoupling::new(5, 3, -0.7, 0.2).unwrap()),
    ));
    tasks.push((
        "posture",
        Box::new(Posture::new(all.clone(), vec![0.1; all.len()]).unwrap()),
    ));
    tasks
}

/// Moves every position a little so constraint errors are not zero.
fn nudged(w: &World, seed: u64) -> World {
    let mut moved = w.clone();
    let x = w.positions();
    let dx = DVector::from_fn(x.len(), |i, _| {
        0.03 * (((i as u64 + seed) * 7919 % 13) as f64 / 13.0 - 0.5)
    });
    moved.set_positions((x + dx).as_slice()).unwrap();
    moved
}

#[test]
fn every_library_task_matches_finite_differences() {
    for seed in 0..SEEDS {
        let w0 = common::pr2_world(seed);
        let w = nudged(&w0, seed);
        for (name, mut task) in library(&w0) {
            let worst = check_task(task.as_mut(), &w, &inputs(), settings())
                .unwrap_or_else(|e| panic!("seed {seed}, `{name}`: {e}"));
            assert!(worst <= settings().tolerance, "{name}");
        }
    }
}

#[test]
fn tasks_with_a_target_have_the_feed_forward_they_should() {
    // A frame exactly on a moving target: γ = 0 and ∂γ/∂t = −[v; ½ω].
    let w = common::pr2_world(3);
    let n = names(&w);
    let start = w.state.relative_pose(n.root, n.e1);
    let velocity = Twist::from_row_slice(&[0.1, -0.05, 0.02, 0.3, -0.1, 0.2]);
    let target = Target::Trajectory(Trajectory::Constant {
        start,
        velocity,
        from: 0.0,
    });
    let mut t = FrameTracking::new(Frame::link(n.e1), n.root, target, Part::Pose);
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    t.update(&ctx).unwrap();
    let mut v = DVector::zeros(6);
    t.value(&ctx, &mut v).unwrap();
    assert!(v.nan_amax() < 1e-12);
    let mut dt = DVector::zeros(6);
    t.time_derivative(&ctx, &mut dt).unwrap();
    let r = start.rotation.inverse();
    let w_local = r * velocity.fixed_rows::<3>(3);
    for k in 0..3 {
        assert!((dt[k] + velocity[k]).abs() < 1e-12);
        assert!((dt[3 + k] + 0.5 * w_local[k]).abs() < 1e-12);
    }
}

#[test]
fn the_admittance_velocity_is_the_damped_wrench_mapped_by_ad_g() {
    // (4): the target's spatial twist is Ad_{g_bv} D⁻¹ h^v.
    let w = common::pr2_world(5);
    let n = names(&w);
    let d = [40.0, 30.0, 20.0, 8.0, 6.0, 4.0];
    let tip = Frame::VirtualTip { chain: vkc(&w) };
    let mut a = Admittance::new(tip, n.root, d).unwrap();
    let inputs = inputs();
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    a.update(&ctx).unwrap();
    let mut dt = DVector::zeros(6);
    a.time_derivative(&ctx, &mut dt).unwrap();
    let g = w.pose(&tip, n.root).unwrap();
    let body = a.twist(&inputs.wrench);
    for k in 0..6 {
        assert!((body[k] - inputs.wrench[k] / d[k]).abs() < 1e-15);
    }
    let spatial = g.transform_twist(&body);
    // Origin velocity of F_v: v_s + ω × p.
    let w_s = spatial.fixed_rows::<3>(3).into_owned();
    let v_origin = spatial.fixed_rows::<3>(0) + w_s.cross(&g.translation);
    for k in 0..3 {
        assert!((dt[k] + v_origin[k]).abs() < 1e-12, "row {k}");
        assert!((dt[3 + k] + 0.5 * (g.rotation.inverse() * w_s)[k]).abs() < 1e-12);
    }
    assert!(Admittance::new(tip, n.root, [0.0; 6]).is_err());
}

#[test]
fn manipulability_objectives_have_the_gradient_of_9() {
    for seed in 0..SEEDS {
        let w = common::pr2_world(seed);
        let n = names(&w);
        let tree = w.state.tree();
        let left: Vec<&str> = tree.variable_names()[3..10].to_vec();
        let group = JointGroup::new(tree, "left", &left).unwrap();
        let objectives = [
            ManipulabilityObjective::new(
                "arm 6-D",
                Measured::Arm {
                    tip: n.e1,
                    reference: n.torso,
                    group: group.clone(),
                },
                JacobianKind::Spatial,
                0..6,
                1.5,
            )
            .unwrap(),
            ManipulabilityObjective::new(
                "arm 3-D",
                Measured::Arm {
                    tip: n.e1,
                    reference: n.torso,
                    group,
                },
                JacobianKind::OriginAligned,
                0..3,
                1.5,
            )
            .unwrap(),
            ManipulabilityObjective::new(
                "vkc",
                Measured::VirtualChain { chain: vkc(&w) },
                JacobianKind::Spatial,
                0..6,
                1.5,
            )
            .unwrap(),
        ];
        for o in &objectives {
            let x0 = w.positions();
            let mut moved = w.clone();
            let numeric = numerical_jacobian(
                |x| {
                    moved.set_positions(x).unwrap();
                    DVector::from_element(1, o.measure(&moved).unwrap().value)
                },
                x0.as_slice(),
                1e-6,
            );
            let inputs = Inputs::at(0.0);
            let ctx = Context {
                world: &w,
                inputs: &inputs,
            };
            let mut h = DMatrix::zeros(w.width(), w.width());
            let mut g = DVector::zeros(w.width());
            o.accumulate(&ctx, &mut h, &mut g).unwrap();
            assert!(h.nan_amax() == 0.0);
            // The linear term is −w ∇γ_m.
            let analytic = DMatrix::from_row_slice(1, w.width(), (g * (-1.0 / 1.5)).as_slice());
            qpstack_core::fd::compare(&analytic, &numeric, 1e-6)
                .unwrap_or_else(|e| panic!("seed {seed}, {}: {e}", o.name()));
        }
    }
}

#[test]
fn the_vkc_manipulability_depends_on_the_pitch_alone() {
    // For the prismatic-spherical chain (three prismatic, then ZYX revolute
    // joints), (9) of J_tv reduces to |cos χ_pitch|.
    let mut w = common::pr2_world(1);
    let o = ManipulabilityObjective::new(
        "vkc",
        Measured::VirtualChain { chain: vkc(&w) },
        JacobianKind::Spatial,
        0..6,
        1.0,
    )
    .unwrap();
    for (yaw, pitch, roll) in [(0.3, 0.2, -0.5), (1.0, -1.1, 2.0), (-2.0, 0.7, 0.1)] {
        w.set_chi(vkc(&w), &[0.4, 0.1, 0.2, yaw, pitch, roll])
            .unwrap();
        let m = o.measure(&w).unwrap().value;
        assert!(
            (m - f64::cos(pitch).abs()).abs() < 1e-12,
            "{m} vs {}",
            f64::cos(pitch).abs()
        );
    }
}

#[test]
fn bad_parameters_are_errors_not_panics() {
    let w = common::pr2_world(0);
    let n = names(&w);
    assert!(Posture::new(vec![0, 1], vec![0.0]).is_err());
    assert!(Posture::new(vec![0], vec![f64::NAN]).is_err());
    assert!(Regularisation::new("r", vec![0], -1.0).is_err());
    let base = Frame::link(n.base);
    for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(ObstacleKeepOut::new(base, Vector3::zeros(), r, true).is_err());
    }
    assert!(ObstacleKeepOut::new(base, Vector3::new(f64::NAN, 0.0, 0.0), 1.0, true).is_err());
    assert!(Height::new(base, n.root, f64::NAN).is_err());
    assert!(
        JointCoupling::new(3, 3, 1.0, 0.0).is_err(),
        "coupled to itself"
    );
    assert!(JointCoupling::new(3, 4, f64::INFINITY, 0.0).is_err());
    assert!(AxisAlign::new(base, 'z', Vector3::zeros()).is_err());
    assert!(HalfSpace::new(base, Vector3::zeros(), 0.0).is_err());
    assert!(InBox::new(base, Vector3::zeros(), Vector3::new(1.0, 0.0, 1.0)).is_err());
    assert!(InCone::new(base, Vector3::zeros(), Vector3::z(), 2.0).is_err());
    assert!(AxisAlign::new(base, 'w', Vector3::z()).is_err());
    assert!(AxisAlign::new(base, 'z', Vector3::new(0.0, 0.0, f64::NAN)).is_err());
    assert!(JointCoupling::new(3, 4, 1.0, f64::NAN).is_err());
    let vkc = Measured::VirtualChain { chain: vkc(&w) };
    assert!(
        ManipulabilityObjective::new("m", vkc.clone(), JacobianKind::Spatial, 0..7, 1.0).is_err()
    );
    assert!(ManipulabilityObjective::new("m", vkc, JacobianKind::Spatial, 0..6, f64::NAN).is_err());
    // A NaN wrench is refused at update, before it reaches a QP.
    let tip = Frame::VirtualTip {
        chain: w.chain_id("vkc").unwrap(),
    };
    let mut a = Admittance::new(tip, n.root, [1.0; 6]).unwrap();
    let inputs = Inputs {
        time: 0.0,
        wrench: Wrench::from_element(f64::NAN),
    };
    assert!(a
        .update(&Context {
            world: &w,
            inputs: &inputs
        })
        .is_err());
}

#[test]
fn a_set_target_is_followed_from_the_next_tick_with_its_twist_fed_forward() {
    let w = common::pr2_world(2);
    let n = names(&w);
    let fixed = Trajectory::Fixed(Pose::identity());
    let mut t = FrameTracking::new(
        Frame::link(n.e1),
        n.root,
        Target::Trajectory(fixed),
        Part::Pose,
    );
    // The new target is the frame's own pose at the next tick, moving with `twist`.
    let pose = w.state.relative_pose(n.root, n.e1);
    let twist = Twist::from_row_slice(&[0.2, 0.0, -0.1, 0.0, 0.3, 0.0]);
    t.set_target(&pose, &twist).unwrap();
    let inputs = Inputs::at(1.5);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    t.update(&ctx).unwrap();
    let mut v = DVector::zeros(6);
    t.value(&ctx, &mut v).unwrap();
    assert!(v.nan_amax() < 1e-12, "on the new target: {v}");
    let mut dt = DVector::zeros(6);
    t.time_derivative(&ctx, &mut dt).unwrap();
    for k in 0..3 {
        assert!((dt[k] + twist[k]).abs() < 1e-12);
    }
    // Bad targets are refused and change nothing.
    let mut nan = pose;
    nan.translation.x = f64::NAN;
    assert!(t.set_target(&nan, &twist).is_err());
    let sheared = Pose::new(
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
        )),
        Vector3::zeros(),
    );
    assert!(t.set_target(&sheared, &twist).is_err());
    assert!(t.set_target(&pose, &Twist::from_element(f64::NAN)).is_err());
    t.update(&ctx).unwrap();
    t.value(&ctx, &mut v).unwrap();
    assert!(v.nan_amax() < 1e-12, "still on the last good target");
    // A task without a target says so.
    let mut closed = closed_loop_orientation(&w, n.e1, n.e2, n.torso);
    assert_eq!(
        closed.set_target(&pose, &twist),
        Err(qpstack_core::TaskError::NoTarget)
    );
    let mut limits = PositionLimits::new(&w, &[3, 4], true);
    assert_eq!(
        limits.set_target(&pose, &twist),
        Err(qpstack_core::TaskError::NoTarget)
    );
}
