//! The kinematics hot path of one PR2 control tick: update the 17-DOF state
//! (torso locked) and compute both gripper Jacobians (world-aligned, all columns).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a bench harness

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::Matrix6xX;
use qpstack_core::{JacobianKind, JointGroup, KinematicState};
use qpstack_robots::{pr2_with, UrdfOptions, PR2_GRIPPERS, PR2_TORSO_HEIGHT};
use std::sync::Arc;

fn pr2_tick(c: &mut Criterion) {
    let options = UrdfOptions {
        mobile_base: true,
        locked: vec![("torso_lift_joint".into(), PR2_TORSO_HEIGHT)],
    };
    let tree = Arc::new(pr2_with(&options).expect("shipped PR2 loads"));
    let all = JointGroup::all(&tree);
    let [left, right] = PR2_GRIPPERS.map(|g| tree.link(g).expect("shipped gripper frame"));
    let q: Vec<f64> = (0..tree.dof()).map(|i| 0.1 * i as f64 - 0.8).collect();
    let mut state = KinematicState::new(tree.clone(), &q).expect("valid configuration");
    let (mut jl, mut jr) = (Matrix6xX::zeros(all.len()), Matrix6xX::zeros(all.len()));
    let mut qk = q.clone();
    let mut k = 0.0;
    c.bench_function("pr2_update_and_two_gripper_jacobians", |b| {
        b.iter(|| {
            // A fresh configuration each tick, without allocating.
            k += 1e-6;
            qk[3] = q[3] + k;
            state.update(black_box(&qk)).expect("finite configuration");
            let root = tree.root();
            state
                .jacobian_into(left, root, JacobianKind::OriginAligned, &all, &mut jl)
                .expect("sized");
            state
                .jacobian_into(right, root, JacobianKind::OriginAligned, &all, &mut jr)
                .expect("sized");
            black_box((&jl, &jr));
        })
    });
}

criterion_group!(benches, pr2_tick);
criterion_main!(benches);
