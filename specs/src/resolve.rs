//! Names in a spec resolved against its robot and world: frame aliases and
//! links, joint groups, virtual chains, the grasp and task frames. Every
//! mistake points at the spec's text with the closest valid name. Library
//! and custom tasks (see [`crate::registry`]) resolve their names here.

use crate::load::{LoadedSpec, SpecError};
use crate::spec::FrameSpec;
use qpstack_core::{
    Body, ChainId, Frame, Grasp, JointGroup, KinematicTree, KinematicsError, LinkId, Variables,
    World,
};
use qpstack_tasks as lib;

/// A frame alias or link name of `tree`.
pub(crate) fn link_in(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
    name: &str,
) -> Result<LinkId, SpecError> {
    let spec = &loaded.spec;
    let links = || tree.links().iter().map(|l| l.name.as_str());
    match spec.frames.get(name) {
        // An alias names a link: a misspelt one is the link's mistake.
        Some(link) => tree
            .link(link)
            .map_err(|_| loaded.unknown("link (in `frames`)", link, links())),
        None => tree.link(name).map_err(|_| {
            let mut valid: Vec<&str> = spec.frames.keys().map(String::as_str).collect();
            valid.extend(links());
            loaded.unknown("frame", name, valid)
        }),
    }
}

/// The spec's grasp in `tree`; `why` names what needs it.
pub(crate) fn grasp_in(
    loaded: &LoadedSpec,
    tree: &KinematicTree,
    why: &str,
) -> Result<Grasp, SpecError> {
    let g = loaded.spec.grasp.as_ref().ok_or_else(|| {
        loaded.error(
            why,
            format!("`{why}` needs the spec's `grasp`"),
            Some("add `grasp: (left: \"...\", right: \"...\", reference: \"...\")`".into()),
        )
    })?;
    Ok(Grasp {
        e1: link_in(loaded, tree, &g.left)?,
        e2: link_in(loaded, tree, &g.right)?,
        reference: link_in(loaded, tree, &g.reference)?,
    })
}

/// What a phase's target is relative to, or a distance is measured to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Anchor {
    /// A frame of the robot (a link, or a named body on one).
    Frame(Frame),
    /// A place of the world (a named world body), where it is at the time.
    Place(qpstack_core::PlaceId),
}

impl Anchor {
    /// Its pose in `reference`'s frame at `world`'s state.
    pub fn pose(
        &self,
        world: &World,
        reference: LinkId,
    ) -> Result<qpstack_core::Pose, KinematicsError> {
        match self {
            Anchor::Frame(f) => world.pose(f, reference),
            Anchor::Place(id) => {
                let root = world.state.tree().root();
                let place =
                    world
                        .places()
                        .get(id.0)
                        .ok_or_else(|| KinematicsError::FrameNotFound {
                            name: format!("place #{}", id.0),
                            closest: Vec::new(),
                        })?;
                Ok(world.state.relative_pose(reference, root) * place.pose)
            }
        }
    }
}

/// Names resolved against a spec and its world at the initial configuration.
pub struct Resolver<'a> {
    /// The spec.
    pub loaded: &'a LoadedSpec,
    /// The robot and its virtual chains at the initial configuration.
    pub world: &'a World,
    /// The robot's collision bodies (the spec's `collision`).
    pub bodies: &'a [Body],
    /// The collision bodies fixed in the world.
    pub world_bodies: &'a [Body],
}

