//! Moving targets: every trajectory's velocity against central differences
//! of its pose, waypoints passed through exactly, holds, the circle's
//! geometry, agreement with `Target::Moving`, and every validation error.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{Matrix3, Rotation3, Vector3};
use qpstack_core::numeric::nan_max;
use qpstack_core::numeric::NanAmax;
use qpstack_core::spatial::{rotation_log, Pose, Twist};
use qpstack_tasks::{Circle, Interpolation, Trajectory, TrajectoryError, Waypoint, Waypoints};
use std::f64::consts::{PI, TAU};

/// Central-difference step (s).
const H: f64 = 1e-5;
/// Largest allowed |analytic − central difference| per twist entry.
const FD_TOLERANCE: f64 = 1e-7;

/// `[(p(t+h) − p(t−h))/2h; log(R(t+h) R(t−h)ᵀ)/2h]`.
fn central_difference(traj: &Trajectory, t: f64) -> Twist {
    let (plus, _) = traj.at(t + H);
    let (minus, _) = traj.at(t - H);
    let v = (plus.translation - minus.translation) / (2.0 * H);
    let w = rotation_log(&(plus.rotation * minus.rotation.inverse())) / (2.0 * H);
    Twist::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The worst entry of `twist − central difference` at `t`.
fn twist_error(traj: &Trajectory, t: f64, twist: &Twist) -> f64 {
    (twist - central_difference(traj, t)).nan_amax()
}

/// Asserts the analytic twist matches central differences at every `times`.
fn assert_twist_matches(traj: &Trajectory, times: &[f64], label: &str) -> f64 {
    assert!(!times.is_empty());
    let mut worst: f64 = 0.0;
    for &t in times {
        let (_, twist) = traj.at(t);
        let e = twist_error(traj, t, &twist);
        assert!(
            e < FD_TOLERANCE,
            "{label}: t = {t}: twist {twist:?} vs central difference {:?} (error {e:.3e})",
            central_difference(traj, t)
        );
        worst = nan_max(worst, e);
    }
    worst
}

/// `n` evenly spaced times in `[a, b]`, skipping those within `10 H` of any of `avoid`.
fn times(a: f64, b: f64, n: usize, avoid: &[f64]) -> Vec<f64> {
    (0..n)
        .map(|k| a + (b - a) * k as f64 / (n - 1) as f64)
        .filter(|t| avoid.iter().all(|x| (t - x).abs() > 10.0 * H))
        .collect()
}

fn pose_distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation - b.translation)
        .nan_amax()
        .max((a.rotation.matrix() - b.rotation.matrix()).nan_amax())
}

/// Four waypoints at uneven times, with large turns (one of 2.9 rad) about
/// changing axes, none starting from the identity.
fn sample_points() -> Vec<Waypoint> {
    let r0 = Rotation3::from_euler_angles(0.4, -0.7, 1.1);
    let r1 = r0 * Rotation3::from_scaled_axis(Vector3::new(0.3, -1.2, 0.8));
    let r2 = r1 * Rotation3::from_scaled_axis(Vector3::new(-1.0, 2.0, 2.0).normalize() * 2.9);
    let r3 = Rotation3::from_euler_angles(-0.2, 0.1, -2.4);
    vec![
        Waypoint {
            time: 0.5,
            pose: Pose::new(r0, Vector3::new(0.6, -0.2, 0.9)),
        },
        Waypoint {
            time: 1.2,
            pose: Pose::new(r1, Vector3::new(0.8, 0.3, 1.1)),
        },
        Waypoint {
            time: 2.0,
            pose: Pose::new(r2, Vector3::new(0.5, 0.4, 0.7)),
        },
        Waypoint {
            time: 3.7,
            pose: Pose::new(r3, Vector3::new(-0.1, 0.0, 1.3)),
        },
    ]
}

fn sample_waypoints(interpolation: Interpolation) -> Trajectory {
    Trajectory::Waypoints(Waypoints::new(sample_points(), interpolation).unwrap())
}

