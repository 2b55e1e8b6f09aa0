//! Moving targets for pose tracking: a pose and its velocity as functions of
//! time — fixed, a constant twist, timed waypoints, a circle — followed by
//! [`FrameTracking`](crate::frame::FrameTracking).
//!
//! Conventions: at time `t` (s) a trajectory gives a pose in some reference
//! frame and its velocity `[v; ω]`, the origin's linear velocity (m/s) and
//! the angular velocity (rad/s), both in the reference frame's axes, so
//! `ṗ = v` and `Ṙ = S(ω) R`. Every velocity is the exact time derivative of
//! the pose (checked against central differences in `tests/trajectory.rs`).

use nalgebra::{Matrix3, Rotation3, Vector3};
use qpstack_core::numeric::NanAmax;
use qpstack_core::spatial::{rotation_log, stack, unit_vector, Pose, Twist};
use std::f64::consts::TAU;
use thiserror::Error;

/// How far `RᵀR` may be from `I`, and `det R` from 1, for a valid rotation.
const ROTATION_TOLERANCE: f64 = 1e-9;

/// Below this sine of the angle between `start` and the normal, a circle's
/// start direction counts as parallel to the normal.
const PARALLEL_TOLERANCE: f64 = 1e-9;

/// A trajectory, or a pose for one, that failed validation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// An empty waypoint list.
    #[error("no waypoints: give at least one (a single waypoint holds its pose)")]
    NoWaypoints,
    /// A waypoint time not after the previous one.
    #[error("waypoint {index}: time {time} s is not after the previous waypoint's {previous} s; give strictly increasing times")]
    TimesNotIncreasing {
        /// Index of the offending waypoint (≥ 1).
        index: usize,
        /// The previous waypoint's time (s).
        previous: f64,
        /// This waypoint's time (s).
        time: f64,
    },
    /// A NaN or infinite number.
    #[error("{what} is not finite: give finite numbers (SI units)")]
    NonFinite {
        /// Which quantity, e.g. `waypoint 2 time`.
        what: String,
    },
    /// A rotation matrix that is not orthonormal with determinant +1.
    #[error("{what} is not a rotation (max |RᵀR − I| = {orthogonality:.3e}, det R = {determinant}): give an orthonormal matrix with determinant +1, or roll, pitch and yaw angles")]
    NotARotation {
        /// Which rotation, e.g. `waypoint 0 rotation`.
        what: String,
        /// The largest entry of `|RᵀR − I|`.
        orthogonality: f64,
        /// `det R`.
        determinant: f64,
    },
    /// A circle with an impossible geometry.
    #[error("circle: {reason}")]
    BadCircle {
        /// What is wrong and what to give instead.
        reason: String,
    },
}

/// A pose to pass through at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// When (s).
    pub time: f64,
    /// The pose at that time.
    pub pose: Pose,
}

/// The time scaling `s(u)` of each segment between waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// `s = u`: constant velocity on each segment (it jumps at waypoints).
    Linear,
    /// `s = 3u² − 2u³`: rest to rest, zero velocity at every waypoint.
    Cubic,
}

impl Interpolation {
    /// `(s(u), ds/du)` for `u ∈ [0, 1]`.
    fn scale(self, u: f64) -> (f64, f64) {
        match self {
            Interpolation::Linear => (u, 1.0),
            Interpolation::Cubic => (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)),
        }
    }
}

/// A validated list of waypoints with strictly increasing times.
///
/// Between waypoints `i` and `i + 1`, with `u = (t − tᵢ)/(tᵢ₊₁ − tᵢ)`:
/// `p = pᵢ + s(u)(pᵢ₊₁ − pᵢ)` and `R = Rᵢ exp(s(u) φ̂)` (slerp) with
/// `φ = log(Rᵢᵀ Rᵢ₊₁)`, so `v = ṡ (pᵢ₊₁ − pᵢ)` and `ω = ṡ Rᵢ φ`. Before the
/// first time the first pose is held, from the last time on the last pose,
/// both with zero velocity. A segment covers `[tᵢ, tᵢ₊₁)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<Waypoint>,
    /// `log(Rᵢᵀ Rᵢ₊₁)` for each segment.
    turns: Vec<Vector3<f64>>,
    interpolation: Interpolation,
}

