//! Collision distances' gradients against finite differences on the PR2 at
//! seeded random configurations (every pair kind, near-parallel capsules and
//! shapes close to touching), the damper's rows, the broad phase, the
//! shipped capsule sets, and the cost of a self-collision evaluation.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod common;

use nalgebra::{DMatrix, DVector, Rotation3, Unit, Vector3};
use qpstack_core::collision::{body_distance, distance_gradient, Body, Shape};
use qpstack_core::fd::{check_task, compare, numerical_jacobian, FdSettings};
use qpstack_core::numeric::nan_max;
use qpstack_core::spatial::Pose;
use qpstack_core::{Context, Inputs, KinematicState, Task, World};
use qpstack_robots::{
    pr2_collision_bodies, pr2_with, ur5e, ur5e_collision_bodies, UrdfOptions, PR2_TORSO_HEIGHT,
};
use qpstack_tasks::{Collision, Damper, SelfCollision};
use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;
use std::time::Instant;

const SEEDS: u64 = 8;

fn settings() -> FdSettings {
    FdSettings {
        step: 1e-6,
        tolerance: 2e-6,
    }
}

/// Every row active: an influence distance beyond any pair's distance.
fn everywhere() -> Damper {
    Damper::new(0.02, 10.0, 0.5).unwrap()
}

/// The PR2's capsules, with a box on the left gripper and a sphere on the
/// right one, so that every pair of kinds moves on the robot.
fn pr2_bodies(w: &World) -> Vec<Body> {
    let tree = w.state.tree();
    let mut bodies = pr2_collision_bodies(tree).unwrap();
    bodies.push(
        Body::new(
            tree,
            tree.link("l_gripper_palm_link").unwrap(),
            Pose::from_xyz_rpy([0.1, 0.0, 0.0], [0.3, 0.2, 0.1]),
            Shape::Box {
                half_extents: Vector3::new(0.04, 0.05, 0.03),
            },
        )
        .unwrap(),
    );
    bodies.push(
        Body::new(
            tree,
            tree.link("r_gripper_palm_link").unwrap(),
            Pose::identity(),
            Shape::Sphere {
                centre: Vector3::new(0.12, 0.01, 0.0),
                radius: 0.05,
            },
        )
        .unwrap(),
    );
    bodies
}

