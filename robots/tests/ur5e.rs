//! The shipped UR5e: its tool pose against an independent standard-DH forward
//! kinematics from Universal Robots' table, its joints and limits, its default
//! options in `by_name`, and its Jacobians against finite differences.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{Matrix3, Matrix4, Vector3};
use qpstack_core::fd::{check_frame_jacobians, FdSettings};
use qpstack_core::numeric::NanAmax;
use qpstack_core::*;
use qpstack_robots::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::sync::Arc;

const SEEDS: u64 = 20;
const FD: FdSettings = FdSettings {
    step: 1e-6,
    tolerance: 2e-7,
};

/// Universal Robots' UR5e DH table ("Parameters for calculations of kinematics
/// and dynamics"): (a, d, alpha) per joint, theta = q.
const DH: [(f64, f64, f64); 6] = [
    (0.0, 0.1625, FRAC_PI_2),
    (-0.425, 0.0, 0.0),
    (-0.3922, 0.0, 0.0),
    (0.0, 0.1333, FRAC_PI_2),
    (0.0, 0.0997, -FRAC_PI_2),
    (0.0, 0.0996, 0.0),
];

/// Standard DH: Rot_z(theta)·Trans_z(d)·Trans_x(a)·Rot_x(alpha), as one 4×4 matrix.
fn dh(theta: f64, a: f64, d: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// The base-to-flange transform of the DH chain.
fn dh_tool(q: &[f64]) -> Matrix4<f64> {
    DH.iter()
        .zip(q)
        .fold(Matrix4::identity(), |t, (&(a, d, alpha), &theta)| {
            t * dh(theta, a, d, alpha)
        })
}

/// The loaded tree's tool0 pose in base_link, as (rotation, translation).
fn tree_tool(tree: &Arc<KinematicTree>, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
    let s = KinematicState::new(tree.clone(), q).unwrap();
    let p = s.relative_pose(
        tree.link("base_link").unwrap(),
        tree.link(UR5E_TOOL).unwrap(),
    );
    (*p.rotation.matrix(), p.translation)
}

fn assert_matches_dh(tree: &Arc<KinematicTree>, q: &[f64], what: &str) {
    let t = dh_tool(q);
    let (r, p) = tree_tool(tree, q);
    let dp = (p - t.fixed_view::<3, 1>(0, 3)).nan_amax();
    let dr = (r - t.fixed_view::<3, 3>(0, 0)).nan_amax();
    assert!(dp < 1e-9, "{what}: position off by {dp:e} at q = {q:?}");
    assert!(dr < 1e-9, "{what}: rotation off by {dr:e} at q = {q:?}");
}

#[test]
fn tool0_is_the_dh_flange_at_zero_and_at_random_configurations() {
    let tree = Arc::new(ur5e().unwrap());
    assert_eq!(tree.root(), tree.link("base_link").unwrap());
    // q = 0, by hand: the arm stretched along −x, flange pointing along −y.
    let (r, p) = tree_tool(&tree, &[0.0; 6]);
    assert!(
        (p - Vector3::new(-0.8172, -0.2329, 0.0628)).nan_amax() < 1e-12,
        "{p}"
    );
    let expected = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    assert!((r - expected).nan_amax() < 1e-12, "{r}");
    assert_matches_dh(&tree, &[0.0; 6], "q = 0");
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let q: Vec<f64> = (0..6).map(|_| rng.gen_range(-TAU..TAU)).collect();
        assert_matches_dh(&tree, &q, &format!("seed {seed}"));
    }
    // The comparison can fail: one wrong DH length moves the flange.
    let q = [0.3, -1.1, 0.7, 0.2, -0.4, 0.9];
    let mut t = Matrix4::identity();
    for (i, (&(a, d, alpha), &theta)) in DH.iter().zip(&q).enumerate() {
        let a = if i == 1 { a + 1e-6 } else { a };
        t *= dh(theta, a, d, alpha);
    }
    let (_, p) = tree_tool(&tree, &q);
    assert!((p - t.fixed_view::<3, 1>(0, 3)).nan_amax() > 1e-7);
}

