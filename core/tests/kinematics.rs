//! Jacobians, their derivatives, manipulability, chains and virtual chains
//! against finite differences and closed forms, on a branching test robot
//! with rotated joint frames, a prismatic joint and a mimic joint.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{DMatrix, DVector, Rotation3, Vector3};
use qpstack_core::fd::{
    check_frame_jacobians, compare, numerical_jacobian, numerical_twist_jacobian, to_dmatrix,
    FdSettings,
};
use qpstack_core::numeric::NanAmax;
use qpstack_core::tree::MimicSpec;
use qpstack_core::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

const SEEDS: u64 = 24;

/// A trunk with two 4-joint branches; origins with random rpy and offsets.
fn branching_robot(rng: &mut ChaCha8Rng) -> Arc<KinematicTree> {
    let mut links = vec!["base".to_string(), "trunk".to_string()];
    let mut joints = Vec::new();
    let origin = |rng: &mut ChaCha8Rng| {
        Pose::from_xyz_rpy(
            [
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(0.0..0.4),
            ],
            [
                rng.gen_range(-1.5..1.5),
                rng.gen_range(-1.5..1.5),
                rng.gen_range(-1.5..1.5),
            ],
        )
    };
    joints.push(JointSpec::new(
        "lift",
        JointKind::Prismatic,
        "base",
        "trunk",
        origin(rng),
        Vector3::new(0.1, 0.2, 1.0),
    ));
    for side in ["a", "b"] {
        let mut parent = "trunk".to_string();
        for k in 0..4 {
            let child = format!("{side}{k}");
            let axis = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let kind = if k == 2 {
                JointKind::Continuous
            } else {
                JointKind::Revolute
            };
            joints.push(JointSpec::new(
                &format!("{side}_j{k}"),
                kind,
                &parent,
                &child,
                origin(rng),
                axis,
            ));
            links.push(child.clone());
            parent = child;
        }
        let tool = format!("{side}_tool");
        joints.push(JointSpec::new(
            &format!("{side}_tool_joint"),
            JointKind::Fixed,
            &parent,
            &tool,
            origin(rng),
            Vector3::x(),
        ));
        links.push(tool);
    }
    // b_j3 mimics a_j1.
    joints[8].mimic = Some(MimicSpec {
        joint: "a_j1".into(),
        multiplier: -0.7,
        offset: 0.2,
    });
    Arc::new(KinematicTree::new(&links, joints).expect("test robot is valid"))
}

fn random_q(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect()
}

#[test]
fn jacobians_and_their_derivatives_match_finite_differences() {
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tree = branching_robot(&mut rng);
        let q = random_q(&mut rng, tree.dof());
        let all = JointGroup::all(&tree);
        let reversed =
            JointGroup::from_variables(&tree, "reversed", (0..tree.dof()).rev().collect()).unwrap();
        let pairs = [
            ("a_tool", "base"),
            ("b_tool", "trunk"),
            ("a_tool", "b2"),
            ("b1", "a_tool"),
        ];
        for (frame, reference) in pairs {
            let (f, r) = (tree.link(frame).unwrap(), tree.link(reference).unwrap());
            for group in [&all, &reversed] {
                let err = check_frame_jacobians(
                    &tree,
                    &q,
                    f,
                    r,
                    group,
                    FdSettings {
                        step: 1e-6,
                        tolerance: 2e-7,
                    },
                );
                assert!(err.is_ok(), "seed {seed}, {frame} in {reference}: {err:?}");
            }
        }
    }
}

#[test]
fn kinds_are_related_by_the_adjoint() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let tree = branching_robot(&mut rng);
    let s = KinematicState::new(tree.clone(), &random_q(&mut rng, tree.dof())).unwrap();
    let all = JointGroup::all(&tree);
    let (f, r) = (tree.link("a_tool").unwrap(), tree.link("trunk").unwrap());
    let g = s.relative_pose(r, f);
    let spatial = s.jacobian(f, r, JacobianKind::Spatial, &all);
    let body = s.jacobian(f, r, JacobianKind::Body, &all);
    // Appendix I: J_bv = Ad_{g_bv} J^v_bv.
    assert!((g.adjoint() * &body - &spatial).nan_amax() < 1e-12);
}

