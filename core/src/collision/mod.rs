//! Collision shapes attached to links, their exact distances and witness
//! points, and the distance's gradient over the world's velocities.
//!
//! Shapes are given in a body's local coordinates (m): a [`Shape::Sphere`]
//! (a point core and a radius), a [`Shape::Capsule`] (a segment core and a
//! radius: every point within `radius` of the segment) and a [`Shape::Box`]
//! centred at its frame. A [`Body`] carries a shape on a link at a fixed
//! offset; a body on the tree's root is fixed in the world.
//!
//! [`distance`] gives, for two shapes at world poses, the signed distance
//! `d` and the witness points `p_a`, `p_b` (world coordinates) with
//! `p_a − p_b = d n`, `n` the unit normal from `b` to `a`:
//!
//! - sphere and capsule pairs: the closest points `c_a`, `c_b` of the two
//!   cores (point–segment, segment–segment in closed form, parallel and
//!   zero-length segments included), `d = ‖c_a − c_b‖ − r_a − r_b`,
//!   `n = (c_a − c_b)/‖c_a − c_b‖`, `p_a = c_a − r_a n`, `p_b = c_b + r_b n`;
//!   exact, and negative (the penetration depth along `n`) when they overlap;
//! - a core against a box: the minimum over the core segment of the box's
//!   signed distance function, which is convex, found by bisection on the
//!   sign of its derivative to machine precision; exact when `d ≥ 0`, the
//!   depth of the deepest core point below the nearest face (less the
//!   radius) when they overlap;
//! - box against box: the minimum over the twelve edges of each box of the
//!   edge–box distance. Exact when `d ≥ 0`: the closest points of two
//!   disjoint convex polytopes include a vertex of one of them's closest
//!   face, which lies on an edge. When they touch or overlap, the exact
//!   penetration depth by the separating-axis test (fifteen axes).
//!
//! [`distance_gradient`] is `∂d/∂x = nᵀ (J_pa − J_pb)` with `J_p` the linear
//! rows of the Jacobian of a witness point carried by each body — by
//! Danskin's theorem the witness points' own motion along the surfaces does
//! not enter where `d` is differentiable (away from parallel faces and from
//! intersecting cores).

mod geometry;

use geometry::{box_box_depth, box_edges, fallback_normal, swept_box};
pub use geometry::{box_signed_distance, closest_between_segments, closest_on_segment};

use crate::error::KinematicsError;
use crate::spatial::Pose;
use crate::tree::{KinematicTree, LinkId};
use crate::world::{Frame, World};
use nalgebra::{RowDVector, Vector3};
use thiserror::Error;

/// A convex collision shape in a body's local coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Every point within `radius` of `centre`.
    Sphere {
        /// The centre.
        centre: Vector3<f64>,
        /// The radius (> 0).
        radius: f64,
    },
    /// Every point within `radius` of the segment from `a` to `b`
    /// (`a = b` is a sphere).
    Capsule {
        /// One end of the core segment.
        a: Vector3<f64>,
        /// The other end.
        b: Vector3<f64>,
        /// The radius (> 0).
        radius: f64,
    },
    /// The box `|x_i| ≤ h_i` centred at the body's frame, axes along its axes.
    Box {
        /// The half extents `h` (each > 0).
        half_extents: Vector3<f64>,
    },
}

/// The largest coordinate or radius of a shape, in metres: far beyond any
/// robot's or room's (a larger one is a mistake of units), and small enough
/// that squared distances cannot overflow (1e154 m did, and a capsule became
/// a sphere).
pub const LARGEST: f64 = 1e6;

/// A shape or body that fails validation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CollisionError {
    /// A radius that is not a number in (0, [`LARGEST`]].
    #[error("a radius must be a number > 0 and at most 1e6 m, got {0}")]
    Radius(f64),
    /// A point, offset or half extent that is not finite (or a half extent ≤ 0).
    #[error("{0}")]
    Geometry(String),
    /// A body on a link the tree does not have.
    #[error("no link {0} in a tree of {1} links")]
    Link(usize, usize),
}

