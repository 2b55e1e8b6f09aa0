//! Every library task's gradient and time derivative against finite
//! differences, on the PR2 with its VKC at seeded random configurations.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod common;

use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::fd::{check_task, numerical_jacobian, FdSettings};
use qpstack_core::jacobian::{JacobianKind, JointGroup};
use qpstack_core::spatial::{Pose, Twist, Wrench};
use qpstack_core::{Context, Frame, Inputs, Objective, Task, World};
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

/// The library's tasks, built at `w` (so grasp offsets are taken there),
/// then checked at a nearby state where their errors are not zero.
fn library(w: &World) -> Vec<Box<dyn Task>> {
    let n = names(w);
    let [c1, c2] = carried_midpoints(w, n.e1, n.e2);
    let moving = Target::Moving {
        start: Pose::from_xyz_rpy([0.6, 0.2, 0.9], [0.1, -0.2, 0.3]),
        velocity: Twist::from_row_slice(&[0.1, -0.05, 0.02, 0.3, -0.1, 0.2]),
    };
    let all: Vec<usize> = (0..w.width()).collect();
    let mut tasks: Vec<Box<dyn Task>> = Vec::new();
    for part in [Part::Pose, Part::Position, Part::Orientation] {
        tasks.push(Box::new(FrameTracking::new(
            "track",
            Frame::link(n.e1),
            n.root,
            moving,
            part,
        )));
    }
    tasks.push(Box::new(FrameTracking::new(
        "track offset frame",
        c2,
        n.torso,
        Target::Fixed(Pose::from_xyz_rpy([0.5, 0.0, 0.1], [0.0, 0.4, 0.0])),
        Part::Pose,
    )));
    let d = [40.0, 40.0, 40.0, 8.0, 8.0, 8.0];
    tasks.push(Box::new(
        Admittance::new("admittance (7)", Frame::VirtualTip { chain: 0 }, n.root, d).unwrap(),
    ));
    tasks.push(Box::new(
        Admittance::new("master (6)", c1, n.root, d).unwrap(),
    ));
    tasks.push(Box::new(
        Admittance::new("naive (5), right", c2, n.root, d).unwrap(),
    ));
    tasks.push(Box::new(closed_loop_orientation(
        "closed loop (2)",
        w,
        n.e1,
        n.e2,
        n.torso,
    )));
    tasks.push(Box::new(ClosedLoopTranslation::new(
        "closed loop (3)",
        w,
        n.e1,
        n.e2,
        n.torso,
    )));
    tasks.push(Box::new(
        coordination("coordination (8), left", w, n.e1, 0).unwrap(),
    ));
    tasks.push(Box::new(
        coordination("coordination (8), right", w, n.e2, 0).unwrap(),
    ));
    tasks.push(Box::new(ObstacleKeepOut::new(
        "obstacle (10)",
        Frame::link(n.base),
        Vector3::new(1.0, 0.5, 0.0),
        true,
    )));
    tasks.push(Box::new(ObstacleKeepOut::new(
        "obstacle 3-D",
        Frame::link(n.base),
        Vector3::new(1.0, 0.5, 0.3),
        false,
    )));
    tasks.push(Box::new(Height::new("height (11)", c1, n.torso)));
    tasks.push(Box::new(PositionLimits::new("limits", w, &all, true)));
    tasks.push(Box::new(
        Posture::new("posture", all.clone(), vec![0.1; all.len()]).unwrap(),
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
        for mut task in library(&w0) {
            let worst = check_task(task.as_mut(), &w, &inputs(), settings())
                .unwrap_or_else(|e| panic!("seed {seed}, `{}`: {e}", task.name()));
            assert!(worst <= settings().tolerance, "{}", task.name());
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
    let mut t = FrameTracking::new(
        "on target",
        Frame::link(n.e1),
        n.root,
        Target::Moving { start, velocity },
        Part::Pose,
    );
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    t.update(&ctx).unwrap();
    let mut v = DVector::zeros(6);
    t.value(&ctx, &mut v).unwrap();
    assert!(v.amax() < 1e-12);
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
    let tip = Frame::VirtualTip { chain: 0 };
    let mut a = Admittance::new("admittance", tip, n.root, d).unwrap();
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
    assert!(Admittance::new("bad", tip, n.root, [0.0; 6]).is_err());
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
                Measured::VirtualChain { chain: 0 },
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
            assert!(h.amax() == 0.0);
            // The linear term is −w ∇γ_m.
            let analytic = DMatrix::from_row_slice(1, w.width(), (g * (-1.0 / 1.5)).as_slice());
            qpstack_core::fd::compare(&analytic, &numeric, 1e-6)
                .unwrap_or_else(|e| panic!("seed {seed}, {}: {e}", o.name()));
        }
    }
}

#[test]
fn the_vkc_manipulability_depends_on_the_pitch_alone() {
    // reproduction-notes point 6: for the prismatic-spherical chain, (9) of J_tv is |cos χ_pitch|.
    let mut w = common::pr2_world(1);
    let o = ManipulabilityObjective::new(
        "vkc",
        Measured::VirtualChain { chain: 0 },
        JacobianKind::Spatial,
        0..6,
        1.0,
    )
    .unwrap();
    for (yaw, pitch, roll) in [(0.3, 0.2, -0.5), (1.0, -1.1, 2.0), (-2.0, 0.7, 0.1)] {
        w.set_chi(0, &[0.4, 0.1, 0.2, yaw, pitch, roll]).unwrap();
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
    assert!(Posture::new("p", vec![0, 1], vec![0.0]).is_err());
    assert!(Posture::new("p", vec![0], vec![f64::NAN]).is_err());
    assert!(Regularisation::new("r", vec![0], -1.0).is_err());
    assert!(coordination("c", &w, n.e1, 3).is_err());
    let vkc = Measured::VirtualChain { chain: 0 };
    assert!(
        ManipulabilityObjective::new("m", vkc.clone(), JacobianKind::Spatial, 0..7, 1.0).is_err()
    );
    assert!(ManipulabilityObjective::new("m", vkc, JacobianKind::Spatial, 0..6, f64::NAN).is_err());
    // A NaN wrench is refused at update, before it reaches a QP.
    let mut a = Admittance::new("a", Frame::VirtualTip { chain: 0 }, n.root, [1.0; 6]).unwrap();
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
