//! From a [`Spec`] to the objects of core and tasks: the robot, its world
//! with virtual chains, and the stages. Every name is resolved by
//! [`crate::resolve`], and a mistake points at the spec's text; each
//! library task states its own relation and desired value and checks its
//! own parameters, so this file only maps spec fields onto constructors.

use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::resolve::{grasp_in, link_in, Resolver};
use crate::spec::*;
use nalgebra::{DVector, Vector3};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::jacobian::JacobianKind;
use qpstack_core::spatial::{Pose, Twist};
use qpstack_core::stage::check_name;
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{
    AttachedChain, Body, ChainId, Constraint, Frame, Grasp, KinematicState, KinematicTree,
    Objective, PlaceId, Shape, Stage, Task, TaskError, VirtualChain, World,
};
use qpstack_robots::{by_name_with, default_options, load_urdf, UrdfOptions, SHIPPED};
use qpstack_tasks as lib;
use qpstack_tasks::collision::Damper;
use qpstack_tasks::trajectory::{Circle, Interpolation, Trajectory, Waypoint, Waypoints};
use std::sync::Arc;

/// What a spec builds: the world at its start and the stages.
pub struct Built {
    /// Robot and virtual chains at the initial configuration.
    pub world: World,
    /// The stages, in order.
    pub stages: Vec<Stage>,
    /// The grasp, if the spec has one.
    pub grasp: Option<Grasp>,
    /// Virtual chains that follow the grasp's `F_v`.
    pub following: Vec<ChainId>,
    /// The program of the spec's `phases` (none without).
    pub program: Option<crate::program::Program>,
    /// The world's places that move on their own (named world bodies with a `motion`).
    pub motions: Vec<(PlaceId, Trajectory)>,
}

/// Builds the spec's world and stages, custom tasks from `registry`.
pub fn build(loaded: &LoadedSpec, registry: &Registry) -> Result<Built, SpecError> {
    loaded.blame_overrides(|l| build_loaded(l, registry))
}

fn build_loaded(loaded: &LoadedSpec, registry: &Registry) -> Result<Built, SpecError> {
    let spec = &loaded.spec;
    let tree = Arc::new(robot(loaded)?);
    frame_aliases(loaded, &tree)?;
    let mut q = vec![0.0; tree.dof()];
    for (name, value) in &spec.robot.initial {
        let i = tree
            .variable(name)
            .map_err(|_| loaded.unknown("joint", name, tree.variable_names()))?;
        finite(loaded, name, *value)?;
        q[i] = *value;
    }
    let state = KinematicState::new(tree.clone(), &q)
        .map_err(|e| loaded.error("initial", e.to_string(), None))?;
    let grasp = match &spec.grasp {
        Some(g) => {
            let grasp = grasp_in(loaded, &tree, "grasp")?;
            if grasp.e1 == grasp.e2 {
                return Err(loaded.error(
                    "grasp:",
                    format!(
                        "the grasp's `left` and `right` are the same frame (`{}`)",
                        g.left
                    ),
                    Some("name two grippers".into()),
                ));
            }
            Some(grasp)
        }
        None => None,
    };
    for (name, joints) in &spec.groups {
        if joints.is_empty() {
            return Err(loaded.error(
                &format!("\"{name}\""),
                format!("joint group `{name}` has no joint"),
                Some("list its joints, or remove it".into()),
            ));
        }
    }
    once(
        loaded,
        "virtual chain",
        spec.virtual_chains.iter().map(|c| &c.name),
    )?;
    once(loaded, "stage", spec.stages.iter().map(|s| &s.name))?;
    let mut chains = Vec::new();
    let mut follows = Vec::new();
    for c in &spec.virtual_chains {
        let mut chain = VirtualChain::prismatic_spherical(&c.name);
        if let Some(v) = c.velocity_limit {
            positive(loaded, "velocity_limit", v)?;
            for l in chain.limits_mut() {
                l.velocity = v;
            }
        }
        let attach = link_in(loaded, &tree, &c.attach)?;
        let chi = if c.follow_grasp {
            let g = grasp_in(loaded, &tree, "follow_grasp")?;
            let (fv, _) = virtual_end_effector(
                &state.relative_pose(attach, g.e1),
                &state.relative_pose(attach, g.e2),
                None,
            );
            chain
                .inverse(&fv, None)
                .map_err(|e| loaded.error(&c.name, e.to_string(), None))?
        } else {
            DVector::zeros(chain.dof())
        };
        follows.push(c.follow_grasp);
        chains.push(AttachedChain { chain, attach, chi });
    }
    let mut world = World::new(state, chains)
        .map_err(|e| loaded.error("virtual_chains", e.to_string(), None))?;
    let following = world
        .chain_ids()
        .zip(follows)
        .filter_map(|(id, f)| f.then_some(id))
        .collect();
    let (bodies, world_bodies) = collision_bodies(loaded, &tree)?;
    let c = &spec.collision;
    once(
        loaded,
        "body",
        c.bodies
            .iter()
            .chain(&c.world)
            .filter_map(|b| b.name.as_ref()),
    )?;
    let motions = places(loaded, &mut world, &world_bodies)?;
    let res = Resolver {
        loaded,
        world: &world,
        bodies: &bodies,
        world_bodies: &world_bodies,
    };
    let mut stages = Vec::new();
    for s in &spec.stages {
        stages.push(stage(&res, s, registry)?);
    }
    if stages.is_empty() {
        return Err(loaded.error("stages", "a spec needs at least one stage".into(), None));
    }
    let program = crate::program::plan(&res, &stages)?;
    Ok(Built {
        world,
        stages,
        grasp,
        following,
        program,
        motions,
    })
}