impl Resolver<'_> {
    fn tree(&self) -> &KinematicTree {
        self.world.state.tree()
    }

    /// A frame alias or link name.
    pub fn link(&self, name: &str) -> Result<LinkId, SpecError> {
        link_in(self.loaded, self.tree(), name)
    }

    /// A joint group by name.
    pub fn group(&self, name: &str) -> Result<JointGroup, SpecError> {
        let spec = &self.loaded.spec;
        let joints = spec.groups.get(name).ok_or_else(|| {
            self.loaded
                .unknown("joint group", name, spec.groups.keys().map(String::as_str))
        })?;
        let names: Vec<&str> = joints.iter().map(String::as_str).collect();
        let tree = self.tree();
        JointGroup::new(tree, name, &names).map_err(|e| {
            match names.iter().find(|n| tree.variable(n).is_err()) {
                // A joint of the robot that `locked` holds is no variable.
                Some(bad) if self.loaded.spec.robot.locked.contains_key(*bad) => self.loaded.error(
                    &format!("\"{bad}\""),
                    format!("joint `{bad}` of group `{name}` is locked, so it is no variable"),
                    Some("remove it from the group, or from `locked`".into()),
                ),
                Some(bad) => self.loaded.unknown("joint", bad, tree.variable_names()),
                None => self.loaded.error("groups", e.to_string(), None),
            }
        })
    }

    /// The virtual chain called `name`.
    pub fn chain(&self, name: &str) -> Result<ChainId, SpecError> {
        self.world.chain_id(name).map_err(|_| {
            let chains = &self.loaded.spec.virtual_chains;
            self.loaded.unknown(
                "virtual chain",
                name,
                chains.iter().map(|c| c.name.as_str()),
            )
        })
    }

    /// The spec's grasp; `why` names what needs it.
    pub fn grasp(&self, why: &str) -> Result<Grasp, SpecError> {
        grasp_in(self.loaded, self.tree(), why)
    }

    /// A joint group or virtual chain, as stage variables.
    pub fn variables(&self, name: &str) -> Result<Variables, SpecError> {
        let spec = &self.loaded.spec;
        if spec.groups.contains_key(name) {
            return Ok(Variables::Joints(self.group(name)?));
        }
        if spec.virtual_chains.iter().any(|c| c.name == name) {
            return Ok(Variables::Chain(self.chain(name)?));
        }
        let valid = spec
            .groups
            .keys()
            .map(String::as_str)
            .chain(spec.virtual_chains.iter().map(|c| c.name.as_str()));
        Err(self
            .loaded
            .unknown("stage variable (joint group or virtual chain)", name, valid))
    }

    /// The velocity columns of groups and chains `names`, in order.
    pub fn columns(&self, names: &[String]) -> Result<Vec<usize>, SpecError> {
        let mut cols = Vec::new();
        for n in names {
            let v = self.variables(n)?;
            let c = self
                .world
                .columns(&v)
                .map_err(|e| self.loaded.error(&format!("\"{n}\""), e.to_string(), None))?;
            cols.extend(c);
        }
        Ok(cols)
    }

    /// A named collision body (a named world body is a place of the world,
    /// which moves) or else a frame alias or link.
    pub fn anchor(&self, name: &str) -> Result<Anchor, SpecError> {
        if let Some(id) = self.world.place_id(name) {
            return Ok(Anchor::Place(id));
        }
        let c = &self.loaded.spec.collision;
        let on_robot = c.bodies.iter().find(|b| b.name.as_deref() == Some(name));
        match on_robot {
            Some(b) => Ok(Anchor::Frame(Frame::Link {
                // A robot body has a link (collision_bodies refused it otherwise).
                link: self.link(b.link.as_deref().unwrap_or_default())?,
                offset: qpstack_core::Pose::from_xyz_rpy(
                    b.position.map_or([0.0; 3], |p| p.0),
                    b.rpy.map_or([0.0; 3], |r| r.0),
                ),
            })),
            None => self
                .link(name)
                .map(|l| Anchor::Frame(Frame::link(l)))
                .map_err(|e| {
                    let bodies: Vec<&str> = c
                        .bodies
                        .iter()
                        .chain(&c.world)
                        .filter_map(|b| b.name.as_deref())
                        .collect();
                    if bodies.is_empty() {
                        e
                    } else {
                        let mut valid = bodies;
                        valid.extend(self.loaded.spec.frames.keys().map(String::as_str));
                        self.loaded.unknown("body or frame", name, valid)
                    }
                }),
        }
    }

    /// A frame of a task.
    pub fn frame(&self, f: &FrameSpec) -> Result<Frame, SpecError> {
        match f {
            FrameSpec::Link(name) => Ok(Frame::link(self.link(name)?)),
            FrameSpec::VirtualTip(name) => Ok(Frame::VirtualTip {
                chain: self.chain(name)?,
            }),
            FrameSpec::Carried(gripper) => {
                let g = self.grasp("Carried")?;
                let link = self.link(gripper)?;
                let [c1, c2] = lib::carried_midpoints(self.world, g.e1, g.e2);
                if link == g.e1 {
                    Ok(c1)
                } else if link == g.e2 {
                    Ok(c2)
                } else {
                    Err(self.loaded.error(
                        &format!("\"{gripper}\""),
                        format!("`{gripper}` is not a gripper of the grasp"),
                        Some("name the grasp's `left` or `right` frame".into()),
                    ))
                }
            }
        }
    }
}
