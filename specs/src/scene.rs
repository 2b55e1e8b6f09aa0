//! What the replay and live pages draw. The robot: a stick figure of the
//! tree's links, each from its nearest drawn ancestor. Drawn are the root,
//! the frames a page names (tools, obstacles' and heights' frames) and every
//! link away from its parent's origin at the first configuration: fixed
//! frames stacked on one origin add nothing to a stick figure.

use crate::controller::Controller;
use crate::load::{LoadedSpec, SpecError};
use crate::resolve::link_in;
use crate::solids::{Placed, Role, Solids};
use crate::spec::{FrameSpec, TaskKind};
use qpstack_core::{KinematicState, KinematicTree, LinkId};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Positions go to the pages as integers in units of 0.1 mm.
pub const POSITION_SCALE: f64 = 1e4;

/// Which links are drawn and how they join.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// The drawn links, in tree order.
    drawn: Vec<usize>,
    /// Each tree link's place among the drawn ones.
    index: Vec<Option<usize>>,
    /// Each drawn link's parent among the drawn ones (`None` for the root).
    parents: Vec<Option<usize>>,
    /// Each drawn link's name.
    names: Vec<String>,
}

impl Skeleton {
    /// The skeleton of `state`'s tree at its configuration, keeping the
    /// links `named`.
    pub fn new(state: &KinematicState, named: &[usize]) -> Self {
        let tree = state.tree();
        let root = tree.root();
        let links = tree.links();
        let parent_of = |i: usize| links[i].parent_joint.map(|j| tree.joints()[j].parent.0);
        let position = |i: usize| state.relative_pose(root, LinkId(i)).translation;
        let kept: Vec<bool> = (0..links.len())
            .map(|i| match parent_of(i) {
                None => true,
                Some(p) => named.contains(&i) || (position(i) - position(p)).norm() > 1e-3,
            })
            .collect();
        let index: Vec<Option<usize>> = kept
            .iter()
            .scan(0usize, |n, &k| {
                let here = k.then_some(*n);
                *n += usize::from(k);
                Some(here)
            })
            .collect();
        // A kept link's parent is its nearest kept ancestor.
        let kept_parent = |mut i: usize| -> Option<usize> {
            while let Some(p) = parent_of(i) {
                if let Some(k) = index[p] {
                    return Some(k);
                }
                i = p;
            }
            None
        };
        let drawn: Vec<usize> = (0..links.len()).filter(|&i| kept[i]).collect();
        Self {
            parents: drawn.iter().map(|&i| kept_parent(i)).collect(),
            names: drawn.iter().map(|&i| links[i].name.clone()).collect(),
            drawn,
            index,
        }
    }

    /// The place of `link` among the drawn links (a named link always has
    /// one; another that is not drawn is given the root's, 0).
    pub fn index(&self, link: usize) -> usize {
        self.index.get(link).copied().flatten().unwrap_or(0)
    }

    /// Each drawn link's parent among the drawn ones.
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// Each drawn link's name.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Appends every drawn link's world position in `state` to `out`,
    /// `[x, y, z, x, y, z, …]` in units of 1 / [`POSITION_SCALE`] m.
    pub fn positions_into(&self, state: &KinematicState, out: &mut Vec<i64>) {
        let root = state.tree().root();
        for &i in &self.drawn {
            let p = state.relative_pose(root, LinkId(i)).translation;
            out.extend(p.iter().map(|x| scaled(*x)));
        }
    }
}

/// `x` m in units of 1 / [`POSITION_SCALE`] m (positions of a few metres:
/// the scaled value fits an i64).
pub fn scaled(x: f64) -> i64 {
    (x * POSITION_SCALE).round() as i64
}

/// An `Obstacle` task's keep-out region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// The task's name.
    pub name: String,
    /// Centre in the world (m).
    pub position: [f64; 3],
    /// Keep-out radius (m).
    pub radius: f64,
    /// Measured in the floor plane (a vertical cylinder), else a sphere.
    pub planar: bool,
    /// The frame kept out, an index into the tree's links, or the page's frames once written there.
    pub frame: usize,
}

/// A `Height` task's limit `z ≤ max` in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeightLimit {
    /// The task's name.
    pub name: String,
    /// The limit (m).
    pub max: f64,
    /// The frame held below it, an index into the tree's links, or the page's frames once written there.
    pub frame: usize,
}

/// What a page draws besides the robot, from the spec: the grasp's two
/// grippers (the table between them), the frames whose paths are drawn,
/// obstacles and height limits (their `frame` a link of the tree).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geometry {
    /// The grasp's grippers.
    pub grasp: Option<[LinkId; 2]>,
    /// Frames whose paths are drawn: `(label, link)`.
    pub tools: Vec<(String, LinkId)>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Height limits.
    pub heights: Vec<HeightLimit>,
    /// The robot and world as shaded solids.
    pub solids: Solids,
}

impl Geometry {
    /// The links it names, which a skeleton keeps.
    pub fn named(&self) -> Vec<usize> {
        self.tools
            .iter()
            .map(|(_, l)| l.0)
            .chain(self.obstacles.iter().map(|o| o.frame))
            .chain(self.heights.iter().map(|h| h.frame))
            .collect()
    }
}

/// `s` made safe as HTML text (the pages' titles).
pub(crate) fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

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
    #[cfg(feature = "meshes")]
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
