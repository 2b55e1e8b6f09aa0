//! The trajectory a `Track` target (or a moving world body) describes.

use crate::load::{LoadedSpec, SpecError};
use crate::spec::*;
use nalgebra::Vector3;
use qpstack_core::spatial::{Pose, Twist};
use qpstack_tasks::trajectory::{Circle, Interpolation, Trajectory, Waypoint, Waypoints};

/// The trajectory a `Track` target describes; `now` is the frame's initial
/// pose (the default start, orientation and waypoint orientation).
pub(super) fn trajectory(
    loaded: &LoadedSpec,
    here: &str,
    target: &TargetSpec,
    now: Pose,
) -> Result<Trajectory, SpecError> {
    let bad = |e: qpstack_tasks::TrajectoryError| loaded.error(here, format!("target: {e}"), None);
    let rotation = |rpy: &Option<Xyz>| {
        rpy.map_or(now.rotation, |r| Pose::from_xyz_rpy([0.0; 3], r.0).rotation)
    };
    let moving = target.velocity.iter().any(|v| *v != 0.0) || target.position.is_some();
    let given = [
        target.waypoints.is_some(),
        target.circle.is_some(),
        target.csv.is_some(),
        moving,
    ];
    if given.iter().filter(|g| **g).count() > 1 {
        return Err(loaded.error(
            here,
            "a target is one of: a start `position`/`velocity`, `waypoints`, `circle` or `csv`"
                .into(),
            Some("keep one of them (`rpy` and `interpolation` go with any)".into()),
        ));
    }
    let interpolation = match target.interpolation {
        InterpolationSpec::Linear => Interpolation::Linear,
        InterpolationSpec::Cubic => Interpolation::Cubic,
    };
    let trajectory = if let Some(points) = &target.waypoints {
        let points = points
            .iter()
            .map(|w| Waypoint {
                time: w.time,
                pose: Pose::new(
                    rotation(&w.rpy),
                    w.position.map_or(now.translation, |p| Vector3::from(p.0)),
                ),
            })
            .collect();
        Trajectory::Waypoints(Waypoints::new(points, interpolation).map_err(bad)?)
    } else if let Some(c) = &target.circle {
        Trajectory::Circle(
            Circle::new(
                Vector3::from(c.centre.0),
                c.radius,
                c.period,
                Vector3::from(c.normal.0),
                Vector3::from(c.start.0),
                rotation(&target.rpy),
            )
            .map_err(bad)?,
        )
    } else if let Some(path) = &target.csv {
        let rows = crate::table::read_table(loaded, path, "pose", &POSE_HEADER)?;
        let points = rows
            .iter()
            .map(|r| Waypoint {
                time: r[0],
                pose: Pose::from_xyz_rpy([r[1], r[2], r[3]], [r[4], r[5], r[6]]),
            })
            .collect();
        Trajectory::Waypoints(Waypoints::new(points, interpolation).map_err(bad)?)
    } else {
        let mut start = now;
        if let Some(p) = target.position {
            start.translation = Vector3::from(p.0);
        }
        start.rotation = rotation(&target.rpy);
        Trajectory::Constant {
            start,
            velocity: Twist::from_row_slice(&target.velocity),
            from: 0.0,
        }
    };
    trajectory.validate().map_err(bad)?;
    Ok(trajectory)
}

/// The header of a CSV of timed poses.
pub const POSE_HEADER: [&str; 7] = ["t", "x", "y", "z", "roll", "pitch", "yaw"];