impl Shape {
    /// Checks that radii are finite and > 0, points finite and half extents finite and > 0.
    pub fn validate(&self) -> Result<(), CollisionError> {
        let finite = |v: &Vector3<f64>, what: &str| {
            if v.iter().all(|x| x.abs() <= LARGEST) {
                Ok(())
            } else {
                Err(CollisionError::Geometry(format!(
                    "{what} must be 3 finite numbers within {LARGEST:e} m, got {:?}",
                    v.as_slice()
                )))
            }
        };
        let radius = |r: f64| {
            if r > 0.0 && r <= LARGEST {
                Ok(())
            } else {
                Err(CollisionError::Radius(r))
            }
        };
        match self {
            Shape::Sphere { centre, radius: r } => {
                finite(centre, "a sphere's centre")?;
                radius(*r)
            }
            Shape::Capsule { a, b, radius: r } => {
                finite(a, "a capsule's end `a`")?;
                finite(b, "a capsule's end `b`")?;
                radius(*r)
            }
            Shape::Box { half_extents } => {
                finite(half_extents, "a box's half extents")?;
                if half_extents.iter().all(|&h| h > 0.0) {
                    Ok(())
                } else {
                    Err(CollisionError::Geometry(format!(
                        "a box's half extents must be > 0, got {:?}",
                        half_extents.as_slice()
                    )))
                }
            }
        }
    }

    /// A sphere `(centre, radius)` in local coordinates that contains the shape.
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        match *self {
            Shape::Sphere { centre, radius } => (centre, radius),
            Shape::Capsule { a, b, radius } => ((a + b) * 0.5, (b - a).norm() * 0.5 + radius),
            Shape::Box { half_extents } => (Vector3::zeros(), half_extents.norm()),
        }
    }

    /// The signed distance of the point `p` (local coordinates) to the
    /// shape's surface: negative inside.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match *self {
            Shape::Sphere { centre, radius } => (p - centre).norm() - radius,
            Shape::Capsule { a, b, radius } => {
                (p - closest_on_segment(p, &a, &b).1).norm() - radius
            }
            Shape::Box { half_extents } => box_signed_distance(&half_extents, p).0,
        }
    }
}

/// A shape carried by a link at a fixed offset; on the tree's root it is
/// fixed in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// The link carrying it.
    pub link: LinkId,
    /// The shape's frame in the link's coordinates, `link_from_shape`.
    pub offset: Pose,
    /// The shape, in its own frame.
    pub shape: Shape,
}

impl Body {
    /// A validated body on `link` of `tree` (shape checked, offset finite).
    pub fn new(
        tree: &KinematicTree,
        link: LinkId,
        offset: Pose,
        shape: Shape,
    ) -> Result<Self, CollisionError> {
        let n = tree.links().len();
        if link.0 >= n {
            return Err(CollisionError::Link(link.0, n));
        }
        shape.validate()?;
        let finite = offset.translation.iter().all(|v| v.abs() <= LARGEST)
            && offset.rotation.matrix().iter().all(|v| v.is_finite());
        if !finite {
            return Err(CollisionError::Geometry(format!(
                "its position must be 3 finite numbers within {LARGEST:e} m and its rotation \
                 finite, got {:?}",
                offset.translation.as_slice()
            )));
        }
        Ok(Self {
            link,
            offset,
            shape,
        })
    }

    /// A validated body fixed in the world (on the tree's root) at `world_from_shape`.
    pub fn fixed(
        tree: &KinematicTree,
        world_from_shape: Pose,
        shape: Shape,
    ) -> Result<Self, CollisionError> {
        Self::new(tree, tree.root(), world_from_shape, shape)
    }

    /// The shape's pose in the world (the tree's root): `g_link · offset`.
    pub fn world_pose(&self, world: &World) -> Pose {
        let root = world.state.tree().root();
        world.state.relative_pose(root, self.link) * self.offset
    }
}

/// The signed distance between two shapes and its witness points, in world
/// coordinates: `point_a − point_b = distance · normal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// The signed distance `d` (m): negative when the shapes overlap.
    pub distance: f64,
    /// The witness point on shape `a` (its closest point to `b`, or its
    /// deepest point inside `b`).
    pub point_a: Vector3<f64>,
    /// The witness point on shape `b`.
    pub point_b: Vector3<f64>,
    /// The unit normal `n` from `b` to `a`: `d` grows as `a` moves along `n`.
    pub normal: Vector3<f64>,
}