impl Waypoints {
    /// Validates `points` (at least one; finite, strictly increasing times; finite poses with proper rotations).
    pub fn new(
        points: Vec<Waypoint>,
        interpolation: Interpolation,
    ) -> Result<Self, TrajectoryError> {
        if points.is_empty() {
            return Err(TrajectoryError::NoWaypoints);
        }
        for (index, w) in points.iter().enumerate() {
            if !w.time.is_finite() {
                return Err(TrajectoryError::NonFinite {
                    what: format!("waypoint {index} time ({})", w.time),
                });
            }
            check_pose(&w.pose, &format!("waypoint {index}"))?;
            if index > 0 {
                let previous = points[index - 1].time;
                if w.time <= previous {
                    return Err(TrajectoryError::TimesNotIncreasing {
                        index,
                        previous,
                        time: w.time,
                    });
                }
            }
        }
        let turns = points
            .windows(2)
            .map(|pair| rotation_log(&(pair[0].pose.rotation.inverse() * pair[1].pose.rotation)))
            .collect();
        Ok(Self {
            points,
            turns,
            interpolation,
        })
    }

    /// The waypoints, in time order.
    pub fn points(&self) -> &[Waypoint] {
        &self.points
    }

    /// The time scaling of every segment.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The pose and velocity at time `t` (a NaN `t` holds the first pose).
    fn at(&self, t: f64) -> (Pose, Twist) {
        // Number of waypoints at or before t: 0 before the first, n from the last on.
        let after = self.points.partition_point(|w| w.time <= t);
        if after == 0 {
            return (self.points[0].pose, Twist::zeros());
        }
        if after == self.points.len() {
            return (self.points[after - 1].pose, Twist::zeros());
        }
        let i = after - 1;
        let (a, b) = (&self.points[i], &self.points[i + 1]);
        let duration = b.time - a.time;
        let u = ((t - a.time) / duration).clamp(0.0, 1.0);
        let (s, ds) = self.interpolation.scale(u);
        let s_dot = ds / duration;
        let phi = self.turns[i];
        let dp = b.pose.translation - a.pose.translation;
        let rotation = a.pose.rotation * Rotation3::from_scaled_axis(phi * s);
        let pose = Pose::new(rotation, a.pose.translation + dp * s);
        let omega = a.pose.rotation * phi * s_dot;
        (pose, stack(&(dp * s_dot), &omega))
    }
}

/// A point circling at constant speed with a fixed orientation.
///
/// `p(t) = c + r(cos θ · u + sin θ · (n × u))`, `θ = 2π t / T`: anticlockwise
/// about the unit normal `n` (right-hand rule), at `c + r u` when `t = 0`,
/// with speed `2πr/T` and `ω = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    centre: Vector3<f64>,
    radius: f64,
    period: f64,
    normal: Vector3<f64>,
    start: Vector3<f64>,
    orientation: Rotation3<f64>,
}

impl Circle {
    /// Centre (m), radius (> 0 m), period (> 0 s), plane normal (non-zero, normalised here), `start`: the direction from the centre at `t = 0` (projected onto the plane; not parallel to the normal), and the target's fixed orientation.
    pub fn new(
        centre: Vector3<f64>,
        radius: f64,
        period: f64,
        normal: Vector3<f64>,
        start: Vector3<f64>,
        orientation: Rotation3<f64>,
    ) -> Result<Self, TrajectoryError> {
        check_finite(centre.as_slice(), "circle centre")?;
        check_finite(&[radius], "circle radius")?;
        check_finite(&[period], "circle period")?;
        check_finite(normal.as_slice(), "circle normal")?;
        check_finite(start.as_slice(), "circle start direction")?;
        check_rotation(&orientation, "circle orientation")?;
        let bad = |reason: String| Err(TrajectoryError::BadCircle { reason });
        if radius <= 0.0 {
            return bad(format!("radius is {radius} m; give a radius > 0"));
        }
        if period <= 0.0 {
            return bad(format!(
                "period is {period} s; give a period > 0 (reverse the normal to go the other way)"
            ));
        }
        // Both scaled by their largest entry first: a normal of 1e200 is a
        // direction, not an overflow to infinity (which made the circle a line).
        let Some(normal) = unit_vector(&normal) else {
            return bad("the plane normal is zero; give a non-zero normal, e.g. [0, 0, 1]".into());
        };
        let Some(start) = unit_vector(&start) else {
            return bad(
                "the start direction is zero; give a non-zero direction in the plane".into(),
            );
        };
        let in_plane = start - normal * normal.dot(&start);
        let in_plane_length = in_plane.norm();
        if in_plane_length <= PARALLEL_TOLERANCE {
            return bad(
                "the start direction is parallel to the normal; give a direction in the plane (perpendicular to the normal)"
                    .into(),
            );
        }
        Ok(Self {
            centre,
            radius,
            period,
            normal,
            start: in_plane / in_plane_length,
            orientation,
        })
    }

    /// The centre (m).
    pub fn centre(&self) -> Vector3<f64> {
        self.centre
    }

