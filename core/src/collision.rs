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

/// The penetration of two overlapping boxes by the separating-axis test:
/// over the fifteen axes (each box's three face normals and the nine cross
/// products of their edges), the one with the least overlap `δ` of the two
/// projections gives `d = −δ` and `n`. The witness points are a supporting
/// vertex of one box and its projection on the other's face plane (a face
/// axis), or the closest points of the two supporting edge lines (an edge
/// axis), so that `p_a − p_b = d n` on the feature that sets `d`. `None`
/// when an axis separates them.
fn box_box_depth(pa: &Pose, ha: &Vector3<f64>, pb: &Pose, hb: &Vector3<f64>) -> Option<Proximity> {
    let (ra, rb) = (pa.rotation.matrix(), pb.rotation.matrix());
    let axis_a = |i: usize| ra.column(i).into_owned();
    let axis_b = |i: usize| rb.column(i).into_owned();
    // The box's extent along `n` about its centre.
    let extent = |r: &nalgebra::Matrix3<f64>, h: &Vector3<f64>, n: &Vector3<f64>| {
        (0..3).map(|i| h[i] * r.column(i).dot(n).abs()).sum::<f64>()
    };
    // The vertex of a box furthest along `n`.
    let support = |g: &Pose, h: &Vector3<f64>, n: &Vector3<f64>| {
        let local = g.rotation.inverse() * n;
        let s = |x: f64| if x >= 0.0 { 1.0 } else { -1.0 };
        g.transform_point(&Vector3::new(
            s(local.x) * h.x,
            s(local.y) * h.y,
            s(local.z) * h.z,
        ))
    };
    let gap = pa.translation - pb.translation;
    // (overlap, n from b to a, which axis: 0 a's face, 1 b's face, 2 an edge pair (i, j))
    let mut best: Option<(f64, Vector3<f64>, usize, usize, usize)> = None;
    let mut offer = |n: Vector3<f64>, kind: usize, i: usize, j: usize| {
        let norm = n.norm();
        if norm < 1e-9 {
            return;
        }
        let mut n = n / norm;
        if n.dot(&gap) < 0.0 {
            n = -n;
        }
        let overlap = extent(ra, ha, &n) + extent(rb, hb, &n) - n.dot(&gap);
        if best.is_none_or(|b| overlap < b.0) {
            best = Some((overlap, n, kind, i, j));
        }
    };
    for i in 0..3 {
        offer(axis_a(i), 0, i, 0);
        offer(axis_b(i), 1, i, 0);
        for j in 0..3 {
            offer(axis_a(i).cross(&axis_b(j)), 2, i, j);
        }
    }
    let (overlap, n, kind, i, j) = best?;
    if overlap <= 0.0 {
        return None;
    }
    let d = -overlap;
    let (point_a, point_b) = match kind {
        0 => {
            let vb = support(pb, hb, &n);
            (vb + n * d, vb)
        }
        1 => {
            let va = support(pa, ha, &-n);
            (va, va - n * d)
        }
        _ => {
            let (va, vb) = (support(pa, ha, &-n), support(pb, hb, &n));
            let (ea, eb) = (axis_a(i), axis_b(j));
            // The closest points of the lines va + s ea and vb + t eb.
            let (b, r) = (ea.dot(&eb), va - vb);
            let denom = 1.0 - b * b;
            let s = (b * eb.dot(&r) - ea.dot(&r)) / denom;
            let t = (eb.dot(&r) - b * ea.dot(&r)) / denom;
            (va + ea * s, vb + eb * t)
        }
    };
    Some(Proximity {
        distance: d,
        point_a,
        point_b,
        normal: n,
    })
}

/// A unit vector normal to `u` and `v` (any unit vector normal to `u` when
/// they are parallel, `x` when both vanish).
fn fallback_normal(u: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let c = u.cross(v);
    if c.norm() > 1e-12 * (1.0 + u.norm() * v.norm()) {
        return c.normalize();
    }
    let d = if u.norm() > 1e-12 { u } else { v };
    if d.norm() <= 1e-12 {
        return Vector3::x();
    }
    // The axis least aligned with `d`, made normal to it.
    let axis = if d.x.abs() <= d.y.abs() && d.x.abs() <= d.z.abs() {
        Vector3::x()
    } else if d.y.abs() <= d.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    d.cross(&axis).normalize()
}

/// The twelve edges of a box at `pose`, in world coordinates.
fn box_edges(pose: &Pose, half: &Vector3<f64>) -> [(Vector3<f64>, Vector3<f64>); 12] {
    let corner = |i: usize| {
        let s = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
        pose.transform_point(&Vector3::new(s(1) * half.x, s(2) * half.y, s(4) * half.z))
    };
    let mut edges = [(Vector3::zeros(), Vector3::zeros()); 12];
    let mut k = 0;
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                edges[k] = (corner(i), corner(i | bit));
                k += 1;
            }
        }
    }
    edges
}