/// Every named world body becomes a place of `world`, at its pose; returns
/// the motions of those that have one.
fn places(
    loaded: &LoadedSpec,
    world: &mut World,
    bodies: &[Body],
) -> Result<Vec<(PlaceId, Trajectory)>, SpecError> {
    let mut motions = Vec::new();
    for (b, body) in loaded.spec.collision.world.iter().zip(bodies) {
        let Some(name) = &b.name else {
            if b.motion.is_some() {
                return Err(loaded.error(
                    "motion:",
                    "a moving world body needs a `name`".into(),
                    Some("add `name: \"...\"`, by which the controller moves it too".into()),
                ));
            }
            continue;
        };
        let here = loaded.name_needle(name);
        let id = world
            .add_place(name, body.offset)
            .map_err(|e| loaded.error(&here, format!("world body `{name}`: {e}"), None))?;
        if let Some(m) = &b.motion {
            motions.push((id, trajectory(loaded, &here, m, body.offset)?));
        }
    }
    Ok(motions)
}

/// Each alias of `frames` names a link of `tree`, is no link's own name
/// (it would redirect every use of that link) and is used somewhere.
fn frame_aliases(loaded: &LoadedSpec, tree: &KinematicTree) -> Result<(), SpecError> {
    let spec = &loaded.spec;
    let at = |alias: &str| format!("\"{alias}\":");
    let mut rest = spec.clone();
    rest.frames.clear();
    // (the spec serialises: its fields are strings, numbers and maps of them)
    let value = serde_json::to_value(&rest).unwrap_or_default();
    let mut used = std::collections::BTreeSet::new();
    strings_in(&value, &mut used);
    for (alias, link) in &spec.frames {
        if tree.link(alias).is_ok() {
            return Err(loaded.error(
                &at(alias),
                format!(
                    "frame alias `{alias}` is also the name of a link: it would redirect every \
                     use of that link"
                ),
                Some("give the alias a name no link has".into()),
            ));
        }
        if tree.link(link).is_err() {
            let message = if link == alias {
                format!("frame alias `{alias}` names itself, not a link")
            } else if spec.frames.contains_key(link) {
                format!("frame alias `{alias}` names another alias, `{link}`, not a link")
            } else {
                return Err(loaded.unknown(
                    "link (in `frames`)",
                    link,
                    tree.links().iter().map(|l| l.name.as_str()),
                ));
            };
            return Err(loaded.error(
                &at(alias),
                message,
                Some("an alias names a link of the robot".into()),
            ));
        }
        if !used.contains(alias.as_str()) {
            return Err(loaded.error(
                &at(alias),
                format!("frame alias `{alias}` is never used"),
                Some("use it, or remove it".into()),
            ));
        }
    }
    Ok(())
}

/// Every string in `value`.
fn strings_in<'a>(value: &'a serde_json::Value, out: &mut std::collections::BTreeSet<&'a str>) {
    match value {
        serde_json::Value::String(s) => {
            out.insert(s);
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| strings_in(v, out)),
        serde_json::Value::Object(fields) => {
            for (k, v) in fields {
                out.insert(k);
                strings_in(v, out);
            }
        }
        _ => {}
    }
}