#[test]
fn manipulability_gradient_matches_finite_differences() {
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let tree = branching_robot(&mut rng);
        let q = random_q(&mut rng, tree.dof());
        let tool = tree.link("a_tool").unwrap();
        let trunk = tree.link("trunk").unwrap();
        let arm = JointGroup::new(&tree, "arm", &["a_j0", "a_j1", "a_j2", "a_j3"]).unwrap();
        let measure = |q: &[f64], rows: std::ops::Range<usize>| {
            let s = KinematicState::new(tree.clone(), q).unwrap();
            let j = s.jacobian(tool, trunk, JacobianKind::OriginAligned, &arm);
            let d = s.jacobian_derivatives(tool, trunk, JacobianKind::OriginAligned, &arm);
            Manipulability::of_rows(&j, &d, rows)
        };
        // 4 joints: the 3-row translational measure is the non-degenerate one.
        let m = measure(&q, 0..3);
        assert!(m.value > 0.0);
        let numeric = numerical_jacobian(
            |x| {
                let mut full = q.clone();
                for (c, &v) in arm.variables().iter().enumerate() {
                    full[v] = x[c];
                }
                DVector::from_element(1, measure(&full, 0..3).value)
            },
            arm.gather(&q).as_slice(),
            1e-6,
        );
        let analytic = DMatrix::from_row_slice(1, 4, m.gradient.as_slice());
        compare(&analytic, &numeric, 1e-7).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    }
}

#[test]
fn manipulability_of_a_known_jacobian() {
    // J = diag(2, 3) padded: √det(JJᵀ) = 6 and the gradient follows dJ.
    let j = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 3.0]);
    let d = vec![
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]),
        DMatrix::zeros(2, 2),
    ];
    let m = Manipulability::new(&j, &d);
    assert!((m.value - 6.0).abs() < 1e-12);
    // d/dε √det(diag(2+ε,3)²) = 3.
    assert!((m.gradient[0] - 3.0).abs() < 1e-12 && m.gradient[1] == 0.0);
    // Singular: value 0, zero gradient, no NaN.
    let s = Manipulability::new(&DMatrix::zeros(2, 2), &d);
    assert_eq!(s.value, 0.0);
    assert!(s.gradient.iter().all(|g| *g == 0.0));
}

#[test]
fn branch_jacobian_is_the_concatenation_of_its_parts() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let tree = branching_robot(&mut rng);
    let s = KinematicState::new(tree.clone(), &random_q(&mut rng, tree.dof())).unwrap();
    let common = SerialChain::new(&tree, "base", "trunk").unwrap();
    let arm = SerialChain::new(&tree, "trunk", "a_tool").unwrap();
    let branch = SerialChain::new(&tree, "base", "a_tool").unwrap();
    // B_1 = [J_bt, Ad_{g_bt} J_te1] (Sec. II-D).
    let b1 = concatenate(
        &common.jacobian(&s, JacobianKind::Spatial),
        &common.pose(&s),
        &arm.jacobian(&s, JacobianKind::Spatial),
    );
    assert_eq!(branch.group().len(), 5);
    assert!((b1 - branch.jacobian(&s, JacobianKind::Spatial)).nan_amax() < 1e-12);
}

#[test]
fn virtual_chain_jacobian_derivatives_and_inverse() {
    let vkc = VirtualChain::prismatic_spherical("vkc");
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(200 + seed);
        let mut chi: Vec<f64> = random_q(&mut rng, 6);
        chi[4] = rng.gen_range(-1.4..1.4); // away from the pitch singularity
        let x = chi.clone();
        for kind in [
            JacobianKind::Spatial,
            JacobianKind::OriginAligned,
            JacobianKind::Body,
        ] {
            let analytic = to_dmatrix(&vkc.jacobian(&chi, kind).unwrap());
            let numeric = numerical_twist_jacobian(|c| vkc.forward(c).unwrap(), &x, 1e-6, kind);
            compare(&analytic, &numeric, 1e-7)
                .unwrap_or_else(|e| panic!("seed {seed} {kind:?}: {e}"));
            let d = vkc.jacobian_derivatives(&chi, kind).unwrap();
            let numeric = numerical_jacobian(
                |c| DVector::from_column_slice(vkc.jacobian(c, kind).unwrap().as_slice()),
                &x,
                1e-6,
            );
            for (k, dk) in d.iter().enumerate() {
                let n = DMatrix::from_column_slice(6, 6, numeric.column(k).as_slice());
                compare(&to_dmatrix(dk), &n, 1e-7)
                    .unwrap_or_else(|e| panic!("seed {seed} d{k}: {e}"));
            }
        }
        // IK ∘ FK = id (angles continue from the previous χ).
        let g = vkc.forward(&chi).unwrap();
        let back = vkc.inverse(&g, Some(&chi)).unwrap();
        assert!(
            (back - DVector::from_vec(chi.clone())).nan_amax() < 1e-9,
            "seed {seed}"
        );
        // Reproduction note 6: (9) of J_tv is |cos χ_pitch|.
        let j = vkc.jacobian(&chi, JacobianKind::Spatial).unwrap();
        let m = Manipulability::new(&to_dmatrix(&j), &[]);
        assert!((m.value - chi[4].cos().abs()).abs() < 1e-10);
    }
}