fn sample_circle() -> Circle {
    Circle::new(
        Vector3::new(0.7, -0.1, 1.0),
        0.15,
        2.5,
        Vector3::new(1.0, 1.0, 2.0), // not unit length: normalised inside
        Vector3::new(0.0, 2.0, 1.0), // not in the plane: projected inside
        Rotation3::from_euler_angles(PI, 0.2, -0.5),
    )
    .unwrap()
}

fn sample_constant(from: f64) -> (Pose, Twist, Trajectory) {
    let start = Pose::new(
        Rotation3::from_euler_angles(0.3, -0.4, 0.9),
        Vector3::new(0.5, 0.1, 0.8),
    );
    let velocity = Twist::new(0.05, -0.1, 0.02, 0.3, -0.2, 0.7);
    (
        start,
        velocity,
        Trajectory::Constant {
            start,
            velocity,
            from,
        },
    )
}

#[test]
fn constant_twist_matches_central_differences_and_target_moving() {
    let (start, velocity, from_zero) = sample_constant(0.0);
    let ts = times(-3.0, 12.0, 301, &[]);
    assert_twist_matches(&from_zero, &ts, "constant");
    // The closed form: p(t) = p₀ + v t, R(t) = exp(S(ω) t) R₀.
    let moving = |t: f64| {
        let v: Vector3<f64> = velocity.fixed_rows::<3>(0).into_owned();
        let w: Vector3<f64> = velocity.fixed_rows::<3>(3).into_owned();
        let r = Rotation3::new(w * t) * start.rotation;
        Some((Pose::new(r, start.translation + v * t), velocity))
    };
    for &t in &ts {
        let (pose, twist) = from_zero.at(t);
        let (expected, expected_twist) = moving(t).unwrap();
        assert!(pose_distance(&pose, &expected) < 1e-14, "t = {t}");
        assert_eq!(twist, expected_twist);
    }
    // Starting at `from` is `Target::Moving` delayed by `from`.
    let from = 1.3;
    let (_, _, delayed) = sample_constant(from);
    assert!(pose_distance(&delayed.at(from).0, &start) < 1e-15);
    for &t in &ts {
        let (pose, twist) = delayed.at(t);
        let (expected, _) = moving(t - from).unwrap();
        assert!(pose_distance(&pose, &expected) < 1e-14, "t = {t}");
        assert_eq!(twist, velocity);
    }
}

#[test]
fn fixed_pose_is_held_with_zero_twist() {
    let pose = sample_points()[2].pose;
    let traj = Trajectory::Fixed(pose);
    for t in [-1.0, 0.0, 3.5, 1e6] {
        assert_eq!(traj.at(t), (pose, Twist::zeros()));
    }
}

#[test]
fn waypoint_twists_match_central_differences_inside_segments() {
    let knots: Vec<f64> = sample_points().iter().map(|w| w.time).collect();
    // Before, through every segment, and after; not within 10 H of a knot,
    // where the linear velocity jumps.
    let ts = times(-0.5, 4.5, 1001, &knots);
    assert!(ts.len() > 950);
    for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
        let traj = sample_waypoints(interpolation);
        let worst = assert_twist_matches(&traj, &ts, &format!("{interpolation:?}"));
        println!("{interpolation:?}: worst twist error {worst:.3e}");
        // The check saw motion: a non-zero twist somewhere in every segment.
        for pair in knots.windows(2) {
            let mid = 0.5 * (pair[0] + pair[1]);
            let (_, twist) = traj.at(mid);
            assert!(
                twist.fixed_rows::<3>(0).norm() > 0.1,
                "{interpolation:?} at {mid}"
            );
            assert!(
                twist.fixed_rows::<3>(3).norm() > 0.5,
                "{interpolation:?} at {mid}"
            );
        }
    }
}