pub(crate) fn robot(loaded: &LoadedSpec) -> Result<KinematicTree, SpecError> {
    let r = &loaded.spec.robot;
    let locked = r.locked.iter().map(|(k, v)| (k.clone(), *v)).collect();
    let tree = match (&r.model, &r.urdf) {
        (Some(m), None) => default_options(m)
            .and_then(|own| {
                let options = UrdfOptions {
                    mobile_base: r.mobile_base.unwrap_or(own.mobile_base),
                    locked,
                };
                by_name_with(m, &options)
            })
            .map_err(|e| match e {
                qpstack_robots::UrdfError::UnknownRobot { .. } => {
                    loaded.unknown("robot", m, SHIPPED.iter().copied())
                }
                other => loaded.error("locked", other.to_string(), None),
            }),
        (None, Some(u)) => {
            let options = UrdfOptions {
                mobile_base: r.mobile_base.unwrap_or(false),
                locked,
            };
            load_urdf(&loaded.resolve(u), &options)
                .map_err(|e| loaded.error(&format!("\"{u}\""), e.to_string(), None))
        }
        _ => Err(loaded.error(
            "robot",
            "the robot needs exactly one of `model` and `urdf`".into(),
            Some("write `model: \"pr2\"` or `urdf: \"path/to/robot.urdf\"`".into()),
        )),
    }?;
    Ok(tree)
}

/// The spec's collision bodies: the robot's (the shipped set if asked for,
/// then `bodies`) and the world's.
pub(crate) fn collision_bodies(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
) -> Result<(Vec<Body>, Vec<Body>), SpecError> {
    let c = &loaded.spec.collision;
    let mut robot = Vec::new();
    if c.shipped {
        let model = loaded.spec.robot.model.as_deref().unwrap_or("");
        let shipped = match model {
            "pr2" => qpstack_robots::pr2_collision_bodies(tree),
            "ur5e" => qpstack_robots::ur5e_collision_bodies(tree),
            _ => {
                return Err(loaded.error(
                    "shipped:",
                    "`shipped: true` needs a shipped `model` (pr2, ur5e)".into(),
                    Some("list the robot's `bodies` instead".into()),
                ))
            }
        };
        robot = shipped.map_err(|e| loaded.error("shipped:", e.to_string(), None))?;
    }
    if c.from_urdf {
        let Some(urdf) = &loaded.spec.robot.urdf else {
            return Err(loaded.error(
                "from_urdf:",
                "`from_urdf: true` reads the `urdf:` robot's <collision> elements, and this robot is a shipped model (whose URDF has none)".into(),
                Some("write `shipped: true` for the model's capsules".into()),
            ));
        };
        let read = qpstack_robots::load_urdf_collision(&loaded.resolve(urdf), tree)
            .map_err(|e| loaded.error("from_urdf:", e.to_string(), None))?;
        // A link the spec gives bodies keeps only the spec's.
        let mut named = Vec::new();
        for b in &c.bodies {
            if let Some(l) = &b.link {
                named.push(link_in(loaded, tree, l)?);
            }
        }
        robot.extend(read.bodies.into_iter().filter(|b| !named.contains(&b.link)));
    }
    for b in &c.bodies {
        let link = b.link.as_ref().ok_or_else(|| {
            loaded.error(
                "bodies:",
                "a robot body needs its `link`".into(),
                Some("add `link: \"...\"`, or put the body under `world`".into()),
            )
        })?;
        let link = link_in(loaded, tree, link)?;
        let what = format!("body {} (on `{}`)", robot.len() + 1, tree.link_name(link));
        robot.push(body(loaded, tree, link, b, (&what, "bodies:"))?);
    }
    let mut world = Vec::new();
    for b in &c.world {
        if b.link.is_some() {
            return Err(loaded.error(
                "world:",
                "a world body is fixed in the world: it has no `link`".into(),
                Some("put it under `bodies`, or remove `link`".into()),
            ));
        }
        let what = format!("world body {}", world.len() + 1);
        world.push(body(loaded, tree, tree.root(), b, (&what, "world:"))?);
    }
    Ok((robot, world))
}

