//! From a [`Spec`] to the objects of core and tasks: the robot, its world
//! with virtual chains, and the stages of the stack. Every name is checked
//! here, and a mistake points at the spec's text.

use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::spec::*;
use nalgebra::{DVector, Vector3};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::jacobian::{JacobianKind, JointGroup};
use qpstack_core::spatial::{Pose, Twist};
use qpstack_core::stage::Variables;
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{
    AttachedChain, Constraint, Frame, KinematicState, KinematicTree, LinkId, Objective, Stage,
    Task, VirtualChain, World,
};
use qpstack_robots::{by_name_with, load_urdf, UrdfOptions, SHIPPED};
use qpstack_solvers::Backend;
use qpstack_tasks as lib;
use std::sync::Arc;

/// The grasp, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Gripper 1.
    pub e1: LinkId,
    /// Gripper 2.
    pub e2: LinkId,
    /// The frame of (2), (3), (8).
    pub reference: LinkId,
}

/// What a spec builds: the world at its start and the stages.
pub struct Built {
    /// Robot and virtual chains at the initial configuration.
    pub world: World,
    /// The stages, in order.
    pub stages: Vec<Stage>,
    /// The grasp, if the spec has one.
    pub grasp: Option<Grasp>,
    /// Virtual chains that follow the grasp's `F_v`.
    pub following: Vec<usize>,
}

/// Names resolved against a spec and its robot, for library and custom tasks.
pub struct Resolver<'a> {
    /// The spec.
    pub loaded: &'a LoadedSpec,
    /// The robot.
    pub tree: &'a Arc<KinematicTree>,
    /// The world (at the initial configuration) once built.
    pub world: Option<&'a World>,
}