#[test]
fn central_difference_check_catches_a_wrong_twist() {
    // The tolerance is tight enough that a 0.1 % error, or ω in the
    // waypoint's body axes instead of the reference axes, fails it.
    let traj = sample_waypoints(Interpolation::Cubic);
    let t = 1.6;
    let (pose, twist) = traj.at(t);
    assert!(twist_error(&traj, t, &twist) < FD_TOLERANCE);
    assert!(twist_error(&traj, t, &(twist * 1.001)) > 10.0 * FD_TOLERANCE);
    let previous = sample_points()[1].pose.rotation;
    let body = previous.inverse() * twist.fixed_rows::<3>(3).into_owned();
    let mut wrong = twist;
    wrong.fixed_rows_mut::<3>(3).copy_from(&body);
    assert!(twist_error(&traj, t, &wrong) > 10.0 * FD_TOLERANCE);
    // And R(t) moves: the check is not comparing zeros.
    assert!(pose_distance(&pose, &traj.at(t + 0.01).0) > 1e-3);
}

#[test]
fn waypoints_are_passed_through_exactly() {
    let points = sample_points();
    for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
        let traj = sample_waypoints(interpolation);
        for (i, w) in points.iter().enumerate() {
            let (pose, _) = traj.at(w.time);
            assert!(
                pose_distance(&pose, &w.pose) < 1e-15,
                "{interpolation:?}: waypoint {i}"
            );
            // Approached from the left, each segment ends on the next waypoint
            // (its slerp turns by exactly log(Rᵢᵀ Rᵢ₊₁)).
            let (before, _) = traj.at(w.time - 1e-12);
            assert!(
                pose_distance(&before, &w.pose) < 1e-10,
                "{interpolation:?}: waypoint {i} from the left: {:.3e}",
                pose_distance(&before, &w.pose)
            );
        }
    }
}

#[test]
fn cubic_stops_at_every_waypoint_and_linear_moves_at_constant_velocity() {
    let points = sample_points();
    let cubic = sample_waypoints(Interpolation::Cubic);
    let linear = sample_waypoints(Interpolation::Linear);
    for (i, w) in points.iter().enumerate() {
        assert_eq!(cubic.at(w.time).1, Twist::zeros(), "waypoint {i}");
        // Continuous: tiny just before the waypoint too.
        assert!(cubic.at(w.time - 1e-9).1.nan_amax() < 1e-7, "waypoint {i}");
    }
    for (i, pair) in points.windows(2).enumerate() {
        let (a, b) = (&pair[0], &pair[1]);
        let duration = b.time - a.time;
        let dp = b.pose.translation - a.pose.translation;
        let phi = rotation_log(&(a.pose.rotation.inverse() * b.pose.rotation));
        let omega = a.pose.rotation * phi / duration;
        for u in [0.0, 0.1, 0.25, 0.5, 0.9, 0.999] {
            let t = a.time + u * duration;
            let (pose, twist) = linear.at(t);
            assert!(
                (twist.fixed_rows::<3>(0) - dp / duration).nan_amax() < 1e-13,
                "{i} {u}"
            );
            assert!(
                (twist.fixed_rows::<3>(3) - omega).nan_amax() < 1e-13,
                "{i} {u}"
            );
            // Position p_i + u Δp; orientation R_i exp(u φ̂).
            let expected_p = a.pose.translation + dp * u;
            assert!(
                (pose.translation - expected_p).nan_amax() < 1e-14,
                "{i} {u}"
            );
            let expected_r = a.pose.rotation * Rotation3::from_scaled_axis(phi * u);
            assert!((pose.rotation.matrix() - expected_r.matrix()).nan_amax() < 1e-13);
        }
        // Cubic: s(¼) = 3/16 − 2/64 = 5/32, s(½) = ½, peak speed 1.5 Δp/Δt at u = ½.
        let (quarter, _) = cubic.at(a.time + 0.25 * duration);
        let expected = a.pose.translation + dp * (5.0 / 32.0);
        assert!(
            (quarter.translation - expected).nan_amax() < 1e-14,
            "segment {i}"
        );
        let turned = rotation_log(&(a.pose.rotation.inverse() * quarter.rotation));
        assert!(
            (turned - phi * (5.0 / 32.0)).nan_amax() < 1e-12,
            "segment {i}"
        );
        let (_, mid) = cubic.at(a.time + 0.5 * duration);
        assert!((mid.fixed_rows::<3>(0) - dp * (1.5 / duration)).nan_amax() < 1e-13);
        assert!((mid.fixed_rows::<3>(3) - omega * 1.5).nan_amax() < 1e-12);
    }
}