    /// The radius (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The period (s).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The unit plane normal.
    pub fn normal(&self) -> Vector3<f64> {
        self.normal
    }

    /// The unit direction from the centre at `t = 0`, in the plane.
    pub fn start_direction(&self) -> Vector3<f64> {
        self.start
    }

    /// The pose and velocity at time `t`.
    fn at(&self, t: f64) -> (Pose, Twist) {
        let rate = TAU / self.period;
        let (sin, cos) = (rate * t).sin_cos();
        let u = self.start;
        let w = self.normal.cross(&u);
        let position = self.centre + (u * cos + w * sin) * self.radius;
        let velocity = (w * cos - u * sin) * (self.radius * rate);
        (
            Pose::new(self.orientation, position),
            stack(&velocity, &Vector3::zeros()),
        )
    }
}

/// A target pose as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// A fixed pose (zero velocity).
    Fixed(Pose),
    /// Constant twist from `start` at time `from`: p(t) = p₀ + v (t − from), R(t) = exp(S(ω)(t − from)) R₀.
    Constant {
        /// The pose at `t = from`.
        start: Pose,
        /// `[v; ω]` in the reference axes.
        velocity: Twist,
        /// The time (s) at which the pose is `start`.
        from: f64,
    },
    /// Through waypoints (see [`Waypoints`]).
    Waypoints(Waypoints),
    /// Round a circle (see [`Circle`]).
    Circle(Circle),
}

impl Trajectory {
    /// The pose and its velocity `[v; ω]` (reference axes) at time `t` (s).
    pub fn at(&self, t: f64) -> (Pose, Twist) {
        match self {
            Trajectory::Fixed(pose) => (*pose, Twist::zeros()),
            Trajectory::Constant {
                start,
                velocity,
                from,
            } => {
                let dt = t - from;
                let v: Vector3<f64> = velocity.fixed_rows::<3>(0).into_owned();
                let w: Vector3<f64> = velocity.fixed_rows::<3>(3).into_owned();
                let rotation = Rotation3::from_scaled_axis(w * dt) * start.rotation;
                (Pose::new(rotation, start.translation + v * dt), *velocity)
            }
            Trajectory::Waypoints(w) => w.at(t),
            Trajectory::Circle(c) => c.at(t),
        }
    }

    /// Rejects a pose with a NaN or infinite entry or a rotation that is not orthonormal with det +1 (within 1e-9).
    pub fn validate_pose(pose: &Pose) -> Result<(), TrajectoryError> {
        check_pose(pose, "pose")
    }

    /// Checks the parts a constructor did not: a `Fixed` pose, a `Constant` start, velocity and time.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        match self {
            Trajectory::Fixed(pose) => check_pose(pose, "fixed pose"),
            Trajectory::Constant {
                start,
                velocity,
                from,
            } => {
                check_pose(start, "constant-velocity start")?;
                check_finite(velocity.as_slice(), "constant velocity")?;
                check_finite(&[*from], "constant-velocity start time")
            }
            Trajectory::Waypoints(_) | Trajectory::Circle(_) => Ok(()),
        }
    }
}

/// `NonFinite` for `what` unless every entry of `values` is finite.
fn check_finite(values: &[f64], what: &str) -> Result<(), TrajectoryError> {
    if values.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(TrajectoryError::NonFinite {
            what: format!("{what} ({values:?})"),
        })
    }
}

/// Finite entries, orthonormal, det +1, within [`ROTATION_TOLERANCE`].
fn check_rotation(rotation: &Rotation3<f64>, what: &str) -> Result<(), TrajectoryError> {
    let r = rotation.matrix();
    check_finite(r.as_slice(), what)?;
    let orthogonality = (r.transpose() * r - Matrix3::identity()).nan_amax();
    let determinant = r.determinant();
    if orthogonality <= ROTATION_TOLERANCE && (determinant - 1.0).abs() <= ROTATION_TOLERANCE {
        Ok(())
    } else {
        Err(TrajectoryError::NotARotation {
            what: what.to_string(),
            orthogonality,
            determinant,
        })
    }
}

/// A finite translation and a proper rotation, errors naming `what`.
fn check_pose(pose: &Pose, what: &str) -> Result<(), TrajectoryError> {
    // The names are formatted only for an error: a program checks a pose every tick.
    let t = pose.translation.as_slice();
    if !t.iter().all(|x| x.is_finite()) {
        return check_finite(t, &format!("{what} translation"));
    }
    check_rotation(&pose.rotation, "")
        .or_else(|_| check_rotation(&pose.rotation, &format!("{what} rotation")))
}
