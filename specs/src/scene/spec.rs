//! The scene of a spec's run: the robot's tree, which time-series columns
//! hold its joints, and what the spec adds to it — the grasp, the tracked
//! frames, obstacles, height limits and the solids.

use super::{Geometry, HeightLimit, Obstacle, Placed, Role, Solids};
use crate::controller::Controller;
use crate::load::{LoadedSpec, SpecError};
use crate::resolve::link_in;
use crate::spec::{FrameSpec, TaskKind};
use qpstack_core::{KinematicTree, LinkId};
use std::sync::Arc;

/// What the replay draws besides the time series: the robot's tree, which
/// columns hold its joints, and the spec's geometry.
#[derive(Debug, Clone)]
pub struct Scene {
    pub(crate) tree: Arc<KinematicTree>,
    /// The time series column of each tree variable, in variable order.
    pub(crate) q_columns: Vec<String>,
    /// The grasp's grippers (the table is drawn between them).
    pub(crate) grasp: Option<(LinkId, LinkId)>,
    /// Frames whose paths are drawn: `(label, link)`.
    pub(crate) tools: Vec<(String, LinkId)>,
    pub(crate) obstacles: Vec<Obstacle>,
    pub(crate) heights: Vec<HeightLimit>,
    /// The robot and world as shaded solids.
    pub(crate) solids: Solids,
    /// The URDF's visuals left out of the solids, and why.
    pub(crate) not_drawn: Vec<String>,
}

impl Scene {
    /// The scene of `loaded`'s spec for its controller `controller`.
    pub fn new(loaded: &LoadedSpec, controller: &Controller) -> Result<Self, SpecError> {
        let world = controller.world();
        let tree = world.state.tree().clone();
        let q_columns = world
            .robot_columns()
            .map(|c| format!("q/{}", world.column_name(c)))
            .collect();
        let spec = &loaded.spec;
        let grasp = match &spec.grasp {
            Some(g) => Some((
                link_in(loaded, &tree, &g.left)?,
                link_in(loaded, &tree, &g.right)?,
            )),
            None => None,
        };
        let mut tools: Vec<(String, LinkId)> = Vec::new();
        let mut add = |label: &str, link: LinkId| {
            if !tools.iter().any(|(_, l)| *l == link) {
                tools.push((label.to_string(), link));
            }
            // A link of the tree; its index is its place among the frames.
            link.0
        };
        if let (Some((l, r)), Some(g)) = (grasp, &spec.grasp) {
            add(&g.left, l);
            add(&g.right, r);
        }
        let (mut obstacles, mut heights) = (Vec::new(), Vec::new());
        for stage in &spec.stages {
            for task in &stage.tasks {
                match &task.kind {
                    TaskKind::Track {
                        frame: FrameSpec::Link(name),
                        ..
                    } => {
                        add(name, link_in(loaded, &tree, name)?);
                    }
                    TaskKind::Obstacle {
                        frame,
                        position,
                        radius,
                        planar,
                    } => obstacles.push(Obstacle {
                        name: task.name.clone(),
                        position: *position,
                        radius: *radius,
                        planar: *planar,
                        frame: link_in(loaded, &tree, frame)?.0,
                    }),
                    TaskKind::Height {
                        frame: FrameSpec::Link(name),
                        max,
                        reference: None,
                    } => heights.push(HeightLimit {
                        name: task.name.clone(),
                        max: *max,
                        frame: add(name, link_in(loaded, &tree, name)?),
                    }),
                    _ => {}
                }
            }
        }
        let (placed, not_drawn) = solids_of(loaded)?;
        let solids = Solids::new(&tree, &placed);
        Ok(Self {
            tree,
            q_columns,
            grasp,
            tools,
            obstacles,
            heights,
            solids,
            not_drawn,
        })
    }

    /// What the scene adds to the robot, for the live page.
    pub fn geometry(&self) -> Geometry {
        Geometry {
            grasp: self.grasp.map(|(l, r)| [l, r]),
            tools: self.tools.clone(),
            obstacles: self.obstacles.clone(),
            heights: self.heights.clone(),
            solids: self.solids.clone(),
        }
    }
}

/// The most triangles of visual meshes a page carries (about 1.5 MB of
/// page); meshes past it are left out and listed.
pub const MAX_TRIANGLES: usize = 60_000;

/// The solids of `loaded`'s robot and world — the robot's collision bodies
/// (a shipped model's capsules when the spec gives it none, so the robot is
/// drawn as it is), the world's bodies where they start, the URDF's visual
/// meshes — and the visuals left out, with why.
fn solids_of(loaded: &LoadedSpec) -> Result<(Vec<Placed>, Vec<String>), SpecError> {
    let d = crate::description::describe(loaded)?;
    let mut robot = d.robot_bodies;
    if robot.is_empty() {
        robot = match loaded.spec.robot.model.as_deref() {
            Some("pr2") => qpstack_robots::pr2_collision_bodies(&d.tree).unwrap_or_default(),
            Some("ur5e") => qpstack_robots::ur5e_collision_bodies(&d.tree).unwrap_or_default(),
            _ => Vec::new(),
        };
    }
    let world = d.world_bodies.iter().map(|w| {
        let role = if w.kept_out {
            Role::Obstacle
        } else {
            Role::Marker
        };
        Placed::body(&w.body, role)
    });
    let mut placed: Vec<Placed> = robot
        .iter()
        .map(|b| Placed::body(b, Role::Robot))
        .chain(world)
        .collect();
    let mut not_drawn = Vec::new();
    if let Some(urdf) = &loaded.spec.robot.urdf {
        match qpstack_robots::load_urdf_visuals(&loaded.resolve(urdf), &d.tree, MAX_TRIANGLES) {
            Ok(v) => {
                placed.extend(v.meshes.iter().map(Placed::mesh));
                not_drawn = v.skipped;
            }
            Err(e) => not_drawn.push(format!("the URDF's visuals: {e}")),
        }
    }
    Ok((placed, not_drawn))
}
