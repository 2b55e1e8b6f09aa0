//! World bodies that move: on a trajectory in the spec or set between ticks
//! through the controller, their velocity fed forward in the collision
//! dampers.

use crate::{qpstack, scratch_dir, spec_path};
use nalgebra::{Rotation3, Vector3};
use qpstack_core::{Pose, Twist};
use qpstack_specs::controller::{Controller, ControllerError};
use qpstack_specs::load::{load_spec, LoadedSpec};
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions};

/// `ur5e_box` with its box replaced by a ball 5 cm in radius that crosses
/// past the still tool at 0.1 m/s along y (`motion`, RON text or none), the
/// collision task's feed-forward as `feed_forward`.
fn ball_spec(test: &str, motion: Option<&str>, feed_forward: bool) -> LoadedSpec {
    let text = std::fs::read_to_string(spec_path("ur5e_box")).unwrap();
    let replace = [
        (
            "world: [(position: [-0.49, -0.13, 0.25], box: (half_extents: [0.15, 0.15, 0.05]))],",
            format!(
                "world: [(name: \"ball\", position: [-0.49, -0.6, 0.55], sphere: (radius: 0.05){})],",
                motion.map_or(String::new(), |m| format!(", motion: {m}"))
            ),
        ),
        (
            "target: (\n                    position: [-0.49, -0.13, 0.10],\n                )),",
            "target: ()),".to_string(),
        ),
        (
            "influence_distance: 0.2))",
            format!("influence_distance: 0.2), feed_forward: {feed_forward})"),
        ),
        (
            "scenario: (rate: 500, duration: 4)",
            "scenario: (rate: 500, duration: 8)".to_string(),
        ),
    ];
    let mut text = text;
    for (from, to) in &replace {
        assert!(text.contains(from), "ur5e_box has `{from}`");
        text = text.replacen(from, to, 1);
    }
    let path = scratch_dir(test).join("ball.ron");
    std::fs::write(&path, text).unwrap();
    load_spec(&path, &[]).unwrap()
}

const CROSSING: &str = "(velocity: [0, 0.1, 0, 0, 0, 0])";

fn closest(loaded: &LoadedSpec) -> f64 {
    let out = run(loaded, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(out.summary.failed_ticks, 0);
    out.series
        .column("arm/box/min_distance")
        .unwrap()
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_damper_feeds_a_moving_body_s_velocity_forward_and_holds_its_distance() {
    let with = closest(&ball_spec("ff", Some(CROSSING), true));
    let without = closest(&ball_spec("no-ff", Some(CROSSING), false));
    // d_s = 5 cm: held with the ball's velocity fed forward; without, the
    // damper only learns of the ball's approach from the distance it lost.
    assert!(with >= 0.05 - 1e-6, "with feed-forward: {with} m");
    assert!(without < 0.05 - 0.01, "without: {without} m");
}

#[test]
fn a_body_moved_through_the_controller_moves_as_one_given_a_motion() {
    let moving = ball_spec("api-motion", Some(CROSSING), true);
    let fixed = ball_spec("api-fixed", None, true);
    let mut by_spec = Controller::from_spec(&moving, &Registry::new()).unwrap();
    let mut by_api = Controller::from_spec(&fixed, &Registry::new()).unwrap();
    let (start, v) = (
        Vector3::new(-0.49, -0.6, 0.55),
        Twist::new(0.0, 0.1, 0.0, 0.0, 0.0, 0.0),
    );
    let (mut q1, mut q2) = (by_spec.initial_positions(), by_api.initial_positions());
    let mut worst = 0.0f64;
    let mut near = false;
    for k in 0..4000 {
        let t = k as f64 * 0.002;
        // Every 100th tick a fresh pose, moving on with the twist between.
        if k % 100 == 0 {
            let pose = Pose::new(
                Rotation3::identity(),
                start + Vector3::new(0.0, 0.1 * t, 0.0),
            );
            by_api.set_body_pose("ball", &pose, &v).unwrap();
        }
        let (a, b) = (
            by_spec.step(q1.as_slice(), t, None).unwrap(),
            by_api.step(q2.as_slice(), t, None).unwrap(),
        );
        let (a, b) = (a.joint_velocities(), b.joint_velocities());
        worst = worst.max((&a - &b).amax());
        near |= a.amax() > 1e-3;
        q1 += a * 0.002;
        q2 += b * 0.002;
    }
    assert!(near, "the ball made the arm move");
    assert!(worst < 1e-9, "commands differ by {worst}");
}

#[test]
fn a_bad_body_pose_or_name_is_refused_and_changes_nothing() {
    let loaded = ball_spec("api-bad", Some(CROSSING), true);
    let mut c = Controller::from_spec(&loaded, &Registry::new()).unwrap();
    let q = c.initial_positions();
    let before = c.step(q.as_slice(), 0.0, None).unwrap().joint_velocities();
    let nan = Pose::new(Rotation3::identity(), Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(c.set_body_pose("ball", &nan, &Twist::zeros()).is_err());
    let far = Pose::new(Rotation3::identity(), Vector3::new(1e7, 0.0, 0.0));
    assert!(c.set_body_pose("ball", &far, &Twist::zeros()).is_err());
    let bad_twist = Twist::new(f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert!(c
        .set_body_pose("ball", &Pose::identity(), &bad_twist)
        .is_err());
    match c.set_body_pose("bal", &Pose::identity(), &Twist::zeros()) {
        Err(ControllerError::UnknownBody(m)) => assert!(m.contains("did you mean `ball`"), "{m}"),
        other => panic!("{other:?}"),
    }
    // The ball still follows its motion: the next tick is the one without the calls.
    let mut fresh = Controller::from_spec(&loaded, &Registry::new()).unwrap();
    fresh.step(q.as_slice(), 0.0, None).unwrap();
    let (a, b) = (
        c.step(q.as_slice(), 0.002, None)
            .unwrap()
            .joint_velocities(),
        fresh
            .step(q.as_slice(), 0.002, None)
            .unwrap()
            .joint_velocities(),
    );
    assert_eq!(a, b);
    assert_eq!(before.len(), a.len());
}

#[test]
fn a_motion_needs_a_named_world_body() {
    let text = std::fs::read_to_string(spec_path("ur5e_box")).unwrap();
    let from = "box: (half_extents: [0.15, 0.15, 0.05]))";
    let path = scratch_dir("unnamed-motion").join("spec.ron");
    std::fs::write(
        &path,
        text.replacen(
            from,
            "box: (half_extents: [0.15, 0.15, 0.05]), motion: (velocity: [0, 0.1, 0, 0, 0, 0]))",
            1,
        ),
    )
    .unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("a moving world body needs a `name`"),
        "{err}"
    );
}
