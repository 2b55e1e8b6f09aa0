//! The URDF loader and the shipped PR2: structure, limits, errors, and every
//! Jacobian kind and derivative against finite differences at seeded random
//! configurations of the PR2 and of a second test robot.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use qpstack_core::fd::{check_frame_jacobians, compare, numerical_jacobian, FdSettings};
use qpstack_core::numeric::NanAmax;
use qpstack_core::*;
use qpstack_robots::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SEEDS: u64 = 20;
const FD: FdSettings = FdSettings {
    step: 1e-6,
    tolerance: 2e-7,
};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A configuration inside the soft limits (continuous joints in ±π, base in ±2 m).
fn random_q(tree: &KinematicTree, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..tree.dof())
        .map(|i| {
            let l = tree.variable_joint(i).spec.limits;
            let (lo, hi) = (l.soft_lower.max(-3.0), l.soft_upper.min(3.0));
            rng.gen_range(lo..hi)
        })
        .collect()
}

#[test]
fn the_shipped_pr2_has_the_paper_variables_in_order() {
    let tree = pr2().unwrap();
    let names = tree.variable_names();
    assert_eq!(names.len(), 18);
    assert_eq!(
        &names[..4],
        &["base_x", "base_y", "base_yaw", "torso_lift_joint"]
    );
    assert_eq!(names[4], "l_shoulder_pan_joint");
    assert_eq!(names[17], "r_wrist_roll_joint");
    let torso = tree.variable_joint(3).spec.limits;
    assert_eq!(
        (torso.lower, torso.upper, torso.soft_lower, torso.soft_upper),
        (0.0, 0.33, 0.0115, 0.325)
    );
    let pan = tree
        .variable_joint(tree.variable("r_shoulder_pan_joint").unwrap())
        .spec
        .limits;
    assert_eq!(pan.soft_upper, 0.5646018366025517);
    let roll = tree
        .variable_joint(tree.variable("l_forearm_roll_joint").unwrap())
        .spec
        .limits;
    assert!(roll.lower.is_infinite() && roll.velocity == 3.5999999999999996);
    // The paper's 17-DOF model: torso held at 0.2 m.
    let locked = pr2_with(&UrdfOptions {
        mobile_base: true,
        locked: vec![("torso_lift_joint".into(), 0.2)],
    })
    .unwrap();
    assert_eq!(locked.dof(), 17);
    let s = KinematicState::zero(Arc::new(locked));
    let t = s.world_from(s.tree().link(PR2_TORSO).unwrap()).translation;
    assert!((t - nalgebra::Vector3::new(-0.05, 0.0, 0.051 + 0.739675 + 0.2)).norm() < 1e-15);
}

#[test]
fn pr2_jacobians_and_derivatives_match_finite_differences() {
    let tree = Arc::new(pr2().unwrap());
    let arms: Vec<JointGroup> = ["l", "r"]
        .iter()
        .map(|s| {
            let names: Vec<String> = [
                "shoulder_pan",
                "shoulder_lift",
                "upper_arm_roll",
                "elbow_flex",
                "forearm_roll",
                "wrist_flex",
                "wrist_roll",
            ]
            .iter()
            .map(|j| format!("{s}_{j}_joint"))
            .collect();
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            JointGroup::new(&tree, s, &refs).unwrap()
        })
        .collect();
    let all = JointGroup::all(&tree);
    let world = tree.root();
    let torso = tree.link(PR2_TORSO).unwrap();
    let [l, r] = PR2_GRIPPERS.map(|g| tree.link(g).unwrap());
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q = random_q(&tree, &mut rng);
        let cases = [
            (l, world, &all),
            (r, world, &all),
            (l, torso, &arms[0]),
            (r, torso, &arms[1]),
            (r, l, &all),
        ];
        for (frame, reference, group) in cases {
            let result = check_frame_jacobians(&tree, &q, frame, reference, group, FD);
            assert!(
                result.is_ok(),
                "seed {seed}, {} in {}: {result:?}",
                tree.link_name(frame),
                tree.link_name(reference)
            );
        }
    }
}