impl Resolver<'_> {
    /// A frame alias or link name.
    pub fn link(&self, name: &str) -> Result<LinkId, SpecError> {
        let spec = &self.loaded.spec;
        let link = spec.frames.get(name).map_or(name, String::as_str);
        self.tree.link(link).map_err(|_| {
            let mut valid: Vec<&str> = spec.frames.keys().map(String::as_str).collect();
            valid.extend(self.tree.links().iter().map(|l| l.name.as_str()));
            self.loaded.unknown("frame", name, valid)
        })
    }

    /// A joint group by name.
    pub fn group(&self, name: &str) -> Result<JointGroup, SpecError> {
        let spec = &self.loaded.spec;
        let joints = spec.groups.get(name).ok_or_else(|| {
            self.loaded
                .unknown("joint group", name, spec.groups.keys().map(String::as_str))
        })?;
        let names: Vec<&str> = joints.iter().map(String::as_str).collect();
        JointGroup::new(self.tree, name, &names).map_err(|e| self.joint_error(&e, &names))
    }

    fn joint_error(&self, e: &qpstack_core::KinematicsError, names: &[&str]) -> SpecError {
        let valid = self.tree.variable_names();
        match names.iter().find(|n| self.tree.variable(n).is_err()) {
            Some(bad) => self.loaded.unknown("joint", bad, valid),
            None => self.loaded.error("groups", e.to_string(), None),
        }
    }

    /// The virtual chain called `name`.
    pub fn chain(&self, name: &str) -> Result<usize, SpecError> {
        let chains = &self.loaded.spec.virtual_chains;
        chains.iter().position(|c| c.name == name).ok_or_else(|| {
            self.loaded.unknown(
                "virtual chain",
                name,
                chains.iter().map(|c| c.name.as_str()),
            )
        })
    }

    fn grasp(&self, why: &str) -> Result<Grasp, SpecError> {
        let g = self.loaded.spec.grasp.as_ref().ok_or_else(|| {
            self.loaded.error(
                why,
                format!("`{why}` needs the spec's `grasp`"),
                Some("add `grasp: (left: \"...\", right: \"...\", reference: \"...\")`".into()),
            )
        })?;
        Ok(Grasp {
            e1: self.link(&g.left)?,
            e2: self.link(&g.right)?,
            reference: self.link(&g.reference)?,
        })
    }

    fn world(&self) -> &World {
        // Tasks are only resolved after the world is built (see `build`).
        match self.world {
            Some(w) => w,
            None => unreachable!("the world is built before any task"),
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
                let [c1, c2] = lib::carried_midpoints(self.world(), g.e1, g.e2);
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

/// Builds the spec's world and stages, custom tasks from `registry`.
pub fn build(loaded: &LoadedSpec, registry: &Registry) -> Result<Built, SpecError> {
    let spec = &loaded.spec;
    let tree = Arc::new(robot(loaded)?);
    let mut res = Resolver {
        loaded,
        tree: &tree,
        world: None,
    };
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
        Some(_) => Some(res.grasp("grasp")?),
        None => None,
    };
    let mut chains = Vec::new();
    let mut following = Vec::new();
    for (k, c) in spec.virtual_chains.iter().enumerate() {
        let mut chain = VirtualChain::prismatic_spherical(&c.name);
        if let Some(v) = c.velocity_limit {
            positive(loaded, "velocity_limit", v)?;
            for l in chain.limits_mut() {
                l.velocity = v;
            }
        }
        let attach = res.link(&c.attach)?;
        let chi = if c.follow_grasp {
            let g = res.grasp("follow_grasp")?;
            following.push(k);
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
        chains.push(AttachedChain { chain, attach, chi });
    }
    let world = World::new(state, chains)
        .map_err(|e| loaded.error("virtual_chains", e.to_string(), None))?;
    res.world = Some(&world);
    let backend = Backend::from_name(&spec.solver.backend).map_err(|e| {
        loaded
            .unknown(
                "solver backend",
                &spec.solver.backend,
                Backend::ALL.iter().map(|(n, _)| *n),
            )
            .with_message(e.to_string())
    })?;
    let mut stages = Vec::new();
    for s in &spec.stages {
        stages.push(stage(&res, s, backend, registry)?);
    }
    if stages.is_empty() {
        return Err(loaded.error("stages", "a spec needs at least one stage".into(), None));
    }
    Ok(Built {
        world,
        stages,
        grasp,
        following,
    })
}

impl SpecError {
    fn with_message(mut self, message: String) -> Self {
        self.message = message;
        self
    }
}

fn robot(loaded: &LoadedSpec) -> Result<KinematicTree, SpecError> {
    let r = &loaded.spec.robot;
    let options = UrdfOptions {
        mobile_base: r.mobile_base,
        locked: r.locked.iter().map(|(k, v)| (k.clone(), *v)).collect(),
    };
    let tree = match (&r.model, &r.urdf) {
        (Some(m), None) => by_name_with(m, &options).map_err(|e| match e {
            qpstack_robots::UrdfError::UnknownRobot { .. } => {
                loaded.unknown("robot", m, SHIPPED.iter().copied())
            }
            other => loaded.error("locked", other.to_string(), None),
        }),
        (None, Some(u)) => load_urdf(&loaded.resolve(u), &options)
            .map_err(|e| loaded.error(&format!("\"{u}\""), e.to_string(), None)),
        _ => Err(loaded.error(
            "robot",
            "the robot needs exactly one of `model` and `urdf`".into(),
            Some("write `model: \"pr2\"` or `urdf: \"path/to/robot.urdf\"`".into()),
        )),
    }?;
    Ok(tree)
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

fn stage(
    res: &Resolver,
    s: &StageSpec,
    backend: Backend,
    registry: &Registry,
) -> Result<Stage, SpecError> {
    let loaded = res.loaded;
    let world = res.world();
    let variables = s
        .variables
        .iter()
        .map(|v| variables(res, v))
        .collect::<Result<Vec<_>, _>>()?;
    let solver = backend
        .solver()
        .map_err(|e| loaded.error("backend", e.to_string(), None))?;
    let mut stage = Stage::new(&s.name, world, &variables, solver)
        .map_err(|e| loaded.error(&format!("\"{}\"", s.name), e.to_string(), None))?;
    if let Some(scale) = s.velocity_limits {
        positive(loaded, "velocity_limits", scale)?;
        stage.limit_velocities(world, scale);
    }
    if let Some(l) = s.objective_level {
        stage.set_objective_level(l);
    }
    let columns = stage.columns().to_vec();
    for (i, t) in s.tasks.iter().enumerate() {
        if s.tasks[..i].iter().any(|o| o.name == t.name) {
            return Err(loaded.error(
                &format!("\"{}\"", t.name),
                format!("two tasks of stage `{}` are called `{}`", s.name, t.name),
                Some("give each task its own name".into()),
            ));
        }
        stage.add_constraint(constraint(res, t, &columns, registry)?);
    }
    for o in &s.objectives {
        stage.add_objective(objective(res, o, &columns)?);
    }
    Ok(stage)
}

fn variables(res: &Resolver, name: &str) -> Result<Variables, SpecError> {
    let spec = &res.loaded.spec;
    if spec.groups.contains_key(name) {
        return Ok(Variables::Joints(res.group(name)?));
    }
    if let Some(k) = spec.virtual_chains.iter().position(|c| c.name == name) {
        return Ok(Variables::Chain(k));
    }
    let valid = spec
        .groups
        .keys()
        .map(String::as_str)
        .chain(spec.virtual_chains.iter().map(|c| c.name.as_str()));
    Err(res
        .loaded
        .unknown("stage variable (joint group or virtual chain)", name, valid))
}

fn columns_of(res: &Resolver, names: &[String]) -> Result<Vec<usize>, SpecError> {
    let world = res.world();
    let mut cols = Vec::new();
    for n in names {
        match variables(res, n)? {
            Variables::Joints(g) => cols.extend_from_slice(g.variables()),
            Variables::Chain(k) => {
                let at = world.chain_offset(k);
                cols.extend(at..at + world.chains()[k].chain.dof());
            }
        }
    }
    Ok(cols)
}

fn constraint(
    res: &Resolver,
    t: &TaskSpec,
    columns: &[usize],
    registry: &Registry,
) -> Result<Constraint, SpecError> {
    let loaded = res.loaded;
    let world = res.world();
    let here = format!("\"{}\"", t.name);
    let task_error = |e: qpstack_core::TaskError| loaded.error(&here, e.to_string(), None);
    let root = world.state.tree().root();
    let reference = |r: &Option<String>| r.as_ref().map_or(Ok(root), |n| res.link(n));
    let (task, relation, desired): (Box<dyn Task>, Relation, Option<Vec<f64>>) = match &t.kind {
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
            let mut start = now;
            if let Some(p) = target.position {
                start.translation = Vector3::from(p.0);
            }
            if let Some(r) = target.rpy {
                start.rotation = Pose::from_xyz_rpy([0.0; 3], r.0).rotation;
            }
            let target = lib::Target::Moving {
                start,
                velocity: Twist::from_row_slice(&target.velocity),
            };
            let part = match part {
                PartSpec::Pose => lib::Part::Pose,
                PartSpec::Position => lib::Part::Position,
                PartSpec::Orientation => lib::Part::Orientation,
            };
            (
                Box::new(lib::FrameTracking::new(
                    &t.name, frame, reference, target, part,
                )),
                Relation::Equal,
                None,
            )
        }
        TaskKind::Admittance { frame, damping } => {
            let a = lib::Admittance::new(&t.name, res.frame(frame)?, root, *damping)
                .map_err(task_error)?;
            (Box::new(a), Relation::Equal, None)
        }
        TaskKind::ClosedLoopOrientation => {
            let g = res.grasp("ClosedLoopOrientation")?;
            let task = lib::closed_loop_orientation(&t.name, world, g.e1, g.e2, g.reference);
            (Box::new(task), Relation::Equal, None)
        }
        TaskKind::ClosedLoopTranslation => {
            let g = res.grasp("ClosedLoopTranslation")?;
            let task = lib::ClosedLoopTranslation::new(&t.name, world, g.e1, g.e2, g.reference);
            (Box::new(task), Relation::Equal, None)
        }
        TaskKind::Coordination { gripper, chain } => {
            let task = lib::coordination(&t.name, world, res.link(gripper)?, res.chain(chain)?)
                .map_err(task_error)?;
            (Box::new(task), Relation::Equal, None)
        }
        TaskKind::Obstacle {
            frame,
            position,
            radius,
            planar,
        } => {
            positive(loaded, "radius", *radius)?;
            let task = lib::ObstacleKeepOut::new(
                &t.name,
                Frame::link(res.link(frame)?),
                Vector3::from(*position),
                *planar,
            );
            (
                Box::new(task),
                Relation::AtLeast,
                Some(vec![radius * radius]),
            )
        }
        TaskKind::Height {
            frame,
            max,
            reference: r,
        } => {
            finite(loaded, "max", *max)?;
            let task = lib::Height::new(&t.name, res.frame(frame)?, reference(r)?);
            (Box::new(task), Relation::AtMost, Some(vec![*max]))
        }
        TaskKind::JointLimits { soft } => (
            Box::new(lib::PositionLimits::new(&t.name, world, columns, *soft)),
            Relation::AtMost,
            None,
        ),
        TaskKind::Posture { reference } => {
            let x0 = world.positions();
            let values = reference
                .clone()
                .unwrap_or_else(|| columns.iter().map(|&c| x0[c]).collect());
            let task = lib::Posture::new(&t.name, columns.to_vec(), values).map_err(task_error)?;
            (Box::new(task), Relation::Equal, None)
        }
        TaskKind::Custom { name, params } => {
            let task = registry.make(name, params, res).map_err(|e| match e {
                crate::registry::RegistryError::Unknown => {
                    loaded.unknown("custom task", name, registry.names())
                }
                crate::registry::RegistryError::Invalid(m) => loaded.error(&here, m, None),
            })?;
            (task, Relation::Equal, None)
        }
    };
    let relation = match t.relation {
        None => relation,
        Some(RelationSpec::Equal) => Relation::Equal,
        Some(RelationSpec::AtMost) => Relation::AtMost,
        Some(RelationSpec::AtLeast) => Relation::AtLeast,
    };
    let rule = ConstraintRule::new(relation, t.gain, t.margin, t.weight)
        .map_err(|e| loaded.error(&here, format!("task `{}`: {e}", t.name), None))?;
    let rule = if t.feed_forward {
        rule
    } else {
        rule.without_feed_forward()
    };
    let desired = t
        .desired
        .clone()
        .or(desired)
        .unwrap_or_else(|| vec![0.0; task.dim()]);
    let dim = task.dim();
    Constraint::new(task, rule)
        .with_desired(DVector::from_vec(desired))
        .map(|c| c.at_level(t.level))
        .map_err(|e| loaded.error(&here, format!("{e} (the task has {dim} rows)"), None))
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
                Some(v) => columns_of(res, v)?,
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
                    let measured = lib::Measured::Arm {
                        tip: res.link(gripper)?,
                        reference: g.reference,
                        group: res.group(group)?,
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