#[test]
fn waypoints_hold_before_the_first_and_after_the_last() {
    let points = sample_points();
    let (first, last) = (points[0], points[points.len() - 1]);
    for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
        let traj = sample_waypoints(interpolation);
        for t in [-100.0, 0.0, first.time - 1e-9] {
            assert_eq!(traj.at(t), (first.pose, Twist::zeros()), "t = {t}");
        }
        for t in [last.time, last.time + 1e-9, 4.0, 1e4] {
            assert_eq!(traj.at(t), (last.pose, Twist::zeros()), "t = {t}");
        }
    }
    // One waypoint is held at every time.
    let single = Trajectory::Waypoints(Waypoints::new(vec![first], Interpolation::Cubic).unwrap());
    for t in [-1.0, first.time, 7.0] {
        assert_eq!(single.at(t), (first.pose, Twist::zeros()));
    }
}

#[test]
fn circle_has_its_radius_plane_period_and_speed() {
    let circle = sample_circle();
    let centre = Vector3::new(0.7, -0.1, 1.0);
    let (r, period) = (0.15, 2.5);
    let n = Vector3::new(1.0, 1.0, 2.0).normalize();
    let start = Vector3::new(0.0, 2.0, 1.0);
    let u = (start - n * n.dot(&start)).normalize();
    let orientation = Rotation3::from_euler_angles(PI, 0.2, -0.5);
    assert!((circle.normal() - n).nan_amax() < 1e-14);
    assert!((circle.start_direction() - u).nan_amax() < 1e-14);
    let traj = Trajectory::Circle(circle);
    let speed = TAU * r / period;

    assert!((traj.at(0.0).0.translation - (centre + u * r)).nan_amax() < 1e-14);
    let quarter = centre + n.cross(&u) * r;
    assert!((traj.at(period / 4.0).0.translation - quarter).nan_amax() < 1e-14);
    let half = centre - u * r;
    assert!((traj.at(period / 2.0).0.translation - half).nan_amax() < 1e-14);

    for t in times(-3.0, 7.0, 401, &[]) {
        let (pose, twist) = traj.at(t);
        let offset = pose.translation - centre;
        let v = twist.fixed_rows::<3>(0).into_owned();
        assert!((offset.norm() - r).abs() < 1e-14, "t = {t}: radius");
        assert!(offset.dot(&n).abs() < 1e-14, "t = {t}: plane");
        assert!((v.norm() - speed).abs() < 1e-14, "t = {t}: speed");
        assert!(v.dot(&n).abs() < 1e-14, "t = {t}: velocity in the plane");
        // Anticlockwise about n.
        assert!(
            (offset.cross(&v).dot(&n) - r * speed).abs() < 1e-14,
            "t = {t}"
        );
        assert_eq!(pose.rotation, orientation);
        assert_eq!(twist.fixed_rows::<3>(3).into_owned(), Vector3::zeros());
        let later = traj.at(t + period).0.translation;
        assert!(
            (later - pose.translation).nan_amax() < 1e-14,
            "t = {t}: period"
        );
        let half_later = traj.at(t + period / 2.0).0.translation;
        assert!(
            (half_later - centre + offset).nan_amax() < 1e-14,
            "t = {t}: half period"
        );
    }
    assert_twist_matches(&traj, &times(-3.0, 7.0, 401, &[]), "circle");
}

fn circle_with(
    radius: f64,
    period: f64,
    normal: Vector3<f64>,
    start: Vector3<f64>,
) -> Result<Circle, TrajectoryError> {
    Circle::new(
        Vector3::new(0.5, 0.0, 1.0),
        radius,
        period,
        normal,
        start,
        Rotation3::identity(),
    )
}

fn bad_circle_reason(result: Result<Circle, TrajectoryError>) -> String {
    match result {
        Err(TrajectoryError::BadCircle { reason }) => reason,
        other => panic!("expected BadCircle, got {other:?}"),
    }
}