/// The parameter `t ∈ [0, 1]` and point of the segment `a`–`b` closest to `p`:
/// `t = clamp((p − a)·u / u·u)`, `u = b − a` (`t = 0` for a zero-length segment).
pub fn closest_on_segment(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> (f64, Vector3<f64>) {
    let u = b - a;
    let uu = u.norm_squared();
    if uu <= f64::MIN_POSITIVE {
        return (0.0, *a);
    }
    let t = ((p - a).dot(&u) / uu).clamp(0.0, 1.0);
    (t, a + u * t)
}

/// The closest points `(c₁, c₂)` of the segments `p₁`–`q₁` and `p₂`–`q₂`.
///
/// The squared distance `‖r + s d₁ − t d₂‖²` (`r = p₁ − p₂`, `d_i = q_i − p_i`)
/// is a convex quadratic over the square `[0, 1]²`. Its stationary point
/// `s = (b f − c e)/(a e − b²)`, `t = (a f − b c)/(a e − b²)` (`a = d₁·d₁`,
/// `b = d₁·d₂`, `c = d₁·r`, `e = d₂·d₂`, `f = d₂·r`) is the minimum when it
/// lies in the square and the segments are not parallel; otherwise the
/// minimum lies on an edge of the square, an end point of one segment
/// against the other (point–segment). Every candidate is compared, so
/// parallel, near-parallel and zero-length segments need no special case.
pub fn closest_between_segments(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, b, e) = (d1.norm_squared(), d1.dot(&d2), d2.norm_squared());
    let (c, f) = (d1.dot(&r), d2.dot(&r));
    let mut best = (f64::INFINITY, *p1, *p2);
    let mut keep = |c1: Vector3<f64>, c2: Vector3<f64>| {
        let d = (c1 - c2).norm_squared();
        if d < best.0 {
            best = (d, c1, c2);
        }
    };
    let denom = a * e - b * b;
    if denom > 1e-12 * a * e && denom > 0.0 {
        let s = (b * f - c * e) / denom;
        let t = (a * f - b * c) / denom;
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t) {
            keep(p1 + d1 * s, p2 + d2 * t);
        }
    }
    for end in [p1, q1] {
        keep(*end, closest_on_segment(end, p2, q2).1);
    }
    for end in [p2, q2] {
        keep(closest_on_segment(end, p1, q1).1, *end);
    }
    (best.1, best.2)
}

/// The signed distance of `p` to the box `|x_i| ≤ h_i` (local coordinates),
/// its closest surface point and the outward unit normal there (the
/// gradient of the signed distance at `p`).
///
/// Outside, `d = ‖p − clamp(p)‖` with the surface point `clamp(p)`; inside,
/// `d = max_i(|p_i| − h_i)` (minus the depth below the nearest face) with
/// the surface point `p` moved onto that face.
pub fn box_signed_distance(
    half: &Vector3<f64>,
    p: &Vector3<f64>,
) -> (f64, Vector3<f64>, Vector3<f64>) {
    let clamped = Vector3::from_fn(|i, _| p[i].clamp(-half[i], half[i]));
    let out = p - clamped;
    let dist = out.norm();
    if dist > 0.0 {
        return (dist, clamped, out / dist);
    }
    let mut k = 0;
    for i in 1..3 {
        if p[i].abs() - half[i] > p[k].abs() - half[k] {
            k = i;
        }
    }
    let sign = if p[k] >= 0.0 { 1.0 } else { -1.0 };
    let mut surface = *p;
    surface[k] = sign * half[k];
    let mut normal = Vector3::zeros();
    normal[k] = sign;
    (p[k].abs() - half[k], surface, normal)
}

/// The swept segment `a`–`b` (radius `radius`, world coordinates) against a
/// box at `pose`: `d = min_t φ(a + t(b − a)) − radius` with `φ` the box's
/// signed distance, convex, minimised by bisection on the sign of
/// `φ'(t) = ∇φ · (b − a)` (a monotone function) over 64 halvings.
fn swept_box(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    radius: f64,
    pose: &Pose,
    half: &Vector3<f64>,
) -> Proximity {
    let inv = pose.inverse();
    let (la, lb) = (inv.transform_point(a), inv.transform_point(b));
    let u = lb - la;
    let slope = |t: f64| box_signed_distance(half, &(la + u * t)).2.dot(&u);
    let t = if slope(0.0) >= 0.0 {
        0.0
    } else if slope(1.0) <= 0.0 {
        1.0
    } else {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..64 {
            let mid = 0.5 * (lo + hi);
            if slope(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let p = la + u * t;
    let (phi, surface, normal) = box_signed_distance(half, &p);
    let normal = pose.transform_vector(&normal);
    let p = pose.transform_point(&p);
    Proximity {
        distance: phi - radius,
        point_a: p - normal * radius,
        point_b: pose.transform_point(&surface),
        normal,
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
