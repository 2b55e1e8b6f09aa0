//! A PR2 world with a virtual chain at the grippers' midpoint, for the tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{AttachedChain, KinematicState, VirtualChain, World};
use qpstack_robots::{pr2_with, UrdfOptions, PR2_GRIPPERS, PR2_TORSO, PR2_TORSO_HEIGHT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// The 17-variable PR2 (torso locked) at a random configuration inside the
/// soft limits, with the prismatic-spherical VKC on the torso at `F_v`.
pub fn pr2_world(seed: u64) -> World {
    let opts = UrdfOptions {
        mobile_base: true,
        locked: vec![("torso_lift_joint".into(), PR2_TORSO_HEIGHT)],
    };
    let tree = Arc::new(pr2_with(&opts).unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q: Vec<f64> = (0..tree.dof())
        .map(|i| {
            let l = tree.variable_joint(i).spec.limits;
            let (lo, hi) = if l.soft_lower.is_finite() {
                (l.soft_lower, l.soft_upper)
            } else {
                (-3.0, 3.0)
            };
            lo + (hi - lo) * rng.gen_range(0.1..0.9)
        })
        .collect();
    let state = KinematicState::new(tree.clone(), &q).unwrap();
    let torso = tree.link(PR2_TORSO).unwrap();
    let e1 = state.relative_pose(torso, tree.link(PR2_GRIPPERS[0]).unwrap());
    let e2 = state.relative_pose(torso, tree.link(PR2_GRIPPERS[1]).unwrap());
    let (fv, _) = virtual_end_effector(&e1, &e2, None);
    let chain = VirtualChain::prismatic_spherical("vkc");
    let chi = chain.inverse(&fv, None).unwrap();
    World::new(
        state,
        vec![AttachedChain {
            chain,
            attach: torso,
            chi,
        }],
    )
    .unwrap()
}
