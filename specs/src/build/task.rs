//! A task of the library (or a registered custom one) from its spec.

use super::collision::{collision, self_collision};
use super::trajectory::trajectory;
use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::resolve::Resolver;
use crate::spec::*;
use nalgebra::Vector3;
use qpstack_core::spatial::Pose;
use qpstack_core::{Frame, Task, TaskError};
use qpstack_tasks as lib;

/// A spec's axis name, `"x"`, `"y"` or `"z"`, as the task takes it.
pub(super) fn axis_char(loaded: &LoadedSpec, here: &str, axis: &str) -> Result<char, SpecError> {
    match axis {
        "x" | "y" | "z" => Ok(axis.chars().next().unwrap_or('z')),
        other => Err(loaded.error(
            here,
            format!("the pointing axis is \"x\", \"y\" or \"z\", got \"{other}\""),
            None,
        )),
    }
}

/// The task a [`TaskKind`] names.
pub(super) fn task(
    res: &Resolver,
    t: &TaskSpec,
    columns: &[usize],
    registry: &Registry,
) -> Result<Box<dyn Task>, SpecError> {
    let loaded = res.loaded;
    let world = res.world;
    let here = loaded.name_needle(&t.name);
    let task_error = |e: TaskError| loaded.error(&here, format!("task `{}`: {e}", t.name), None);
    let root = world.state.tree().root();
    let reference = |r: &Option<String>| r.as_ref().map_or(Ok(root), |n| res.link(n));
    Ok(match &t.kind {
        TaskKind::Track {
            frame,
            target,
            part,
            reference: r,
        } => {
            let frame = res.frame(frame)?;
            let reference = reference(r)?;
            let now = world
                .pose(&frame, reference)
                .map_err(|e| task_error(e.into()))?;
            let trajectory = trajectory(loaded, &here, target, now)?;
            let part = match part {
                PartSpec::Pose => lib::Part::Pose,
                PartSpec::Position => lib::Part::Position,
                PartSpec::Orientation => lib::Part::Orientation,
            };
            let target = lib::Target::Trajectory(trajectory);
            Box::new(lib::FrameTracking::new(frame, reference, target, part))
        }
        TaskKind::Admittance { frame, damping } => {
            Box::new(lib::Admittance::new(res.frame(frame)?, root, *damping).map_err(task_error)?)
        }
        TaskKind::ClosedLoopOrientation => {
            let g = res.grasp("ClosedLoopOrientation")?;
            Box::new(lib::closed_loop_orientation(world, g.e1, g.e2, g.reference))
        }
        TaskKind::ClosedLoopTranslation => {
            let g = res.grasp("ClosedLoopTranslation")?;
            Box::new(lib::ClosedLoopTranslation::new(
                world,
                g.e1,
                g.e2,
                g.reference,
            ))
        }
        TaskKind::Coordination { gripper, chain } => Box::new(
            lib::coordination(world, res.link(gripper)?, res.chain(chain)?).map_err(task_error)?,
        ),
        TaskKind::Obstacle {
            frame,
            position,
            radius,
            planar,
        } => Box::new(
            lib::ObstacleKeepOut::new(
                Frame::link(res.link(frame)?),
                Vector3::from(*position),
                *radius,
                *planar,
            )
            .map_err(task_error)?,
        ),
        TaskKind::Height {
            frame,
            max,
            reference: r,
        } => {
            Box::new(lib::Height::new(res.frame(frame)?, reference(r)?, *max).map_err(task_error)?)
        }
        TaskKind::SelfCollision { pairs, .. } => return self_collision(res, t, pairs),
        TaskKind::Collision { links, bodies, .. } => return collision(res, t, links, bodies),
        TaskKind::JointLimits { soft } => Box::new(lib::PositionLimits::new(world, columns, *soft)),
        TaskKind::Posture { reference } => {
            let x0 = world.positions();
            let values = reference
                .clone()
                .unwrap_or_else(|| columns.iter().map(|&c| x0[c]).collect());
            Box::new(lib::Posture::new(columns.to_vec(), values).map_err(task_error)?)
        }
        TaskKind::AxisAlign {
            frame,
            axis,
            direction,
        } => Box::new(
            lib::AxisAlign::new(
                res.frame(frame)?,
                axis_char(loaded, &here, axis)?,
                Vector3::from(direction.0),
            )
            .map_err(task_error)?,
        ),
        TaskKind::LookAt {
            frame,
            axis,
            point,
            target,
        } => {
            let target = match (point, target) {
                (Some(p), None) => Frame::Link {
                    link: world.state.tree().root(),
                    offset: Pose::from_xyz_rpy(p.0, [0.0; 3]),
                },
                (None, Some(f)) => res.frame(f)?,
                _ => {
                    return Err(loaded.error(
                        &here,
                        format!("task `{}`: look at a `point` or a `target`", t.name),
                        Some(
                            "give exactly one of `point: [x, y, z]` and `target: Link(...)`".into(),
                        ),
                    ))
                }
            };
            Box::new(
                lib::LookAt::new(res.frame(frame)?, axis_char(loaded, &here, axis)?, target)
                    .map_err(task_error)?,
            )
        }
        TaskKind::HalfSpace {
            frame,
            normal,
            offset,
        } => Box::new(
            lib::HalfSpace::new(res.frame(frame)?, Vector3::from(normal.0), *offset)
                .map_err(task_error)?,
        ),
        TaskKind::InBox {
            frame,
            centre,
            half_extents,
        } => Box::new(
            lib::InBox::new(
                res.frame(frame)?,
                Vector3::from(centre.0),
                Vector3::from(half_extents.0),
            )
            .map_err(task_error)?,
        ),
        TaskKind::InCone {
            frame,
            apex,
            axis,
            half_angle,
        } => Box::new(
            lib::InCone::new(
                res.frame(frame)?,
                Vector3::from(apex.0),
                Vector3::from(axis.0),
                *half_angle,
            )
            .map_err(task_error)?,
        ),
        TaskKind::Distance { a, b, min, max } => Box::new(
            lib::Distance::new(res.frame(a)?, res.frame(b)?, *min, *max).map_err(task_error)?,
        ),
        TaskKind::Coupling {
            joint,
            follows,
            ratio,
            offset,
        } => {
            // A robot variable's column is its index (`World::robot_columns`).
            let column = |name: &str| {
                let tree = world.state.tree();
                tree.variable(name)
                    .map_err(|_| loaded.unknown("joint", name, tree.variable_names()))
            };
            let (follower, leader) = (column(joint)?, column(follows)?);
            if !columns.contains(&follower) {
                return Err(loaded.error(
                    &here,
                    format!(
                        "task `{}`: joint `{joint}` is not a variable of its stage",
                        t.name
                    ),
                    Some("add it to the stage's `variables`".into()),
                ));
            }
            Box::new(
                lib::JointCoupling::new(follower, leader, *ratio, *offset).map_err(task_error)?,
            )
        }
        TaskKind::Custom { name, params } => {
            registry.make(name, params, res).map_err(|e| match e {
                crate::registry::RegistryError::Unknown if registry.names().next().is_none() => {
                    loaded.error(
                        &format!("\"{name}\""),
                        format!("unknown custom task `{name}`: no custom task is registered"),
                        Some(
                            "register it: `Registry::register` in Rust, `tasks=` in Python".into(),
                        ),
                    )
                }
                crate::registry::RegistryError::Unknown => {
                    loaded.unknown("custom task", name, registry.names())
                }
                crate::registry::RegistryError::Invalid(m) => loaded.error(&here, m, None),
            })?
        }
    })
}