/// One body of the spec on `link`.
fn body(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
    link: qpstack_core::LinkId,
    b: &BodySpec,
    (what, here): (&str, &str),
) -> Result<Body, SpecError> {
    let v = |x: &Xyz| Vector3::from(x.0);
    let shape = match (&b.sphere, &b.capsule, &b.cuboid) {
        (Some(s), None, None) => Shape::Sphere {
            centre: s.centre.as_ref().map_or_else(Vector3::zeros, v),
            radius: s.radius,
        },
        (None, Some(c), None) => Shape::Capsule {
            a: v(&c.a),
            b: v(&c.b),
            radius: c.radius,
        },
        (None, None, Some(x)) => Shape::Box {
            half_extents: v(&x.half_extents),
        },
        _ => {
            return Err(loaded.error(
                "collision:",
                "a body is one `sphere`, `capsule` or `box`".into(),
                Some("give each body exactly one shape".into()),
            ))
        }
    };
    let offset = Pose::from_xyz_rpy(
        b.position.map_or([0.0; 3], |p| p.0),
        b.rpy.map_or([0.0; 3], |r| r.0),
    );
    Body::new(tree, link, offset, shape)
        .map_err(|e| loaded.error(here, format!("collision {what}: {e}"), None))
}

/// The damper of a collision task kind (`None` for any other kind).
fn damper(loaded: &LoadedSpec, here: &str, kind: &TaskKind) -> Result<Option<Damper>, SpecError> {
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
fn axis_char(loaded: &LoadedSpec, here: &str, axis: &str) -> Result<char, SpecError> {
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
fn clear_at_start(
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

/// Each of `names` (of `what`s) once; the second of a pair is located.
pub(crate) fn once<'a>(
    loaded: &LoadedSpec,
    what: &str,
    names: impl Iterator<Item = &'a String>,
) -> Result<(), SpecError> {
    let names: Vec<&String> = names.collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(loaded.error_at(
                &format!("\"{n}\""),
                1,
                format!("two {what}s are called `{n}`"),
                Some(format!("give each {what} its own name")),
            ));
        }
    }
    Ok(())
}

fn finite(loaded: &LoadedSpec, what: &str, v: f64) -> Result<(), SpecError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(loaded.error(
            what,
            format!("`{what}` must be a finite number, got {v}"),
            None,
        ))
    }
}

fn positive(loaded: &LoadedSpec, what: &str, v: f64) -> Result<(), SpecError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(loaded.error(
            what,
            format!("`{what}` must be a finite number > 0, got {v}"),
            None,
        ))
    }
}

fn stage(res: &Resolver, s: &StageSpec, registry: &Registry) -> Result<Stage, SpecError> {
    let loaded = res.loaded;
    let world = res.world;
    let here = loaded.name_needle(&s.name);
    let named = |name: &str, what: &str| {
        check_name(name).map_err(|reason| {
            // Located at the name's start: the source may spell what follows
            // a control character as an escape.
            let start: String = name
                .chars()
                .take_while(|c| !c.is_control() && !matches!(c, '\\' | '"'))
                .collect();
            loaded.error(
                &format!("name: \"{start}"),
                format!("{what} name `{}`: {reason}", name.escape_debug()),
                None,
            )
        })
    };
    named(&s.name, "stage")?;
    for t in &s.tasks {
        named(&t.name, "task")?;
    }
    let variables = s
        .variables
        .iter()
        .map(|v| res.variables(v))
        .collect::<Result<Vec<_>, _>>()?;
    let mut stage = Stage::new(&s.name, world, &variables)
        .map_err(|e| loaded.error(&here, e.to_string(), None))?;
    if let Some(scale) = s.velocity_limits {
        positive(loaded, "velocity_limits", scale)?;
        stage.limit_velocities(world, scale);
    }
    if let Some(l) = s.objective_level {
        stage.set_objective_level(l);
    }
    if let Some(d) = s.damping {
        stage.set_damping(d).map_err(|e| {
            loaded.error(
                "damping",
                e.to_string(),
                Some("write a small number such as 1e-4, or 0 for exact levels".into()),
            )
        })?;
    }
    let columns = stage.columns().to_vec();
    if let Some(limits) = &s.acceleration_limits {
        let (max, period) = accelerations(loaded, world, &columns, limits)?;
        stage
            .limit_accelerations(&max, period)
            .map_err(|e| loaded.error("acceleration_limits", e.to_string(), None))?;
    }
    if s.tasks.is_empty() && s.objectives.is_empty() {
        return Err(loaded.error(
            &here,
            format!("stage `{}` has neither a task nor an objective", s.name),
            Some("give it a task or an objective, or remove it".into()),
        ));
    }
    for (i, t) in s.tasks.iter().enumerate() {
        if s.tasks[..i].iter().any(|o| o.name == t.name) {
            // Located where it is given the second time.
            let before = s.tasks[..i].iter().filter(|o| o.name == t.name).count();
            return Err(loaded.error_at(
                &format!("name: \"{}\"", t.name),
                before,
                format!("two tasks of stage `{}` are called `{}`", s.name, t.name),
                Some("give each task its own name".into()),
            ));
        }
        let c = constraint(res, t, &columns, registry)?;
        stage
            .add_constraint(c)
            .map_err(|e| loaded.error(&here, e.to_string(), None))?;
    }
    for o in &s.objectives {
        stage.add_objective(objective(res, o, &columns)?);
    }
    Ok(stage)
}

