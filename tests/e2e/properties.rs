//! Properties over randomised closed loops: whatever the start (the UR5e's
//! anywhere within its limits, the PR2's within 0.5 rad of its grasp pose),
//! the targets, the wrenches and NaN bursts in the measurements,
//! the integrated motion never leaves the hard joint-position and velocity
//! limits, a NaN input gives an error whose answer is the stop command, the
//! controller recovers on the next good input, and nothing panics.

use crate::load;
use nalgebra::{DVector, Vector6};
use proptest::prelude::*;
use qpstack_core::numeric::nan_max;
use qpstack_core::{Pose, Twist};
use qpstack_specs::controller::Controller;
use qpstack_specs::registry::Registry;

/// One randomised closed loop of `ticks` ticks: the controller's command
/// integrated at `dt`, NaN in `q` on the ticks of `nan_ticks`. Returns the
/// worst excess over the position limits (rad or m) and over the velocity
/// limits, relative to `1 + limit` (the backends hold a row to 1e-7 of its
/// terms: the dense method's primal tolerance).
fn closed_loop(
    c: &mut Controller,
    q0: DVector<f64>,
    dt: f64,
    ticks: usize,
    nan_ticks: &[usize],
    mut before: impl FnMut(&mut Controller, f64),
    wrench: impl Fn(f64) -> Vector6<f64>,
) -> (f64, f64) {
    let tree = c.world().state.tree().clone();
    let mut q = q0;
    let (mut over_q, mut over_v) = (0.0f64, 0.0f64);
    for k in 0..ticks {
        let t = k as f64 * dt;
        before(c, t);
        let command = if nan_ticks.contains(&k) {
            let mut bad = q.clone();
            let i = k % bad.len();
            bad[i] = f64::NAN;
            let h = wrench(t);
            assert!(c.step(bad.as_slice(), t, Some(&h)).is_err(), "NaN refused");
            c.stop_command()
        } else {
            c.step(q.as_slice(), t, Some(&wrench(t)))
                .unwrap_or_else(|e| panic!("tick {k} after good input: {e}"))
                .joint_velocities()
        };
        for i in 0..tree.dof() {
            let l = tree.variable_joint(i).spec.limits;
            // (an unlimited joint, the PR2's base, has nothing to exceed)
            if l.velocity.is_finite() {
                let excess = (command[i].abs() - l.velocity) / (1.0 + l.velocity);
                over_v = nan_max(over_v, excess);
            }
        }
        q += &command * dt;
        for i in 0..tree.dof() {
            let l = tree.variable_joint(i).spec.limits;
            over_q = nan_max(nan_max(over_q, l.lower - q[i]), q[i] - l.upper);
        }
    }
    (over_q, over_v)
}

/// Cases per property: 64, or `QPSTACK_PROPERTY_CASES` (a seeded long run
/// locally: `QPSTACK_PROPERTY_CASES=5000 cargo test -p qpstack-e2e properties`).
fn cases() -> u32 {
    std::env::var("QPSTACK_PROPERTY_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64)
}

proptest! {
    // Seeded: the same cases on every machine, every run.
    #![proptest_config(ProptestConfig {
        cases: cases(),
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261216),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// The UR5e chasing random targets from random starts anywhere within
    /// its ±2π limits (0.8 s at up to π rad/s reaches them from the outer
    /// 2.5 rad), NaN bursts in its measurements: never past ±2π or π rad/s.
    /// It can fail: with `JointLimits::value`'s upper row shifted by 0.5 rad
    /// (tasks/src/limits.rs) it fails in its first cases.
    #[test]
    fn the_ur5e_stays_within_its_hard_limits_and_recovers_from_nan(
        start in proptest::collection::vec(-6.2f64..6.2, 6),
        target in proptest::collection::vec(-0.6f64..0.6, 3),
        speed in proptest::collection::vec(-0.5f64..0.5, 3),
        nan_ticks in proptest::collection::vec(0usize..400, 0..8),
    ) {
        let spec = load("ur5e_circle", &[]);
        let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
        let tool = c.target("tool").unwrap();
        let q0 = DVector::from_vec(start);
        let (over_q, over_v) = closed_loop(
            &mut c,
            q0,
            0.002,
            400,
            &nan_ticks,
            |c, t| {
                // A target that runs far out of reach, fast.
                let p = nalgebra::Vector3::new(target[0], target[1], target[2] + 0.3)
                    + nalgebra::Vector3::new(speed[0], speed[1], speed[2]) * t;
                let pose = Pose::new(nalgebra::Rotation3::identity(), p);
                let twist = Twist::new(speed[0], speed[1], speed[2], 0.0, 0.0, 0.0);
                c.set_target(tool, &pose, &twist).unwrap();
            },
            |_| Vector6::zeros(),
        );
        prop_assert!(over_q <= 1e-9, "position limit exceeded by {over_q}");
        prop_assert!(over_v <= 1e-7, "velocity limit exceeded by {over_v} (relative)");
    }

    /// The PR2 under the VKC controller from random starts (each arm joint
    /// up to 0.5 rad from the grasp pose, kept inside its hard limits), with
    /// random wrenches and NaN bursts: the commands never exceed the velocity
    /// limits, the arms never their hard position limits. It can fail: with
    /// `JointLimits::value`'s upper row shifted by 0.5 rad
    /// (tasks/src/limits.rs) it fails in its first cases.
    #[test]
    fn the_pr2_under_random_wrenches_and_nan_bursts_stays_within_its_limits(
        offset in proptest::collection::vec(-0.5f64..0.5, 17),
        amplitude in proptest::collection::vec(-4.0f64..4.0, 6),
        period in proptest::collection::vec(2.0f64..12.0, 6),
        nan_ticks in proptest::collection::vec(0usize..300, 0..6),
    ) {
        let spec = load("pr2_vkc", &[]);
        let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
        let tree = c.world().state.tree().clone();
        let mut q0 = c.initial_positions();
        for (i, d) in offset.iter().enumerate().skip(3) {
            let l = tree.variable_joint(i).spec.limits;
            q0[i] = (q0[i] + d).clamp(l.lower + 1e-3, l.upper - 1e-3);
        }
        let (over_q, over_v) = closed_loop(
            &mut c,
            q0,
            0.005,
            300,
            &nan_ticks,
            |_, _| {},
            |t| {
                Vector6::from_fn(|i, _| {
                    amplitude[i] * (std::f64::consts::TAU * t / period[i]).sin()
                })
            },
        );
        prop_assert!(over_q <= 1e-9, "position limit exceeded by {over_q}");
        prop_assert!(over_v <= 1e-7, "velocity limit exceeded by {over_v} (relative)");
    }
}