#[test]
fn pr2_arm_manipulability_gradient_matches_finite_differences() {
    let tree = Arc::new(pr2().unwrap());
    let torso = tree.link(PR2_TORSO).unwrap();
    let tool = tree.link(PR2_GRIPPERS[0]).unwrap();
    let arm = JointGroup::from_variables(&tree, "left", (4..11).collect()).unwrap();
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(50 + seed);
        let q = random_q(&tree, &mut rng);
        let measure = |q: &[f64]| {
            let s = KinematicState::new(tree.clone(), q).unwrap();
            let j = s.jacobian(tool, torso, JacobianKind::Spatial, &arm);
            let d = s.jacobian_derivatives(tool, torso, JacobianKind::Spatial, &arm);
            Manipulability::of_rows(&j, &d, 0..6)
        };
        let m = measure(&q);
        let numeric = numerical_jacobian(
            |x| {
                let mut full = q.clone();
                full[4..11].copy_from_slice(x);
                nalgebra::DVector::from_element(1, measure(&full).value)
            },
            &q[4..11],
            1e-6,
        );
        let analytic = nalgebra::DMatrix::from_row_slice(1, 7, m.gradient.as_slice());
        compare(&analytic, &numeric, 1e-6).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    }
}

#[test]
fn a_second_robot_with_rotated_frames_and_a_mimic_matches_finite_differences() {
    let tree = Arc::new(
        load_urdf(
            &fixture("twist_arm.urdf"),
            &UrdfOptions {
                mobile_base: true,
                locked: vec![],
            },
        )
        .unwrap(),
    );
    // j6 mimics j5: 3 base joints + 5 arm variables.
    assert_eq!(tree.dof(), 8);
    let l1 = tree
        .variable_joint(tree.variable("j1").unwrap())
        .spec
        .limits;
    assert_eq!((l1.soft_lower, l1.soft_upper), (-2.8, 2.8));
    let all = JointGroup::all(&tree);
    let (tool, camera, l3) = (
        tree.link("tool").unwrap(),
        tree.link("camera").unwrap(),
        tree.link("l3").unwrap(),
    );
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(400 + seed);
        let q = random_q(&tree, &mut rng);
        for (frame, reference) in [(tool, tree.root()), (tool, camera), (camera, l3)] {
            let result = check_frame_jacobians(&tree, &q, frame, reference, &all, FD);
            assert!(result.is_ok(), "seed {seed}: {result:?}");
        }
    }
}

/// The full PR2 description (meshes, transmissions, Gazebo tags, sensors,
/// mimic fingers) lives outside the repository, in `shared/` beside it.
fn reference_urdf() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/robots/reference-urdf/pr2_description_1.13.1.urdf");
    p.exists().then_some(p)
}

#[test]
fn the_full_pr2_description_loads_and_agrees_with_the_shipped_model() {
    let Some(path) = reference_urdf() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have shared/robots/reference-urdf beside the checkout"
        );
        eprintln!("skipped: no shared/robots/reference-urdf beside the checkout");
        return;
    };
    let full = load_urdf(
        &path,
        &UrdfOptions {
            mobile_base: true,
            locked: vec![],
        },
    )
    .unwrap();
    let ours = Arc::new(pr2().unwrap());
    // Lock everything the shipped model does not have.
    let keep = ours.variable_names();
    let mut full = full;
    let extra: Vec<String> = full
        .variable_names()
        .into_iter()
        .filter(|n| !keep.contains(n))
        .map(String::from)
        .collect();
    assert!(extra.iter().any(|n| n == "l_gripper_l_finger_joint") && extra.len() > 10);
    for name in &extra {
        full = full.lock_joint(name, 0.0).unwrap();
    }
    let mut sorted = full.variable_names();
    sorted.sort();
    let mut expected = keep.clone();
    expected.sort();
    assert_eq!(sorted, expected);
    let full = Arc::new(full);
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(900 + seed);
        let q = random_q(&ours, &mut rng);
        // Same joint values by name (the full description lists the right arm first).
        let q_full: Vec<f64> = full
            .variable_names()
            .iter()
            .map(|n| q[ours.variable(n).unwrap()])
            .collect();
        let (a, b) = (
            KinematicState::new(ours.clone(), &q).unwrap(),
            KinematicState::new(full.clone(), &q_full).unwrap(),
        );
        for g in PR2_GRIPPERS {
            let (pa, pb) = (
                a.world_from(ours.link(g).unwrap()),
                b.world_from(full.link(g).unwrap()),
            );
            assert!(
                (pa.translation - pb.translation).nan_amax() < 1e-12,
                "seed {seed} {g}"
            );
            assert!(
                (pa.rotation.matrix() - pb.rotation.matrix()).nan_amax() < 1e-12,
                "seed {seed} {g}"
            );
        }
    }
}