/// A stage's acceleration limits, one per column (`∞` for none), and the
/// control period: `max` for every variable, `joints` by name over it; the
/// period given, else the scenario's.
fn accelerations(
    loaded: &LoadedSpec,
    world: &World,
    columns: &[usize],
    limits: &AccelerationLimits,
) -> Result<(Vec<f64>, f64), SpecError> {
    let check = |what: &str, a: f64| {
        if a.is_finite() && a > 0.0 {
            Ok(a)
        } else {
            Err(loaded.error(
                what,
                format!("an acceleration limit must be a finite number > 0, got {a}"),
                Some("write it in rad/s² (m/s² for a prismatic joint)".into()),
            ))
        }
    };
    let all = limits.max.map(|a| check("max:", a)).transpose()?;
    let mut max = vec![all.unwrap_or(f64::INFINITY); columns.len()];
    let names: Vec<String> = columns.iter().map(|&c| world.column_name(c)).collect();
    for (name, &a) in &limits.joints {
        let Some(j) = names.iter().position(|n| n == name) else {
            return Err(loaded.unknown(
                "joint of this stage",
                name,
                names.iter().map(String::as_str),
            ));
        };
        max[j] = check(&format!("\"{name}\""), a)?;
    }
    if all.is_none() && limits.joints.is_empty() {
        return Err(loaded.error(
            "acceleration_limits",
            "acceleration limits need `max` (every variable) or `joints` (by name)".into(),
            Some("write `acceleration_limits: (max: 5.0)`".into()),
        ));
    }
    let rate = loaded.spec.scenario.as_ref().map(|s| s.rate);
    let period = match (limits.period, rate) {
        (Some(p), _) if !(p.is_finite() && p > 0.0) => {
            return Err(loaded.error(
                "period:",
                format!("the control period must be a finite number > 0 s, got {p}"),
                None,
            ))
        }
        (Some(p), Some(r)) if (p * r - 1.0).abs() > 1e-9 => {
            return Err(loaded.error(
                "period:",
                format!("the acceleration limits' period {p} s is not the scenario's 1/{r} s"),
                Some("leave `period` out: it defaults to the scenario's".into()),
            ))
        }
        (Some(p), _) => p,
        (None, Some(r)) => 1.0 / r,
        (None, None) => {
            return Err(loaded.error(
                "acceleration_limits",
                "acceleration limits need the control period, and the spec has no scenario".into(),
                Some("add `period: 0.002` (s) to `acceleration_limits`".into()),
            ))
        }
    };
    Ok((max, period))
}