impl Proximity {
    /// The same proximity seen from the other shape.
    pub fn flipped(&self) -> Self {
        Self {
            distance: self.distance,
            point_a: self.point_b,
            point_b: self.point_a,
            normal: -self.normal,
        }
    }
}

/// A shape's core in world coordinates.
enum Core {
    /// The segment `a`–`b` swept by `radius` (a point when `a = b`).
    Swept {
        a: Vector3<f64>,
        b: Vector3<f64>,
        radius: f64,
    },
    /// A box at `pose` with half extents `half`.
    Box { pose: Pose, half: Vector3<f64> },
}

fn core(shape: &Shape, world_from_shape: &Pose) -> Core {
    match *shape {
        Shape::Sphere { centre, radius } => {
            let c = world_from_shape.transform_point(&centre);
            Core::Swept { a: c, b: c, radius }
        }
        Shape::Capsule { a, b, radius } => Core::Swept {
            a: world_from_shape.transform_point(&a),
            b: world_from_shape.transform_point(&b),
            radius,
        },
        Shape::Box { half_extents } => Core::Box {
            pose: *world_from_shape,
            half: half_extents,
        },
    }
}

/// The signed distance between shape `a` at `world_from_a` and shape `b` at
/// `world_from_b`, with its witness points (see the module documentation
/// for the method per pair of kinds).
pub fn distance(a: &Shape, world_from_a: &Pose, b: &Shape, world_from_b: &Pose) -> Proximity {
    match (core(a, world_from_a), core(b, world_from_b)) {
        (
            Core::Swept {
                a: a0,
                b: a1,
                radius: ra,
            },
            Core::Swept {
                a: b0,
                b: b1,
                radius: rb,
            },
        ) => {
            let (ca, cb) = closest_between_segments(&a0, &a1, &b0, &b1);
            let v = ca - cb;
            let norm = v.norm();
            let scale = 1.0 + a0.norm().max(b0.norm());
            let normal = if norm > 1e-14 * scale {
                v / norm
            } else {
                // Cores meeting: any direction normal to both segments.
                fallback_normal(&(a1 - a0), &(b1 - b0))
            };
            Proximity {
                distance: norm - ra - rb,
                point_a: ca - normal * ra,
                point_b: cb + normal * rb,
                normal,
            }
        }
        (Core::Swept { a, b, radius }, Core::Box { pose, half }) => {
            swept_box(&a, &b, radius, &pose, &half)
        }
        (Core::Box { pose, half }, Core::Swept { a, b, radius }) => {
            swept_box(&a, &b, radius, &pose, &half).flipped()
        }
        (Core::Box { pose: pa, half: ha }, Core::Box { pose: pb, half: hb }) => {
            let mut best = None::<Proximity>;
            let mut keep = |p: Proximity| {
                if best.is_none_or(|b| p.distance < b.distance) {
                    best = Some(p);
                }
            };
            for (e0, e1) in box_edges(&pa, &ha) {
                keep(swept_box(&e0, &e1, 0.0, &pb, &hb));
            }
            for (e0, e1) in box_edges(&pb, &hb) {
                keep(swept_box(&e0, &e1, 0.0, &pa, &ha).flipped());
            }
            // Twelve edges per box were offered, so `best` is set.
            let edges = best.unwrap_or(Proximity {
                distance: f64::INFINITY,
                point_a: pa.translation,
                point_b: pb.translation,
                normal: Vector3::x(),
            });
            if edges.distance > 0.0 {
                return edges;
            }
            // Touching or overlapping: the depth from the separating axes.
            match box_box_depth(&pa, &ha, &pb, &hb) {
                Some(p) if p.distance < 0.0 => p,
                _ => edges,
            }
        }
    }
}

/// The proximity of bodies `a` and `b` at the world's current state.
pub fn body_distance(world: &World, a: &Body, b: &Body) -> Proximity {
    distance(
        &a.shape,
        &a.world_pose(world),
        &b.shape,
        &b.world_pose(world),
    )
}

