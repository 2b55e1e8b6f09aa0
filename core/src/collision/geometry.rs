//! The closed-form geometry under [`super::distance`]: closest points on
//! segments, a box's signed distance and its minimum along a segment, box
//! edges, and the separating-axis depth of two overlapping boxes.

use super::Proximity;
use crate::spatial::Pose;
use nalgebra::Vector3;

/// The penetration of two overlapping boxes by the separating-axis test:
/// over the fifteen axes (each box's three face normals and the nine cross
/// products of their edges), the one with the least overlap `δ` of the two
/// projections gives `d = −δ` and `n`. The witness points are a supporting
/// vertex of one box and its projection on the other's face plane (a face
/// axis), or the closest points of the two supporting edge lines (an edge
/// axis), so that `p_a − p_b = d n` on the feature that sets `d`. `None`
/// when an axis separates them.
pub(super) fn box_box_depth(
    pa: &Pose,
    ha: &Vector3<f64>,
    pb: &Pose,
    hb: &Vector3<f64>,
) -> Option<Proximity> {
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
pub(super) fn fallback_normal(u: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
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
pub(super) fn box_edges(pose: &Pose, half: &Vector3<f64>) -> [(Vector3<f64>, Vector3<f64>); 12] {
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
pub(super) fn swept_box(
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