/// The task a [`TaskKind`] names.
fn task(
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

/// The trajectory a `Track` target describes; `now` is the frame's initial
/// pose (the default start, orientation and waypoint orientation).
fn trajectory(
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

fn constraint(
    res: &Resolver,
    t: &TaskSpec,
    columns: &[usize],
    registry: &Registry,
) -> Result<Constraint, SpecError> {
    let loaded = res.loaded;
    let here = loaded.name_needle(&t.name);
    let task = task(res, t, columns, registry)?;
    let relation = match t.relation {
        None => task.relation(),
        Some(RelationSpec::Equal) => Relation::Equal,
        Some(RelationSpec::AtMost) => Relation::AtMost,
        Some(RelationSpec::AtLeast) => Relation::AtLeast,
    };
    let gain = match (damper(loaded, &here, &t.kind)?, t.gain) {
        (Some(_), Some(_)) => {
            return Err(loaded.error(
                &here,
                format!(
                    "task `{}`: a collision task's gain is its damper's, ξ/(d_i − d_s)",
                    t.name
                ),
                Some("remove `gain`; set `approach_speed` instead".into()),
            ))
        }
        (Some(d), None) => {
            if t.margin >= d.influence_distance() - d.min_distance() {
                return Err(loaded.error(
                    &here,
                    format!("task `{}`: the margin must be below d_i − d_s", t.name),
                    None,
                ));
            }
            d.gain()
        }
        (None, g) => g.unwrap_or(1.0),
    };
    let rule = ConstraintRule::new(relation, gain, t.margin, t.weight)
        .map_err(|e| loaded.error(&here, format!("task `{}`: {e}", t.name), None))?;
    let rule = if t.feed_forward {
        rule
    } else {
        rule.without_feed_forward()
    };
    let dim = task.dim();
    let c = Constraint::new(&t.name, task, rule).at_level(t.level);
    match &t.desired {
        None => Ok(c),
        Some(d) => c
            .with_desired(DVector::from_column_slice(d))
            .map_err(|e| loaded.error(&here, format!("{e} (the task has {dim} rows)"), None)),
    }
}

fn objective(
    res: &Resolver,
    o: &ObjectiveSpec,
    columns: &[usize],
) -> Result<Box<dyn Objective>, SpecError> {
    let loaded = res.loaded;
    match o {
        ObjectiveSpec::Regularisation { weight, variables } => {
            let cols = match variables {
                Some(v) => {
                    let cols = res.columns(v)?;
                    if let Some(c) = cols.iter().find(|c| !columns.contains(c)) {
                        let name = res.world.column_name(*c);
                        // Located at this objective: count the ones written before it.
                        let nth = loaded
                            .spec
                            .stages
                            .iter()
                            .flat_map(|s| &s.objectives)
                            .filter(|x| matches!(x, ObjectiveSpec::Regularisation { .. }))
                            .position(|x| std::ptr::eq(x, o))
                            .unwrap_or(0);
                        return Err(loaded.error_at(
                            "Regularisation",
                            nth,
                            format!("`{name}` is not a variable of this stage: an objective weighs only the stage's variables"),
                            Some("name groups or chains of the stage's `variables`".into()),
                        ));
                    }
                    cols
                }
                None => columns.to_vec(),
            };
            let r = lib::Regularisation::new("regularisation", cols, *weight)
                .map_err(|e| loaded.error("Regularisation", e.to_string(), None))?;
            Ok(Box::new(r))
        }
        ObjectiveSpec::Manipulability {
            of,
            weight,
            translational,
        } => {
            let (name, measured) = match of {
                ManipulabilitySpec::Arm { gripper, group } => {
                    let g = res.grasp("Manipulability")?;
                    let (tip, joints) = (res.link(gripper)?, res.group(group)?);
                    let tree = res.world.state.tree();
                    let moving = tree.moving(tip);
                    if let Some(&v) = joints.variables().iter().find(|v| !moving.contains(v)) {
                        return Err(loaded.error(
                            &format!("\"{group}\""),
                            format!(
                                "joint `{}` of group `{group}` does not move `{gripper}`: (9) is of the joints between the gripper and the grasp's reference",
                                tree.variable_names()[v]
                            ),
                            Some("name the group of that gripper's arm".into()),
                        ));
                    }
                    let measured = lib::Measured::Arm {
                        tip,
                        reference: g.reference,
                        group: joints,
                    };
                    (format!("manipulability {gripper}"), measured)
                }
                ManipulabilitySpec::VirtualChain(c) => (
                    format!("manipulability {c}"),
                    lib::Measured::VirtualChain {
                        chain: res.chain(c)?,
                    },
                ),
            };
            let rows = if *translational { 0..3 } else { 0..6 };
            let m = lib::ManipulabilityObjective::new(
                &name,
                measured,
                JacobianKind::Spatial,
                rows,
                *weight,
            )
            .map_err(|e| loaded.error("Manipulability", e.to_string(), None))?;
            Ok(Box::new(m))
        }
    }
}