#[test]
fn inverse_needs_the_closed_form_layout() {
    let j = VirtualJoint {
        name: "x".into(),
        kind: VirtualJointKind::Prismatic,
        axis: Vector3::x(),
        limits: JointLimits::unlimited(),
    };
    let vkc = VirtualChain::new("one", vec![j]).unwrap();
    assert!(matches!(
        vkc.inverse(&Pose::identity(), None),
        Err(KinematicsError::NoClosedFormInverse(_))
    ));
    assert!(matches!(
        vkc.forward(&[f64::NAN]),
        Err(KinematicsError::NonFinite(_))
    ));
}

#[test]
fn extended_chain_jacobian_is_the_velocity_of_the_virtual_end_effector() {
    let vkc = VirtualChain::prismatic_spherical("vkc");
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(300 + seed);
        let tree = branching_robot(&mut rng);
        let q = random_q(&mut rng, tree.dof());
        let chi = random_q(&mut rng, 6);
        // The common serial chain base → a1 (3 variables).
        let real = SerialChain::new(&tree, "base", "a1").unwrap();
        let ext = ExtendedChain::new(real.clone(), vkc.clone());
        let state = KinematicState::new(tree.clone(), &q).unwrap();
        let nr = real.group().len();
        let mut x: Vec<f64> = real.group().gather(&q).iter().copied().collect();
        x.extend(&chi);
        let pose_at = |x: &[f64]| {
            let mut full = q.clone();
            for (c, &v) in real.group().variables().iter().enumerate() {
                full[v] = x[c];
            }
            let s = KinematicState::new(tree.clone(), &full).unwrap();
            ext.pose(&s, &x[nr..]).unwrap()
        };
        for kind in [JacobianKind::Spatial, JacobianKind::OriginAligned] {
            let c = to_dmatrix(&ext.jacobian(&state, &chi, kind).unwrap());
            let numeric = numerical_twist_jacobian(pose_at, &x, 1e-6, kind);
            compare(&c, &numeric, 1e-7).unwrap_or_else(|e| panic!("seed {seed} {kind:?}: {e}"));
        }
    }
}

#[test]
fn virtual_end_effector_is_the_midpoint_with_the_half_rotation() {
    let e1 = Pose::from_xyz_rpy([0.5, 0.3, 1.0], [0.1, 0.2, 0.3]);
    let e2 = Pose::from_xyz_rpy([0.5, -0.3, 1.0], [0.1, 0.2, 0.3 + 1.2]);
    let (fv, half) = virtual_end_effector(&e1, &e2, None);
    assert!((fv.translation - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-15);
    // Going from F_e1 to F_v is the same rotation as going from F_v to F_e2.
    let a = e1.rotation.inverse() * fv.rotation;
    let b = fv.rotation.inverse() * e2.rotation;
    assert!((a.matrix() - b.matrix()).nan_amax() < 1e-12);
    assert!((half.matrix() - a.matrix()).nan_amax() < 1e-15);
    // Facing grippers (a relative half turn) stay continuous when tracked.
    let facing = Pose::new(
        e1.rotation * Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        e2.translation,
    );
    let (_, h0) = virtual_end_effector(&e1, &facing, None);
    let (_, h1) = virtual_end_effector(&e1, &facing, Some(&h0));
    assert!((h0.matrix() - h1.matrix()).nan_amax() < 1e-12);
}
