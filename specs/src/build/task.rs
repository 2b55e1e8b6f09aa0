//! A task of the library (or a registered custom one) from its spec.

use super::trajectory::trajectory;
use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::resolve::Resolver;
use crate::spec::*;
use nalgebra::Vector3;
use qpstack_core::spatial::Pose;
use qpstack_core::{Body, Frame, Task, TaskError};
use qpstack_tasks as lib;
use qpstack_tasks::collision::Damper;

/// The damper of a collision task kind (`None` for any other kind).
pub(super) fn damper(
    loaded: &LoadedSpec,
    here: &str,
    kind: &TaskKind,
) -> Result<Option<Damper>, SpecError> {
    let (d_s, d_i, xi) = match kind {
        TaskKind::SelfCollision {
            min_distance,
            influence_distance,
            approach_speed,
            ..
        }
        | TaskKind::Collision {
            min_distance,
            influence_distance,
            approach_speed,
            ..
        } => (*min_distance, *influence_distance, *approach_speed),
        _ => return Ok(None),
    };
    Damper::new(d_s, d_i, xi)
        .map(Some)
        .map_err(|e| loaded.error(here, e.to_string(), None))
}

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

/// A hard collision task's pairs at least `d_s` apart at the start: a pair
/// closer than that (adjacent shapes that cannot part, a world body inside
/// the robot) makes every tick's QP infeasible, so it is refused here with
/// the pair, its distance and what to change.
pub(super) fn clear_at_start(
    loaded: &LoadedSpec,
    here: &str,
    t: &TaskSpec,
    pairs: &[(&str, &str)],
    proximities: &[qpstack_core::collision::Proximity],
    damper: Damper,
) -> Result<(), SpecError> {
    if t.weight.is_some() {
        return Ok(());
    }
    let d_s = damper.min_distance();
    let closest = pairs
        .iter()
        .zip(proximities)
        .filter(|(_, p)| p.distance < d_s || p.distance.is_nan())
        .min_by(|(_, a), (_, b)| a.distance.total_cmp(&b.distance));
    match closest {
        None => Ok(()),
        Some(((a, b), p)) => Err(loaded.error(
            here,
            format!(
                "task `{}`: the bodies of `{a}` and `{b}` are {:.4} m apart at the start{}, \
                 closer than its min_distance {d_s} m: a hard row cannot hold there",
                t.name,
                p.distance,
                if p.distance < 0.0 {
                    " (overlapping)"
                } else {
                    ""
                },
            ),
            Some(
                "leave the pair out (`pairs` / `links`), lower `min_distance`, move the body, \
                 or give the task a `weight`"
                    .into(),
            ),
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
        TaskKind::SelfCollision { pairs, .. } => {
            let tree = world.state.tree();
            let need = |what: &str| {
                loaded.error(
                    &here,
                    format!("task `{}` has no {what} to keep apart", t.name),
                    Some("add `collision: (shipped: true)` or `collision: (bodies: [...])`".into()),
                )
            };
            if res.bodies.len() < 2 {
                return Err(need("two robot bodies"));
            }
            let damper = damper(loaded, &here, &t.kind)?.ok_or_else(|| need("damper"))?;
            let bodies = res.bodies.to_vec();
            let task = match pairs {
                None => lib::SelfCollision::new(tree, bodies, damper),
                Some(links) => {
                    let mut indices = Vec::new();
                    for (a, b) in links {
                        let (a, b) = (res.link(a)?, res.link(b)?);
                        for (i, x) in res.bodies.iter().enumerate() {
                            for (j, y) in res.bodies.iter().enumerate() {
                                if x.link == a && y.link == b && i != j {
                                    indices.push((i.min(j), i.max(j)));
                                }
                            }
                        }
                    }
                    indices.sort_unstable();
                    indices.dedup();
                    if indices.is_empty() {
                        return Err(need("pair of bodies on the links named"));
                    }
                    lib::SelfCollision::with_pairs(tree, bodies, &indices, damper)
                }
            };
            let task = task.map_err(task_error)?;
            let names = |&(i, j): &(usize, usize)| {
                let b = task.bodies();
                (tree.link_name(b[i].link), tree.link_name(b[j].link))
            };
            let pairs: Vec<_> = task.pairs().iter().map(names).collect();
            clear_at_start(loaded, &here, t, &pairs, &task.proximities(world), damper)?;
            Box::new(task)
        }
        TaskKind::Collision { links, bodies, .. } => {
            let tree = world.state.tree();
            let none = |what: &str| {
                loaded.error(
                    &here,
                    format!("task `{}` has no {what}", t.name),
                    Some("add them under `collision`".into()),
                )
            };
            let robot: Vec<Body> = match links {
                None => res.bodies.to_vec(),
                Some(names) => {
                    let ids = names
                        .iter()
                        .map(|n| res.link(n))
                        .collect::<Result<Vec<_>, _>>()?;
                    res.bodies
                        .iter()
                        .filter(|b| ids.contains(&b.link))
                        .cloned()
                        .collect()
                }
            };
            if robot.is_empty() {
                return Err(none("robot bodies"));
            }
            let specs = &loaded.spec.collision.world;
            let (mut kept, mut places) = (Vec::new(), Vec::new());
            for (i, b) in res.world_bodies.iter().enumerate() {
                let name = specs.get(i).and_then(|s| s.name.as_deref());
                if bodies
                    .as_ref()
                    .is_none_or(|n| name.is_some_and(|m| n.iter().any(|x| x == m)))
                {
                    // A named body is its place's: its shape in the place's frame.
                    let place = name.and_then(|n| world.place_id(n));
                    kept.push(match place {
                        Some(_) => Body {
                            offset: Pose::identity(),
                            ..*b
                        },
                        None => *b,
                    });
                    places.push(place);
                }
            }
            for n in bodies.iter().flatten() {
                if !specs.iter().any(|s| s.name.as_deref() == Some(n)) {
                    let named = specs.iter().filter_map(|s| s.name.as_deref());
                    return Err(loaded.unknown("world body", n, named));
                }
            }
            if kept.is_empty() {
                return Err(none("world bodies (`collision: (world: [...])`)"));
            }
            let damper = damper(loaded, &here, &t.kind)?.ok_or_else(|| none("damper"))?;
            let task = lib::Collision::new(tree, robot, kept, damper)
                .and_then(|t| t.with_places(world, &places))
                .map_err(task_error)?;
            let pairs: Vec<_> = task
                .pairs()
                .iter()
                .map(|&(i, j)| {
                    let link = tree.link_name(task.robot_bodies()[i].link);
                    (link, format!("world body {}", j + 1))
                })
                .collect();
            let pairs: Vec<(&str, &str)> = pairs.iter().map(|(a, b)| (*a, b.as_str())).collect();
            clear_at_start(loaded, &here, t, &pairs, &task.proximities(world), damper)?;
            Box::new(task)
        }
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
