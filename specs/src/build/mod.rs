//! From a [`Spec`](crate::spec::Spec) to the objects of core and tasks: the robot, its world
//! with virtual chains, and the stages. Every name is resolved by
//! [`crate::resolve`], and a mistake points at the spec's text; each
//! library task states its own relation and desired value and checks its
//! own parameters, so this module only maps spec fields onto constructors:
//! the robot and collision bodies (`robot`), stages (`stage`), tasks
//! (`task`), trajectories (`trajectory`) and objectives (`objective`).

use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::resolve::{grasp_in, link_in, Resolver};
use nalgebra::DVector;
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{
    AttachedChain, Body, ChainId, Grasp, KinematicState, KinematicTree, PlaceId, Stage,
    VirtualChain, World,
};
use qpstack_tasks::trajectory::Trajectory;
use std::sync::Arc;

mod collision;
mod objective;
mod robot;
mod stage;
mod task;
mod trajectory;

pub(crate) use robot::{collision_bodies, robot};
use stage::stage;
use trajectory::trajectory;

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
    loaded.each_once("virtual chain", spec.virtual_chains.iter().map(|c| &c.name))?;
    loaded.each_once("stage", spec.stages.iter().map(|s| &s.name))?;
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
    loaded.each_once(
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

pub(super) fn finite(loaded: &LoadedSpec, what: &str, v: f64) -> Result<(), SpecError> {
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

pub(super) fn positive(loaded: &LoadedSpec, what: &str, v: f64) -> Result<(), SpecError> {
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