#[test]
fn circle_rejects_bad_geometry() {
    let (z, x) = (Vector3::z(), Vector3::x());
    assert!(circle_with(0.1, 1.0, z, x).is_ok());
    for radius in [0.0, -0.0, -0.2] {
        let reason = bad_circle_reason(circle_with(radius, 1.0, z, x));
        assert!(reason.contains("radius > 0"), "{reason}");
    }
    for period in [0.0, -2.0] {
        let reason = bad_circle_reason(circle_with(0.1, period, z, x));
        assert!(reason.contains("period > 0"), "{reason}");
    }
    let reason = bad_circle_reason(circle_with(0.1, 1.0, Vector3::zeros(), x));
    assert!(reason.contains("non-zero normal"), "{reason}");
    for start in [z * 2.0, -z, z + x * 1e-12] {
        let reason = bad_circle_reason(circle_with(0.1, 1.0, z, start));
        assert!(reason.contains("parallel"), "{reason}");
    }
    let reason = bad_circle_reason(circle_with(0.1, 1.0, z, Vector3::zeros()));
    assert!(reason.contains("non-zero direction"), "{reason}");
    // Not quite parallel is fine, and the start is projected onto the plane.
    let tilted = circle_with(0.1, 1.0, z, z + x * 1e-3).unwrap();
    assert!((tilted.start_direction() - x).nan_amax() < 1e-15);

    for (result, what) in [
        (circle_with(f64::NAN, 1.0, z, x), "radius"),
        (circle_with(0.1, f64::INFINITY, z, x), "period"),
        (
            circle_with(0.1, 1.0, Vector3::new(0.0, f64::NAN, 1.0), x),
            "normal",
        ),
        (
            circle_with(0.1, 1.0, z, Vector3::new(f64::NAN, 0.0, 0.0)),
            "start",
        ),
    ] {
        match result {
            Err(TrajectoryError::NonFinite { what: w }) => assert!(w.contains(what), "{w}"),
            other => panic!("{what}: expected NonFinite, got {other:?}"),
        }
    }
    let skewed =
        Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0));
    let result = Circle::new(Vector3::zeros(), 0.1, 1.0, z, x, skewed);
    assert!(
        matches!(result, Err(TrajectoryError::NotARotation { ref what, .. }) if what.contains("circle orientation")),
        "{result:?}"
    );
}

fn with_point(index: usize, f: impl FnOnce(&mut Waypoint)) -> Vec<Waypoint> {
    let mut points = sample_points();
    f(&mut points[index]);
    points
}

