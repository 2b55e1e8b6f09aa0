//! The robot and its world as the pages draw them in shade: the robot's
//! collision shapes (spheres, capsules, boxes) on their links, the world's
//! bodies where they start, and the URDF's visual meshes. Each solid is
//! posed in its carrier, a link of the tree (none: the world); per frame the
//! page is sent every carrier's world pose and places the solids itself.

use qpstack_core::collision::{Body, Shape};
use qpstack_core::{KinematicState, KinematicTree, LinkId, Pose};
use serde::{Deserialize, Serialize};

/// Rotations go to the pages as unit quaternions `[w, x, y, z]` scaled by this.
pub const QUATERNION_SCALE: f64 = 1e4;

/// What a solid is, which the page colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// A collision shape of the robot.
    Robot,
    /// A world body the robot is kept out of.
    Obstacle,
    /// A world body the robot may reach (a part, a place).
    Marker,
    /// A visual mesh of the robot's URDF.
    Visual,
}

/// A solid's shape, in its own frame (m, or 0.1 mm for a mesh's vertices).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolidShape {
    /// A ball.
    Sphere {
        /// Its centre.
        centre: [f64; 3],
        /// Its radius.
        radius: f64,
    },
    /// Every point within `radius` of the segment `a`–`b`.
    Capsule {
        /// One end.
        a: [f64; 3],
        /// The other.
        b: [f64; 3],
        /// Its radius.
        radius: f64,
    },
    /// A box centred on the frame.
    Box {
        /// Half its extents along the frame's axes.
        half_extents: [f64; 3],
    },
    /// Triangles.
    Mesh {
        /// `[x, y, z, …]` in 0.1 mm.
        vertices: Vec<i32>,
        /// Three vertex indices per triangle.
        triangles: Vec<u32>,
    },
}

/// One solid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Solid {
    /// Its carrier, an index into the frame's carrier poses; none: the world.
    pub carrier: Option<usize>,
    /// Its frame in the carrier's: `[x, y, z]` in 0.1 mm, then `[w, x, y, z]`
    /// scaled by [`QUATERNION_SCALE`].
    pub pose: [i64; 7],
    /// Its shape.
    pub shape: SolidShape,
    /// What it is.
    pub role: Role,
}

/// A solid not yet placed: its link, its frame there, its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    /// The link carrying it.
    pub link: LinkId,
    /// Its frame in the link's.
    pub offset: Pose,
    /// Its shape.
    pub shape: SolidShape,
    /// What it is.
    pub role: Role,
}

impl Placed {
    /// A collision body as a solid.
    pub fn body(body: &Body, role: Role) -> Self {
        let v = |p: &nalgebra::Vector3<f64>| [p.x, p.y, p.z];
        let shape = match &body.shape {
            Shape::Sphere { centre, radius } => SolidShape::Sphere {
                centre: v(centre),
                radius: *radius,
            },
            Shape::Capsule { a, b, radius } => SolidShape::Capsule {
                a: v(a),
                b: v(b),
                radius: *radius,
            },
            Shape::Box { half_extents } => SolidShape::Box {
                half_extents: v(half_extents),
            },
        };
        Self {
            link: body.link,
            offset: body.offset,
            shape,
            role,
        }
    }
}

#[cfg(feature = "meshes")]
impl Placed {
    /// A URDF's visual mesh as a solid.
    pub fn mesh(mesh: &qpstack_robots::VisualMesh) -> Self {
        let scaled = |x: f32| super::scaled(f64::from(x)) as i32;
        Self {
            link: mesh.link,
            offset: mesh.offset,
            shape: SolidShape::Mesh {
                vertices: mesh.vertices.iter().flatten().map(|&x| scaled(x)).collect(),
                triangles: mesh.triangles.iter().flatten().copied().collect(),
            },
            role: Role::Visual,
        }
    }
}

/// The solids of a scene and the links that carry them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Solids {
    carriers: Vec<LinkId>,
    solids: Vec<Solid>,
}

impl Solids {
    /// `placed` on `tree`: a solid on the tree's root is the world's.
    pub fn new(tree: &KinematicTree, placed: &[Placed]) -> Self {
        let mut carriers: Vec<LinkId> = Vec::new();
        let solids = placed
            .iter()
            .map(|p| {
                let carrier = (p.link != tree.root()).then(|| {
                    carriers
                        .iter()
                        .position(|&l| l == p.link)
                        .unwrap_or_else(|| {
                            carriers.push(p.link);
                            carriers.len() - 1
                        })
                });
                Solid {
                    carrier,
                    pose: pose_ints(&p.offset),
                    shape: p.shape.clone(),
                    role: p.role,
                }
            })
            .collect();
        Self { carriers, solids }
    }

    /// The solids.
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// Appends every carrier's world pose in `state` to `out`, 7 integers
    /// each (see [`Solid::pose`]).
    pub fn poses_into(&self, state: &KinematicState, out: &mut Vec<i64>) {
        let root = state.tree().root();
        for &link in &self.carriers {
            out.extend(pose_ints(&state.relative_pose(root, link)));
        }
    }
}

/// `pose` as the pages take it (see [`Solid::pose`]).
fn pose_ints(pose: &Pose) -> [i64; 7] {
    let t = pose.translation;
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&pose.rotation);
    let s = |x: f64| (x * QUATERNION_SCALE).round() as i64;
    let p = super::scaled;
    [p(t.x), p(t.y), p(t.z), s(q.w), s(q.i), s(q.j), s(q.k)]
}
