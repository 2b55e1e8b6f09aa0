//! The collision tasks from their spec: the dampers (Sec. IV-D), the
//! bodies kept apart or out, and the check that they start clear.

use crate::load::{LoadedSpec, SpecError};
use crate::resolve::Resolver;
use crate::spec::*;
use qpstack_core::spatial::Pose;
use qpstack_core::{Body, Task, TaskError};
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

/// `SelfCollision`: the robot's bodies (of the links `pairs` names, or all)
/// kept apart, clear of each other at the start.
pub(super) fn self_collision(
    res: &Resolver,
    t: &TaskSpec,
    pairs: &Option<Vec<(String, String)>>,
) -> Result<Box<dyn Task>, SpecError> {
    let (loaded, world) = (res.loaded, res.world);
    let here = loaded.name_needle(&t.name);
    let task_error = |e: TaskError| loaded.error(&here, format!("task `{}`: {e}", t.name), None);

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
    Ok(Box::new(task))
}

/// `Collision`: the robot's bodies (of `links`, or all) kept out of the
/// world's (those `bodies` names, or all), clear of them at the start.
pub(super) fn collision(
    res: &Resolver,
    t: &TaskSpec,
    links: &Option<Vec<String>>,
    bodies: &Option<Vec<String>>,
) -> Result<Box<dyn Task>, SpecError> {
    let (loaded, world) = (res.loaded, res.world);
    let here = loaded.name_needle(&t.name);
    let task_error = |e: TaskError| loaded.error(&here, format!("task `{}`: {e}", t.name), None);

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
    Ok(Box::new(task))
}