#[test]
fn bad_urdfs_get_errors_that_name_the_element() {
    let parse = |body: &str| {
        parse_urdf(
            &format!("<robot name=\"t\">{body}</robot>"),
            "test.urdf",
            &UrdfOptions::default(),
        )
    };
    let link = |n: &str| format!("<link name=\"{n}\"/>");
    let joint = |n: &str, t: &str, p: &str, c: &str, extra: &str| {
        format!("<joint name=\"{n}\" type=\"{t}\"><parent link=\"{p}\"/><child link=\"{c}\"/>{extra}</joint>")
    };
    let msg = |r: Result<KinematicTree, UrdfError>| r.expect_err("must fail").to_string();

    assert!(msg(parse_urdf(
        "<robot><link",
        "broken.urdf",
        &UrdfOptions::default()
    ))
    .contains("broken.urdf"));
    let missing = msg(parse(&(link("a") + &joint("j", "fixed", "a", "ghost", ""))));
    assert!(
        missing.contains("`j`") && missing.contains("ghost"),
        "{missing}"
    );
    let cycle = msg(parse(
        &(link("a")
            + &link("b")
            + &joint("j1", "fixed", "a", "b", "")
            + &joint("j2", "fixed", "b", "a", "")),
    ));
    assert!(cycle.contains("tree"), "{cycle}");
    let zero = msg(parse(&(link("a") + &link("b") + &joint("j", "revolute", "a", "b", "<axis xyz=\"0 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>"))));
    assert!(zero.contains("`j`") && zero.contains("axis"), "{zero}");
    let floating = msg(parse(
        &(link("a") + &link("b") + &joint("f", "floating", "a", "b", "")),
    ));
    assert!(
        floating.contains("`f`") && floating.contains("floating"),
        "{floating}"
    );
    let nan = msg(parse(
        &(link("a") + &link("b") + &joint("j", "fixed", "a", "b", "<origin xyz=\"0 nan 0\"/>")),
    ));
    assert!(nan.contains("`j`"), "{nan}");
    let unknown = msg(by_name("atlas"));
    assert!(unknown.contains("pr2"), "{unknown}");
    let io = msg(load_urdf(
        Path::new("/nonexistent/robot.urdf"),
        &UrdfOptions::default(),
    ));
    assert!(io.contains("/nonexistent/robot.urdf"), "{io}");
}

/// Loading keeps one index per link for its path to the root, so a
/// 100,000-joint chain loads in memory linear in its size (a path per link
/// would be 5·10⁹ entries and abort), and Jacobians at its far end are right.
#[test]
fn a_hundred_thousand_joint_chain_loads_and_its_far_end_jacobians_match_finite_differences() {
    use qpstack_robots::synthetic::{serial_chain_urdf, SERIAL_CHAIN_TIP};
    let n = 100_000;
    let tree = parse_urdf(&serial_chain_urdf(n), "chain", &UrdfOptions::default()).unwrap();
    assert_eq!(tree.dof(), n);
    let tree = Arc::new(tree);
    let tip = tree.link(SERIAL_CHAIN_TIP).unwrap();
    let near = tree.link("l99994").unwrap();
    let chain = SerialChain::new(&tree, "l99994", SERIAL_CHAIN_TIP).unwrap();
    assert_eq!(chain.group().len(), 6);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    for (frame, reference) in [(tip, near), (near, tip)] {
        let result = check_frame_jacobians(&tree, &q, frame, reference, chain.group(), FD);
        assert!(result.is_ok(), "{result:?}");
    }
}

#[test]
fn a_urdf_nested_too_deep_is_refused_not_a_stack_overflow() {
    let deep = format!(
        "<robot name=\"x\"><link name=\"a\"/>{}{}</robot>",
        "<g>".repeat(200_000),
        "</g>".repeat(200_000)
    );
    let err = qpstack_robots::parse_urdf(&deep, "deep", &Default::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("nested more than 64 deep"), "{err}");
    // Comments, declarations, CDATA and empty elements open nothing.
    let shallow = format!(
        "<?xml version=\"1.0\"?><!DOCTYPE robot><robot name=\"x\">{}<!-- <a><a> -->\
         <![CDATA[<b><b>]]><link name=\"a\"/></robot>",
        "<material name=\"m\"/>".repeat(100)
    );
    let tree = qpstack_robots::parse_urdf(&shallow, "shallow", &Default::default()).unwrap();
    assert_eq!(tree.links().len(), 1);
}