#[test]
fn the_six_joints_have_the_published_names_order_and_limits() {
    let tree = ur5e().unwrap();
    assert_eq!(tree.dof(), 6);
    assert_eq!(tree.variable_names(), UR5E_JOINTS);
    assert_eq!(
        UR5E_JOINTS,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    for i in 0..6 {
        let joint = tree.variable_joint(i);
        let l = joint.spec.limits;
        // ±360° and 180°/s; no safety controller, so the soft limits are the hard ones.
        assert_eq!((l.lower, l.upper), (-TAU, TAU), "{}", joint.spec.name);
        assert_eq!(
            (l.soft_lower, l.soft_upper),
            (-TAU, TAU),
            "{}",
            joint.spec.name
        );
        assert_eq!(l.velocity, PI, "{}", joint.spec.name);
        assert_eq!(l.velocity.to_degrees(), 180.0, "{}", joint.spec.name);
    }
    for link in [
        "base_link",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
        UR5E_TOOL,
    ] {
        assert!(tree.link(link).is_ok(), "{link}");
    }
    // Effort is not kept in the tree: read it from the URDF text.
    let robot = urdf_rs::read_from_string(UR5E_URDF).unwrap();
    let efforts: Vec<(String, f64)> = robot
        .joints
        .iter()
        .filter(|j| !matches!(j.joint_type, urdf_rs::JointType::Fixed))
        .map(|j| (j.name.clone(), j.limit.effort))
        .collect();
    let expected: Vec<(String, f64)> = UR5E_JOINTS
        .iter()
        .zip([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
        .map(|(n, e)| (n.to_string(), e))
        .collect();
    assert_eq!(efforts, expected);
}

#[test]
fn by_name_gives_each_robot_its_own_default_base() {
    let arm = by_name("ur5e").unwrap();
    assert_eq!(arm.dof(), 6);
    assert_eq!(arm.variable_names(), UR5E_JOINTS);
    let pr2 = by_name("pr2").unwrap();
    assert_eq!(pr2.dof(), 18);
    assert_eq!(
        &pr2.variable_names()[..3],
        &["base_x", "base_y", "base_yaw"]
    );
    assert_eq!(pr2.variable_names(), pr2::pr2().unwrap().variable_names());
    assert!(SHIPPED.contains(&"ur5e") && SHIPPED.contains(&"pr2"));
    assert!(default_options("pr2").unwrap().mobile_base);
    assert!(!default_options("ur5e").unwrap().mobile_base);
    // Explicit options replace the defaults.
    let mobile = by_name_with(
        "ur5e",
        &UrdfOptions {
            mobile_base: true,
            locked: vec![("wrist_3_joint".into(), 0.5)],
        },
    )
    .unwrap();
    assert_eq!(
        mobile.variable_names(),
        [
            "base_x",
            "base_y",
            "base_yaw",
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint"
        ]
    );
    let unknown = by_name("ur10e").expect_err("not shipped").to_string();
    assert!(unknown.contains("pr2, ur5e"), "{unknown}");
    assert!(default_options("ur10e").is_err());
}

#[test]
fn ur5e_jacobians_and_derivatives_match_finite_differences() {
    let tree = Arc::new(ur5e().unwrap());
    let all = JointGroup::all(&tree);
    let wrist = JointGroup::new(
        &tree,
        "wrist",
        &["wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
    )
    .unwrap();
    let tool = tree.link(UR5E_TOOL).unwrap();
    let forearm = tree.link("forearm_link").unwrap();
    let upper = tree.link("upper_arm_link").unwrap();
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(1100 + seed);
        let q: Vec<f64> = (0..6).map(|_| rng.gen_range(-3.0..3.0)).collect();
        let cases = [
            (tool, tree.root(), &all),
            (tool, forearm, &wrist),
            (upper, tool, &all),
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

/// The URDF without its `<inertial>` elements: the kinematic description alone.
fn without_inertials(urdf: &str) -> String {
    let mut out = String::new();
    let mut rest = urdf;
    while let Some(start) = rest.find("<inertial>") {
        out.push_str(&rest[..start]);
        let end = rest[start..]
            .find("</inertial>")
            .expect("every <inertial> closes")
            + start;
        rest = &rest[end + "</inertial>".len()..];
    }
    out.push_str(rest);
    out
}

#[test]
fn the_inertials_leave_every_link_pose_bit_identical() {
    let bare = without_inertials(UR5E_URDF);
    assert!(!bare.contains("<inertial>") && UR5E_URDF.matches("<inertial>").count() == 6);
    let with = Arc::new(ur5e().unwrap());
    let without = Arc::new(parse_urdf(&bare, "bare ur5e.urdf", &ur5e_options()).unwrap());
    let names = |t: &KinematicTree| t.links().iter().map(|l| l.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&with), names(&without));
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(2000 + seed);
        let q: Vec<f64> = (0..6).map(|_| rng.gen_range(-TAU..TAU)).collect();
        let (a, b) = (
            KinematicState::new(with.clone(), &q).unwrap(),
            KinematicState::new(without.clone(), &q).unwrap(),
        );
        for name in names(&with) {
            let (pa, pb) = (
                a.world_from(with.link(&name).unwrap()),
                b.world_from(without.link(&name).unwrap()),
            );
            // Bit for bit: the same numbers, not merely close ones.
            assert_eq!(pa.translation, pb.translation, "{name} at {q:?}");
            assert_eq!(pa.rotation, pb.rotation, "{name} at {q:?}");
        }
    }
}

#[test]
fn the_inertials_carry_the_published_masses_and_centres_of_mass() {
    // Universal Robots' UR5e table: mass and centre of mass in DH frame i.
    let published: [(&str, f64, [f64; 3]); 6] = [
        ("shoulder_link", 3.761, [0.0, -0.02561, 0.00193]),
        ("upper_arm_link", 8.058, [0.2125, 0.0, 0.11336]),
        ("forearm_link", 2.846, [0.15, 0.0, 0.0265]),
        ("wrist_1_link", 1.37, [0.0, -0.0018, 0.01634]),
        ("wrist_2_link", 1.3, [0.0, 0.0018, 0.01634]),
        ("wrist_3_link", 0.365, [0.0, 0.0, -0.001159]),
    ];
    let robot = urdf_rs::read_from_string(UR5E_URDF).unwrap();
    for (i, (name, mass, c_dh)) in published.iter().enumerate() {
        let link = robot.links.iter().find(|l| l.name == *name).unwrap();
        let inertial = &link.inertial;
        assert_eq!(inertial.mass.value, *mass, "{name}");
        // DH frame i is the link's frame times the next joint's origin
        // (a, 0, d)·Rot_x(alpha): the centre of mass read back into DH frame i.
        let (a, d, alpha) = DH[i];
        let c = Vector3::from(inertial.origin.xyz.0) - Vector3::new(a, 0.0, d);
        let back = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), -alpha) * c;
        assert!(
            (back - Vector3::from(*c_dh)).nan_amax() < 1e-12,
            "{name}: {back} is not {c_dh:?}"
        );
        let m = &inertial.inertia;
        // A solid cylinder's tensor: positive, diagonal, the triangle inequality.
        let (x, y, z) = (m.ixx, m.iyy, m.izz);
        assert!(x > 0.0 && y > 0.0 && z > 0.0 && x + y >= z && y + z >= x && x + z >= y);
        assert_eq!((m.ixy, m.ixz, m.iyz), (0.0, 0.0, 0.0));
    }
}