/// Every pair of bodies on different links (adjacent ones too: their
/// distances are smooth functions all the same).
fn all_pairs(bodies: &[Body]) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for i in 0..bodies.len() {
        for j in i + 1..bodies.len() {
            if bodies[i].link != bodies[j].link {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

#[test]
fn self_collision_gradients_match_finite_differences() {
    let mut worst: f64 = 0.0;
    for seed in 0..SEEDS {
        let w = common::pr2_world(seed);
        let bodies = pr2_bodies(&w);
        let pairs = all_pairs(&bodies);
        let tree = w.state.tree();
        let mut task = SelfCollision::with_pairs(tree, bodies, &pairs, everywhere()).unwrap();
        let e = check_task(&mut task, &w, &Inputs::at(0.3), settings())
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        worst = nan_max(worst, e);
    }
    println!("self-collision, every pair kind on the PR2: worst scaled FD error {worst:.2e}");
}

/// World bodies near the PR2's left forearm at `w`: a capsule nearly
/// parallel to it `gap` from its surface (tilted by `tilt` rad), a sphere
/// and a box `gap` from the wrist capsule.
fn near_world_bodies(w: &World, gap: f64, tilt: f64) -> (Vec<Body>, Vec<Body>) {
    let tree = w.state.tree();
    let robot = pr2_collision_bodies(tree).unwrap();
    let fore = robot[3]; // l_forearm_link
    let grip = robot[4]; // l_gripper_palm_link
    let g = fore.world_pose(w);
    let (a, b, r) = match fore.shape {
        Shape::Capsule { a, b, radius } => (g.transform_point(&a), g.transform_point(&b), radius),
        _ => unreachable!(),
    };
    let axis = (b - a).normalize();
    let side = axis.cross(&Vector3::z()).normalize();
    let offset = side * (r + 0.03 + gap);
    let twist = Rotation3::from_axis_angle(&Unit::new_normalize(side.cross(&axis)), tilt);
    let mid = (a + b) * 0.5;
    let (wa, wb) = (
        mid + offset + twist * (a - mid) + axis * 0.1,
        mid + offset + twist * (b - mid) + axis * 0.1,
    );
    let parallel = Body::fixed(
        tree,
        Pose::identity(),
        Shape::Capsule {
            a: wa,
            b: wb,
            radius: 0.03,
        },
    )
    .unwrap();
    // Beyond the gripper's tip along its axis, `gap` from its end cap.
    let gg = grip.world_pose(w);
    let (tip, gr) = match grip.shape {
        Shape::Capsule { b, radius, .. } => (gg.transform_point(&b), radius),
        _ => unreachable!(),
    };
    let out = gg.rotation * Vector3::x();
    let sphere = Body::fixed(
        tree,
        Pose::identity(),
        Shape::Sphere {
            centre: tip + out * (gr + 0.04 + gap),
            radius: 0.04,
        },
    )
    .unwrap();
    // A box below the tip, tilted so that a vertex is nearest... (any
    // orientation but the gripper's: a generic smooth contact).
    let down = -Vector3::z();
    let rot = Rotation3::from_euler_angles(0.4, 0.3, 0.2);
    let h = Vector3::new(0.05, 0.06, 0.07);
    // Place the box's centre below the tip, then shift it so the distance is `gap`.
    let mut pose = Pose::new(rot, tip + down * 0.3);
    let probe = Body::fixed(tree, pose, Shape::Box { half_extents: h }).unwrap();
    let d = body_distance(w, &grip, &probe);
    pose.translation += d.normal * (d.distance - gap);
    let boxed = Body::fixed(tree, pose, Shape::Box { half_extents: h }).unwrap();
    (robot, vec![parallel, sphere, boxed])
}

#[test]
fn world_collision_gradients_match_finite_differences_near_touching_and_parallel() {
    let mut worst: f64 = 0.0;
    for seed in 0..SEEDS {
        let w = common::pr2_world(seed);
        // (gap, tilt, FD step): a tilt well above the step, or the step
        // crosses the kink of exactly parallel capsules (where the nearest
        // end changes over).
        for (gap, tilt, step) in [
            (1e-3, 1e-4, 1e-6),
            (1e-4, 1e-3, 1e-6),
            (2e-5, 1e-2, 1e-6),
            (1e-4, 1e-6, 1e-9),
            (0.05, 0.3, 1e-6),
        ] {
            let fd = FdSettings {
                step,
                tolerance: if step < 1e-6 {
                    2e-5
                } else {
                    settings().tolerance
                },
            };
            let (robot, with) = near_world_bodies(&w, gap, tilt);
            let tree = w.state.tree();
            let task = Collision::new(tree, robot, with, everywhere()).unwrap();
            // The near pairs are as close as built.
            let near = task.proximities(&w);
            let n_with = task.world_bodies().len();
            let grip_box = near[4 * n_with + 2].distance;
            assert!((grip_box - gap).abs() < 1e-9, "box gap {grip_box} vs {gap}");
            let mut task = task;
            let e = check_task(&mut task, &w, &Inputs::at(0.0), fd)
                .unwrap_or_else(|e| panic!("seed {seed}, gap {gap}, tilt {tilt}: {e}"));
            worst = nan_max(worst, e);
        }
    }
    println!(
        "robot against world bodies, near touching and parallel: worst scaled FD error {worst:.2e}"
    );
}

#[test]
fn the_core_gradient_matches_finite_differences_of_the_distance() {
    // The function itself, pair by pair, without the task around it.
    let mut worst: f64 = 0.0;
    for seed in 0..SEEDS {
        let w = common::pr2_world(seed);
        let bodies = pr2_bodies(&w);
        for (i, j) in all_pairs(&bodies) {
            let (a, b) = (bodies[i], bodies[j]);
            let p = body_distance(&w, &a, &b);
            let g = distance_gradient(&w, &a, &b, &p).unwrap();
            let mut moved = w.clone();
            let numeric = numerical_jacobian(
                |x| {
                    moved.set_positions(x).unwrap();
                    DVector::from_element(1, body_distance(&moved, &a, &b).distance)
                },
                w.positions().as_slice(),
                1e-6,
            );
            let analytic = DMatrix::from_row_slice(1, g.len(), g.as_slice());
            worst = nan_max(
                worst,
                compare(&analytic, &numeric, settings().tolerance)
                    .unwrap_or_else(|e| panic!("seed {seed}, pair ({i}, {j}): {e}")),
            );
        }
    }
    println!("distance_gradient pair by pair: worst scaled FD error {worst:.2e}");
}

#[test]
fn rows_outside_the_influence_distance_are_inactive_and_inside_are_the_damper() {
    let w = common::pr2_world(2);
    let tree = w.state.tree();
    let bodies = pr2_collision_bodies(tree).unwrap();
    let damper = Damper::new(0.03, 0.15, 0.4).unwrap();
    let task = SelfCollision::new(tree, bodies, damper).unwrap();
    let exact = task.proximities(&w);
    let (dim, width) = (task.dim(), w.width());
    let inputs = Inputs::at(0.0);
    let ctx = Context {
        world: &w,
        inputs: &inputs,
    };
    let mut value = DVector::zeros(dim);
    task.value(&ctx, &mut value).unwrap();
    let mut gradient = DMatrix::zeros(dim, width);
    task.gradient(&ctx, &mut gradient).unwrap();
    let mut desired = DVector::zeros(dim);
    task.desired(&mut desired);
    let rule = damper.rule(None).unwrap();
    let (mut inside, mut outside) = (0, 0);
    for k in 0..dim {
        let d = exact[k].distance;
        let (lower, upper) = rule.bounds(value[k], desired[k], 0.0);
        assert_eq!(upper, f64::INFINITY);
        if d >= 0.15 {
            outside += 1;
            assert_eq!(value[k], 0.15);
            assert!(gradient.row(k).iter().all(|&g| g == 0.0));
            // The row `0 ≥ −ξ`: satisfied by any velocity.
            assert!((lower + 0.4).abs() < 1e-15);
        } else {
            inside += 1;
            assert_eq!(value[k], d);
            // ḋ ≥ −ξ (d − d_s)/(d_i − d_s).
            assert!((lower + 0.4 * (d - 0.03) / (0.15 - 0.03)).abs() < 1e-12);
        }
    }
    println!("{inside} rows inside the influence distance, {outside} outside");
    assert!(outside > 0);
}

#[test]
fn constructors_reject_what_makes_no_sense() {
    let w = common::pr2_world(0);
    let tree = w.state.tree();
    let bodies = pr2_collision_bodies(tree).unwrap();
    for (s, i, xi) in [
        (-0.1, 0.1, 1.0),
        (0.1, 0.1, 1.0),
        (0.0, f64::NAN, 1.0),
        (0.0, 0.1, 0.0),
        (0.0, 0.1, f64::INFINITY),
    ] {
        assert!(Damper::new(s, i, xi).is_err(), "({s}, {i}, {xi})");
    }
    let damper = Damper::new(0.0, 0.1, 1.0).unwrap();
    let mut bad = bodies.clone();
    bad[2].shape = Shape::Capsule {
        a: Vector3::zeros(),
        b: Vector3::x(),
        radius: -0.1,
    };
    let e = SelfCollision::new(tree, bad, damper)
        .unwrap_err()
        .to_string();
    assert!(e.contains("body 2") && e.contains("radius"), "{e}");
    assert!(SelfCollision::with_pairs(tree, bodies.clone(), &[(0, 99)], damper).is_err());
    let on_one_link = vec![bodies[2], bodies[2]];
    assert!(SelfCollision::with_pairs(tree, on_one_link, &[(0, 1)], damper).is_err());
    // A world body must be fixed in the world, a robot body must not be.
    assert!(Collision::new(tree, bodies.clone(), vec![bodies[3]], damper).is_err());
    let pole = Body::fixed(
        tree,
        Pose::identity(),
        Shape::Sphere {
            centre: Vector3::zeros(),
            radius: 0.1,
        },
    )
    .unwrap();
    assert!(Collision::new(tree, vec![pole], vec![pole], damper).is_err());
    assert!(Collision::new(tree, bodies, vec![pole], damper).is_ok());
}

fn pr2_at(initial: &[(&str, f64)]) -> World {
    let opts = UrdfOptions {
        mobile_base: true,
        locked: vec![("torso_lift_joint".into(), PR2_TORSO_HEIGHT)],
    };
    let tree = Arc::new(pr2_with(&opts).unwrap());
    let mut q = vec![0.0; tree.dof()];
    for &(name, value) in initial {
        q[tree.variable(name).unwrap()] = value;
    }
    World::new(KinematicState::new(tree, &q).unwrap(), vec![]).unwrap()
}

/// `specs/pr2_vkc.ron`'s `initial`.
const PR2_START: [(&str, f64); 14] = [
    ("l_shoulder_pan_joint", 0.1),
    ("l_shoulder_lift_joint", 1.0),
    ("l_upper_arm_roll_joint", 0.0),
    ("l_elbow_flex_joint", -0.5),
    ("l_forearm_roll_joint", 0.0),
    ("l_wrist_flex_joint", -0.5),
    ("l_wrist_roll_joint", 0.0),
    ("r_shoulder_pan_joint", -0.1),
    ("r_shoulder_lift_joint", 1.0),
    ("r_upper_arm_roll_joint", 0.0),
    ("r_elbow_flex_joint", -0.5),
    ("r_forearm_roll_joint", 0.0),
    ("r_wrist_flex_joint", -0.5),
    ("r_wrist_roll_joint", 0.0),
];

fn names(w: &World, task: &SelfCollision, pair: (usize, usize)) -> String {
    let t = w.state.tree();
    let b = task.bodies();
    format!(
        "{}–{}",
        t.link_name(b[pair.0].link),
        t.link_name(b[pair.1].link)
    )
}

#[test]
fn the_pr2_start_is_free_and_folded_forearms_collide() {
    let w = pr2_at(&PR2_START);
    let tree = w.state.tree();
    let task = SelfCollision::new(tree, pr2_collision_bodies(tree).unwrap(), everywhere()).unwrap();
    // Base, torso, 3 per arm: 28 pairs less 7 adjacent ones.
    assert_eq!(task.dim(), 21);
    for (k, p) in task.proximities(&w).iter().enumerate() {
        let pair = task.pairs()[k];
        assert!(
            p.distance > 0.0,
            "{}: {}",
            names(&w, &task, pair),
            p.distance
        );
    }
    // Forearms folded towards each other in front of the chest.
    let mut folded = PR2_START.to_vec();
    for (name, value) in [
        ("l_shoulder_pan_joint", 0.3),
        ("l_shoulder_lift_joint", 0.2),
        ("l_upper_arm_roll_joint", 1.57),
        ("l_elbow_flex_joint", -1.6),
        ("r_shoulder_pan_joint", -0.3),
        ("r_shoulder_lift_joint", 0.2),
        ("r_upper_arm_roll_joint", -1.57),
        ("r_elbow_flex_joint", -1.6),
    ] {
        folded.iter_mut().find(|(n, _)| *n == name).unwrap().1 = value;
    }
    let w = pr2_at(&folded);
    let forearms = task
        .pairs()
        .iter()
        .position(|&p| names(&w, &task, p) == "l_forearm_link–r_forearm_link")
        .unwrap();
    let d = task.proximities(&w)[forearms].distance;
    assert!(d < 0.0, "folded forearms at {d}");
}

#[test]
fn the_ur5e_home_is_free() {
    // `specs/ur5e_circle.ron`'s `initial` (±1.5708 there).
    let tree = Arc::new(ur5e().unwrap());
    let mut q = vec![0.0; 6];
    for (name, value) in [
        ("shoulder_lift_joint", -FRAC_PI_2),
        ("elbow_joint", FRAC_PI_2),
        ("wrist_1_joint", -FRAC_PI_2),
        ("wrist_2_joint", -FRAC_PI_2),
    ] {
        q[tree.variable(name).unwrap()] = value;
    }
    let w = World::new(KinematicState::new(tree.clone(), &q).unwrap(), vec![]).unwrap();
    let task =
        SelfCollision::new(&tree, ur5e_collision_bodies(&tree).unwrap(), everywhere()).unwrap();
    assert!(task.dim() > 0);
    for (k, p) in task.proximities(&w).iter().enumerate() {
        assert!(
            p.distance > 0.0,
            "{}: {}",
            names(&w, &task, task.pairs()[k]),
            p.distance
        );
    }
}

#[test]
fn cost_of_self_collision_on_the_pr2_arms() {
    // Every arm–arm and arm–torso pair (upper arms against the torso are
    // adjacent), at the start and at random configurations; printed, not asserted.
    let w = pr2_at(&PR2_START);
    let tree = w.state.tree();
    let bodies = pr2_collision_bodies(tree).unwrap();
    let arm = |k: usize| k >= 2;
    let mut pairs = Vec::new();
    for i in 1..bodies.len() {
        for j in i + 1..bodies.len() {
            let arm_arm = arm(i) && arm(j) && (i - 2) / 3 != (j - 2) / 3;
            let arm_torso = i == 1 && arm(j) && (j - 2) % 3 != 0;
            if arm_arm || arm_torso {
                pairs.push((i, j));
            }
        }
    }
    let random = (0..4).map(|seed| World::new(common::pr2_world(seed).state, vec![]).unwrap());
    let worlds: Vec<World> = std::iter::once(w.clone()).chain(random).collect();
    for (what, damper) in [
        ("every row active (d_i = 10 m)", everywhere()),
        (
            "d_i = 0.15 m (broad phase)",
            Damper::new(0.03, 0.15, 0.4).unwrap(),
        ),
    ] {
        let task = SelfCollision::with_pairs(tree, bodies.clone(), &pairs, damper).unwrap();
        let (dim, width) = (task.dim(), w.width());
        let mut value = DVector::zeros(dim);
        let mut gradient = DMatrix::zeros(dim, width);
        let inputs = Inputs::at(0.0);
        let rounds = 2000;
        let start = Instant::now();
        for r in 0..rounds {
            let ctx = Context {
                world: &worlds[r % worlds.len()],
                inputs: &inputs,
            };
            task.value(&ctx, &mut value).unwrap();
            gradient.fill(0.0);
            task.gradient(&ctx, &mut gradient).unwrap();
        }
        let us = start.elapsed().as_secs_f64() * 1e6 / rounds as f64;
        println!("SelfCollision value + gradient, {dim} PR2 arm–arm and arm–torso pairs, {what}: {us:.1} µs");
    }
}

#[test]
fn a_moving_place_feeds_its_twist_forward_as_the_distance_s_time_derivative() {
    // The PR2's capsules against a box and a sphere carried by two places,
    // each moving and turning: ∂γ/∂t against the distance's change as the
    // places move on with their twists for ±h.
    let mut worst: f64 = 0.0;
    for seed in 0..SEEDS {
        let mut w = common::pr2_world(seed);
        let tree = w.state.tree().clone();
        let robot = pr2_collision_bodies(&tree).unwrap();
        let shapes = [
            (
                Pose::from_xyz_rpy([0.05, 0.0, 0.0], [0.2, 0.1, 0.3]),
                Shape::Box {
                    half_extents: Vector3::new(0.1, 0.2, 0.05),
                },
            ),
            (
                Pose::identity(),
                Shape::Sphere {
                    centre: Vector3::new(0.0, 0.05, 0.0),
                    radius: 0.08,
                },
            ),
        ];
        let with: Vec<Body> = shapes
            .iter()
            .map(|(o, s)| Body::fixed(&tree, *o, *s).unwrap())
            .collect();
        let homes = [
            Pose::from_xyz_rpy([0.7, 0.3, 0.8], [0.0, 0.3, 0.1]),
            Pose::from_xyz_rpy([0.6, -0.4, 0.6], [0.4, 0.0, -0.2]),
        ];
        let twists = [
            qpstack_core::Twist::new(0.1, -0.2, 0.05, 0.3, -0.1, 0.2),
            qpstack_core::Twist::new(-0.05, 0.1, 0.2, -0.2, 0.4, 0.1),
        ];
        let ids: Vec<_> = homes
            .iter()
            .enumerate()
            .map(|(k, p)| w.add_place(&format!("p{k}"), *p).unwrap())
            .collect();
        for (id, t) in ids.iter().zip(&twists) {
            w.set_place(*id, &w.places()[id.0].pose.clone(), t).unwrap();
        }
        let places: Vec<_> = ids.iter().copied().map(Some).collect();
        let task = Collision::new(&tree, robot, with, everywhere())
            .unwrap()
            .with_places(&w, &places)
            .unwrap();
        let inputs = Inputs::at(0.0);
        let n = task.dim();
        let mut dt = DVector::zeros(n);
        task.time_derivative(
            &Context {
                world: &w,
                inputs: &inputs,
            },
            &mut dt,
        )
        .unwrap();
        assert!(dt.amax() > 1e-3, "the places move the rows");
        // `evaluate` writes the same, from its one pass over the pairs.
        let (mut value, mut gradient, mut at_once) = (
            DVector::zeros(n),
            DMatrix::zeros(n, w.width()),
            DVector::zeros(n),
        );
        task.evaluate(
            &Context {
                world: &w,
                inputs: &inputs,
            },
            &mut value,
            &mut gradient,
            &mut at_once,
        )
        .unwrap();
        assert_eq!(at_once, dt);
        let value_at = |h: f64| {
            let mut moved = w.clone();
            for (id, t) in ids.iter().zip(&twists) {
                let p = w.places()[id.0].pose;
                let v: Vector3<f64> = t.fixed_rows::<3>(0).into_owned();
                let om: Vector3<f64> = t.fixed_rows::<3>(3).into_owned();
                let at = Pose::new(
                    Rotation3::from_scaled_axis(om * h) * p.rotation,
                    p.translation + v * h,
                );
                moved.set_place(*id, &at, t).unwrap();
            }
            let mut out = DVector::zeros(n);
            task.value(
                &Context {
                    world: &moved,
                    inputs: &inputs,
                },
                &mut out,
            )
            .unwrap();
            out
        };
        let h = 1e-6;
        let numeric = (value_at(h) - value_at(-h)) / (2.0 * h);
        let analytic = DMatrix::from_column_slice(n, 1, dt.as_slice());
        let numeric = DMatrix::from_column_slice(n, 1, numeric.as_slice());
        worst = nan_max(
            worst,
            compare(&analytic, &numeric, settings().tolerance)
                .unwrap_or_else(|e| panic!("seed {seed}: {e}")),
        );
    }
    println!("a moving place's ∂γ/∂t: worst scaled FD error {worst:.2e}");
}
