//! What the replay and live pages draw. The robot: a stick figure of the
//! tree's links, each from its nearest drawn ancestor. Drawn are the root,
//! the frames a page names (tools, obstacles' and heights' frames) and every
//! link away from its parent's origin at the first configuration: fixed
//! frames stacked on one origin add nothing to a stick figure.

mod solids;
#[cfg(feature = "cli")]
mod spec;

pub use solids::{Placed, Role, Solid, SolidShape, Solids, QUATERNION_SCALE};

#[cfg(feature = "cli")]
pub use spec::{Scene, MAX_TRIANGLES};

use qpstack_core::{KinematicState, LinkId};
use serde::{Deserialize, Serialize};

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

/// A [`Geometry`] as a page takes it: every link an index among the
/// skeleton's drawn links.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawn {
    /// The grasp's grippers.
    pub grasp: Option<[usize; 2]>,
    /// Frames whose paths are drawn: `(label, index)`.
    pub tools: Vec<(String, usize)>,
    /// Obstacles (`frame` an index).
    pub obstacles: Vec<Obstacle>,
    /// Height limits (`frame` an index).
    pub heights: Vec<HeightLimit>,
}

impl Geometry {
    /// The geometry on `skeleton`'s drawn links.
    pub fn on(&self, skeleton: &Skeleton) -> Drawn {
        let at = |link: usize| skeleton.index(link);
        Drawn {
            grasp: self.grasp.map(|[l, r]| [at(l.0), at(r.0)]),
            tools: self
                .tools
                .iter()
                .map(|(n, l)| (n.clone(), at(l.0)))
                .collect(),
            obstacles: self
                .obstacles
                .iter()
                .map(|o| Obstacle {
                    frame: at(o.frame),
                    ..o.clone()
                })
                .collect(),
            heights: self
                .heights
                .iter()
                .map(|h| HeightLimit {
                    frame: at(h.frame),
                    ..h.clone()
                })
                .collect(),
        }
    }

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
#[cfg(feature = "viewer")]
pub(crate) fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