#[test]
fn waypoints_reject_bad_lists() {
    for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
        assert_eq!(
            Waypoints::new(vec![], interpolation),
            Err(TrajectoryError::NoWaypoints)
        );
    }
    let err = Waypoints::new(vec![], Interpolation::Linear).unwrap_err();
    assert!(err.to_string().contains("give at least one"), "{err}");

    // A NaN or infinite time, named by index.
    for time in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let points = with_point(1, |w| w.time = time);
        match Waypoints::new(points, Interpolation::Cubic) {
            Err(TrajectoryError::NonFinite { what }) => {
                assert!(what.contains("waypoint 1 time"), "{what}");
            }
            other => panic!("time {time}: expected NonFinite, got {other:?}"),
        }
    }

    // Decreasing, and equal, times.
    let points = with_point(2, |w| w.time = 1.0);
    let err = Waypoints::new(points, Interpolation::Linear).unwrap_err();
    assert_eq!(
        err,
        TrajectoryError::TimesNotIncreasing {
            index: 2,
            previous: 1.2,
            time: 1.0
        }
    );
    assert!(err.to_string().contains("strictly increasing"), "{err}");
    let points = with_point(1, |w| w.time = 0.5);
    assert_eq!(
        Waypoints::new(points, Interpolation::Cubic),
        Err(TrajectoryError::TimesNotIncreasing {
            index: 1,
            previous: 0.5,
            time: 0.5
        })
    );

    // A NaN translation or rotation entry.
    let points = with_point(3, |w| w.pose.translation.y = f64::NAN);
    match Waypoints::new(points, Interpolation::Cubic) {
        Err(TrajectoryError::NonFinite { what }) => {
            assert!(what.contains("waypoint 3 translation"), "{what}");
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let points = with_point(0, |w| {
        let mut m = w.pose.rotation.into_inner();
        m[(1, 2)] = f64::NAN;
        w.pose.rotation = Rotation3::from_matrix_unchecked(m);
    });
    assert!(matches!(
        Waypoints::new(points, Interpolation::Linear),
        Err(TrajectoryError::NonFinite { .. })
    ));

    // Not a rotation: scaled, a reflection, a shear.
    let reflection = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    for (m, det) in [
        (Matrix3::identity() * 2.0, 8.0),
        (reflection, -1.0),
        (
            Matrix3::new(1.0, 1e-6, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            1.0,
        ),
    ] {
        let points = with_point(1, |w| w.pose.rotation = Rotation3::from_matrix_unchecked(m));
        match Waypoints::new(points, Interpolation::Cubic) {
            Err(TrajectoryError::NotARotation {
                what, determinant, ..
            }) => {
                assert!(what.contains("waypoint 1 rotation"), "{what}");
                assert!((determinant - det).abs() < 1e-12, "{determinant}");
            }
            other => panic!("expected NotARotation, got {other:?}"),
        }
    }
}

#[test]
fn validate_pose_rejects_nan_and_non_rotations() {
    let good = sample_points()[1].pose;
    assert_eq!(Trajectory::validate_pose(&good), Ok(()));
    // A rotation rounded to within 1e-12 is accepted.
    let mut m = good.rotation.into_inner();
    m[(0, 0)] += 1e-12;
    let nearly = Pose::new(Rotation3::from_matrix_unchecked(m), good.translation);
    assert_eq!(Trajectory::validate_pose(&nearly), Ok(()));

    let mut nan = good;
    nan.translation.x = f64::NAN;
    assert!(matches!(
        Trajectory::validate_pose(&nan),
        Err(TrajectoryError::NonFinite { .. })
    ));
    let mut off = good.rotation.into_inner();
    off[(0, 0)] += 1e-7;
    let off = Pose::new(Rotation3::from_matrix_unchecked(off), good.translation);
    let err = Trajectory::validate_pose(&off).unwrap_err();
    assert!(matches!(err, TrajectoryError::NotARotation { .. }), "{err}");
    assert!(
        err.to_string().contains("give an orthonormal matrix"),
        "{err}"
    );

    // `validate` covers the variants built without a constructor.
    assert_eq!(Trajectory::Fixed(good).validate(), Ok(()));
    assert!(Trajectory::Fixed(nan).validate().is_err());
    assert!(Trajectory::Fixed(off).validate().is_err());
    let (start, velocity, constant) = sample_constant(0.5);
    assert_eq!(constant.validate(), Ok(()));
    let mut bad_velocity = velocity;
    bad_velocity[4] = f64::INFINITY;
    for bad in [
        Trajectory::Constant {
            start,
            velocity: bad_velocity,
            from: 0.0,
        },
        Trajectory::Constant {
            start,
            velocity,
            from: f64::NAN,
        },
        Trajectory::Constant {
            start: off,
            velocity,
            from: 0.0,
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}

#[test]
fn a_huge_but_finite_normal_or_start_is_a_direction_not_an_overflow() {
    // ‖[0, 0, 1e200]‖ overflows to infinity: the normal became 0 and the
    // circle a line. Scaled first, it is +z, the same circle as [0, 0, 1].
    let huge = circle_with(
        0.1,
        2.0,
        Vector3::new(0.0, 0.0, 1e200),
        Vector3::new(1e300, 0.0, 0.0),
    );
    let unit = circle_with(0.1, 2.0, Vector3::z(), Vector3::x());
    let (huge, unit) = (
        Trajectory::Circle(huge.unwrap()),
        Trajectory::Circle(unit.unwrap()),
    );
    for t in [0.0, 0.3, 0.5, 1.7] {
        let (a, _) = huge.at(t);
        let (b, _) = unit.at(t);
        assert!((a.translation - b.translation).norm() < 1e-15, "t = {t}");
        let centre = Vector3::new(0.5, 0.0, 1.0);
        assert!(
            ((a.translation - centre).norm() - 0.1).abs() < 1e-15,
            "on the circle"
        );
    }
}