/// The gradient of the signed distance over the world's velocity vector,
/// `∂d/∂x = nᵀ (J_pa − J_pb)`: `J_p` the linear rows of the origin-aligned
/// Jacobian (in world axes) of the witness point carried by each body
/// ([`World::jacobian`] of `Frame::Link { link, offset: p in link coordinates }`),
/// `n` the proximity's normal. A body on the root contributes nothing.
pub fn distance_gradient(
    world: &World,
    a: &Body,
    b: &Body,
    proximity: &Proximity,
) -> Result<RowDVector<f64>, KinematicsError> {
    let mut row = RowDVector::zeros(world.width());
    let root = world.state.tree().root();
    for (body, point, sign) in [(a, &proximity.point_a, 1.0), (b, &proximity.point_b, -1.0)] {
        if body.link == root {
            continue;
        }
        let local = world
            .state
            .relative_pose(root, body.link)
            .inverse()
            .transform_point(point);
        let frame = Frame::Link {
            link: body.link,
            offset: Pose::from_translation(local),
        };
        let j = world.jacobian(&frame, root)?;
        row += (proximity.normal.transpose() * j.fixed_rows::<3>(0)) * sign;
    }
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn segments_in_closed_form() {
        // Crossing segments at height 1: the closest points are the crossing.
        let (c1, c2) = closest_between_segments(
            &v(-1., 0., 1.),
            &v(1., 0., 1.),
            &v(0., -1., 0.),
            &v(0., 1., 0.),
        );
        assert!((c1 - v(0., 0., 1.)).norm() < 1e-15 && (c2 - v(0., 0., 0.)).norm() < 1e-15);
        // Parallel, overlapping: distance 1 whatever the witness.
        let (c1, c2) = closest_between_segments(
            &v(0., 0., 0.),
            &v(2., 0., 0.),
            &v(1., 1., 0.),
            &v(3., 1., 0.),
        );
        assert!(((c1 - c2).norm() - 1.0).abs() < 1e-15);
        // Parallel, disjoint along their line: end to end.
        let (c1, c2) = closest_between_segments(
            &v(0., 0., 0.),
            &v(1., 0., 0.),
            &v(2., 1., 0.),
            &v(3., 1., 0.),
        );
        assert!((c1 - v(1., 0., 0.)).norm() < 1e-15 && (c2 - v(2., 1., 0.)).norm() < 1e-15);
        // Zero-length segments.
        let (c1, c2) = closest_between_segments(
            &v(0., 0., 0.),
            &v(0., 0., 0.),
            &v(1., 1., 0.),
            &v(1., 1., 0.),
        );
        assert_eq!((c1, c2), (v(0., 0., 0.), v(1., 1., 0.)));
        let (c1, c2) = closest_between_segments(
            &v(0.5, 2., 0.),
            &v(0.5, 2., 0.),
            &v(0., 0., 0.),
            &v(1., 0., 0.),
        );
        assert!((c1 - v(0.5, 2., 0.)).norm() < 1e-15 && (c2 - v(0.5, 0., 0.)).norm() < 1e-15);
    }

    #[test]
    fn a_point_in_a_box_is_below_its_nearest_face() {
        let h = v(1., 2., 3.);
        let (d, s, n) = box_signed_distance(&h, &v(0.9, 0., 0.));
        assert!((d + 0.1).abs() < 1e-15);
        assert_eq!((s, n), (v(1., 0., 0.), v(1., 0., 0.)));
        let (d, s, n) = box_signed_distance(&h, &v(2., 3., 0.));
        assert!((d - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(s, v(1., 2., 0.));
        assert!((n - v(1., 1., 0.) / 2f64.sqrt()).norm() < 1e-15);
    }

    #[test]
    fn shapes_are_validated() {
        let bad = Shape::Capsule {
            a: v(0., 0., 0.),
            b: v(f64::NAN, 0., 0.),
            radius: 0.1,
        };
        assert!(matches!(bad.validate(), Err(CollisionError::Geometry(_))));
        let bad = Shape::Sphere {
            centre: v(0., 0., 0.),
            radius: 0.0,
        };
        assert_eq!(bad.validate(), Err(CollisionError::Radius(0.0)));
        let bad = Shape::Box {
            half_extents: v(1., 0., 1.),
        };
        assert!(bad.validate().is_err());
    }
}
