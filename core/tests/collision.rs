//! Distances between every pair of shape kinds against brute-force sampling
//! of both shapes: random placements, touching, parallel and near-parallel
//! cases, zero-length capsules, and overlapping shapes.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::{Rotation3, Vector3};
use qpstack_core::collision::{distance, Proximity, Shape};
use qpstack_core::numeric::nan_max;
use qpstack_core::spatial::Pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// An orthonormal pair normal to the unit vector `d`.
fn basis(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = d.cross(&helper).normalize();
    (e1, d.cross(&e1))
}

/// Points spread over the unit sphere (a Fibonacci lattice).
fn unit_sphere(n: usize) -> Vec<Vector3<f64>> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            v(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// About `n` points on the shape's surface, in world coordinates.
fn surface(shape: &Shape, pose: &Pose, n: usize) -> Vec<Vector3<f64>> {
    let local: Vec<Vector3<f64>> = match *shape {
        Shape::Sphere { centre, radius } => unit_sphere(n)
            .into_iter()
            .map(|p| centre + p * radius)
            .collect(),
        Shape::Capsule { a, b, radius } => {
            let axis = b - a;
            let len = axis.norm();
            let d = if len > 0.0 { axis / len } else { Vector3::z() };
            let mut pts: Vec<Vector3<f64>> = unit_sphere(n / 2)
                .into_iter()
                .map(|p| {
                    if p.dot(&d) >= 0.0 {
                        b + p * radius
                    } else {
                        a + p * radius
                    }
                })
                .collect();
            let (e1, e2) = basis(&d);
            let rings = ((n / 2) as f64).sqrt() as usize;
            for i in 0..=rings {
                for j in 0..rings {
                    let t = i as f64 / rings as f64;
                    let th = 2.0 * PI * j as f64 / rings as f64;
                    pts.push(a + axis * t + (e1 * th.cos() + e2 * th.sin()) * radius);
                }
            }
            pts
        }
        Shape::Box { half_extents: h } => {
            let k = ((n / 6) as f64).sqrt() as usize;
            let mut pts = Vec::new();
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    for i in 0..=k {
                        for j in 0..=k {
                            let (u, w) = (
                                i as f64 / k as f64 * 2.0 - 1.0,
                                j as f64 / k as f64 * 2.0 - 1.0,
                            );
                            let mut p = Vector3::zeros();
                            p[axis] = sign * h[axis];
                            p[(axis + 1) % 3] = u * h[(axis + 1) % 3];
                            p[(axis + 2) % 3] = w * h[(axis + 2) % 3];
                            pts.push(p);
                        }
                    }
                }
            }
            pts
        }
    };
    local.iter().map(|p| pose.transform_point(p)).collect()
}

/// Points filling the shape's volume, in world coordinates (a grid, kept inside).
fn volume(shape: &Shape, pose: &Pose, k: usize) -> Vec<Vector3<f64>> {
    let (c, r) = shape.bounding_sphere();
    let mut pts = Vec::new();
    for i in 0..=k {
        for j in 0..=k {
            for l in 0..=k {
                let f = |n: usize| n as f64 / k as f64 * 2.0 - 1.0;
                let p = c + v(f(i), f(j), f(l)) * r;
                if shape.signed_distance(&p) <= 0.0 {
                    pts.push(pose.transform_point(&p));
                }
            }
        }
    }
    pts
}

fn random_pose(rng: &mut ChaCha8Rng, spread: f64) -> Pose {
    let axis = v(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let t = v(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    Pose::new(Rotation3::from_scaled_axis(axis * 2.0), t * spread)
}

fn random_shape(rng: &mut ChaCha8Rng, kind: usize) -> Shape {
    let mut p = || {
        v(
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
        )
    };
    let (a, b) = (p(), p());
    let radius = rng.gen_range(0.03..0.2);
    match kind {
        0 => Shape::Sphere { centre: a, radius },
        1 => Shape::Capsule { a, b, radius },
        // A zero-length capsule is a sphere.
        2 => Shape::Capsule { a, b: a, radius },
        _ => Shape::Box {
            half_extents: v(
                rng.gen_range(0.05..0.3),
                rng.gen_range(0.05..0.3),
                rng.gen_range(0.05..0.3),
            ),
        },
    }
}

const KINDS: usize = 4;

/// Checks a proximity against the shapes: the witness relation, the witness
/// points on the surfaces (for `d ≥ 0`), no sampled pair of surface points
/// closer than `d`, one within the sampling resolution, and the sign of `d`
/// against a volume sample. Returns the sampled minimum.
fn check(a: &Shape, ga: &Pose, b: &Shape, gb: &Pose, p: &Proximity, what: &str) -> f64 {
    let d = p.distance;
    assert!(
        (p.normal.norm() - 1.0).abs() < 1e-12,
        "{what}: |n| = {}",
        p.normal.norm()
    );
    assert!(
        (p.point_a - p.point_b - p.normal * d).norm() < 1e-9,
        "{what}: p_a − p_b = {:?}, d n = {:?}",
        p.point_a - p.point_b,
        p.normal * d
    );
    if d >= 0.0 {
        let on_a = a.signed_distance(&ga.inverse().transform_point(&p.point_a));
        let on_b = b.signed_distance(&gb.inverse().transform_point(&p.point_b));
        assert!(
            on_a.abs() < 1e-9 && on_b.abs() < 1e-9,
            "{what}: witnesses off the surfaces by {on_a:e}, {on_b:e}"
        );
    }
    let (sa, sb) = (surface(a, ga, 3000), surface(b, gb, 3000));
    let mut sampled = f64::INFINITY;
    for x in &sa {
        for y in &sb {
            sampled = sampled.min((x - y).norm());
        }
    }
    if d >= 0.0 {
        assert!(sampled >= d - 1e-9, "{what}: sampled {sampled} < exact {d}");
        assert!(
            sampled <= d + 0.03,
            "{what}: sampled {sampled} far above exact {d}"
        );
    }
    // The sign: does a point of a's volume lie inside b?
    if d.abs() > 0.01 {
        let overlap = volume(a, ga, 24)
            .iter()
            .any(|x| b.signed_distance(&gb.inverse().transform_point(x)) < 0.0);
        assert_eq!(overlap, d < 0.0, "{what}: d = {d} but overlap = {overlap}");
    }
    sampled
}

#[test]
fn every_pair_of_kinds_matches_brute_force_sampling() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst_gap: f64 = 0.0;
    for ka in 0..KINDS {
        for kb in 0..KINDS {
            for case in 0..6 {
                let (a, b) = (random_shape(&mut rng, ka), random_shape(&mut rng, kb));
                let (ga, gb) = (random_pose(&mut rng, 0.5), random_pose(&mut rng, 0.5));
                let what = format!("kinds ({ka}, {kb}) case {case}");
                let p = distance(&a, &ga, &b, &gb);
                let sampled = check(&a, &ga, &b, &gb, &p, &what);
                if p.distance >= 0.0 {
                    worst_gap = nan_max(worst_gap, sampled - p.distance);
                    // Touching: b moved by d n towards a.
                    let touching = Pose::new(gb.rotation, gb.translation + p.normal * p.distance);
                    let t = distance(&a, &ga, &b, &touching);
                    assert!(
                        t.distance.abs() < 1e-9,
                        "{what}, touching: d = {:e}",
                        t.distance
                    );
                    check(&a, &ga, &b, &touching, &t, &format!("{what}, touching"));
                }
                // The order of the shapes only flips the proximity.
                let q = distance(&b, &gb, &a, &ga);
                assert!(
                    (q.distance - p.distance).abs() < 1e-9,
                    "{what}: not symmetric"
                );
            }
        }
    }
    println!("largest sampled minimum above the exact distance: {worst_gap:.2e} m");
}

#[test]
fn parallel_and_near_parallel_capsules() {
    let cap = |a, b| Shape::Capsule { a, b, radius: 0.05 };
    let id = Pose::identity();
    // Parallel and overlapping along their axes: d = 0.3 − 0.1.
    let (a, b) = (
        cap(v(0., 0., 0.), v(1., 0., 0.)),
        cap(v(0.5, 0.3, 0.), v(1.5, 0.3, 0.)),
    );
    let p = distance(&a, &id, &b, &id);
    assert!((p.distance - 0.2).abs() < 1e-14);
    check(&a, &id, &b, &id, &p, "parallel");
    // Parallel, end to end along the same line.
    let b2 = cap(v(1.5, 0., 0.), v(2.5, 0., 0.));
    let p = distance(&a, &id, &b2, &id);
    assert!((p.distance - 0.4).abs() < 1e-14 && (p.normal + Vector3::x()).norm() < 1e-14);
    // Anti-parallel.
    let b3 = cap(v(1.5, 0.3, 0.), v(0.5, 0.3, 0.));
    assert!((distance(&a, &id, &b3, &id).distance - 0.2).abs() < 1e-14);
    // Near-parallel: tilted by ε about z, the distance is continuous in ε.
    for eps in [1e-12, 1e-9, 1e-6, 1e-3] {
        let tilt = Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), eps));
        let p = distance(&a, &id, &b, &tilt);
        let exact = {
            // b's nearest end to a's axis is its start (0.5, 0.3) rotated by ε.
            let s = tilt.transform_point(&v(0.5, 0.3, 0.));
            s.y - 0.1
        };
        assert!(
            (p.distance - exact).abs() < 1e-12,
            "ε = {eps}: {} vs {exact}",
            p.distance
        );
        check(&a, &id, &b, &tilt, &p, &format!("near-parallel ε = {eps}"));
    }
    // Crossing cores: an overlap of the two radii, with a normal to both.
    let c = cap(v(0.5, -0.5, 0.), v(0.5, 0.5, 0.));
    let p = distance(&a, &id, &c, &id);
    assert!(
        (p.distance + 0.1).abs() < 1e-14 && p.normal.x.abs() < 1e-14 && p.normal.y.abs() < 1e-14
    );
}

#[test]
fn capsules_and_boxes_face_to_face() {
    let id = Pose::identity();
    let cube = Shape::Box {
        half_extents: v(0.5, 0.5, 0.5),
    };
    // A capsule lying flat above the top face.
    let cap = Shape::Capsule {
        a: v(-0.3, 0.1, 0.8),
        b: v(0.3, 0.1, 0.8),
        radius: 0.1,
    };
    let p = distance(&cap, &id, &cube, &id);
    assert!((p.distance - 0.2).abs() < 1e-14 && (p.normal - Vector3::z()).norm() < 1e-14);
    check(&cap, &id, &cube, &id, &p, "capsule flat on a face");
    // Two boxes face to face, aligned and offset.
    let other = Pose::from_translation(v(1.3, 0.2, -0.1));
    let p = distance(&cube, &id, &cube, &other);
    assert!((p.distance - 0.3).abs() < 1e-14 && (p.normal + Vector3::x()).norm() < 1e-14);
    check(&cube, &id, &cube, &other, &p, "box face to face");
    // Edge to edge, crossed.
    let crossed = Pose::new(
        Rotation3::from_axis_angle(&Vector3::x_axis(), PI / 4.0)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), PI / 4.0),
        v(0.0, 0.0, 0.5 + 0.5 * 2f64.sqrt() + 0.05),
    );
    let p = distance(&cube, &id, &cube, &crossed);
    check(&cube, &id, &cube, &crossed, &p, "box edge to edge");
    // A capsule through a box: negative, from the deepest core point.
    let through = Shape::Capsule {
        a: v(-1., 0.2, 0.),
        b: v(1., 0.2, 0.),
        radius: 0.05,
    };
    let p = distance(&through, &id, &cube, &id);
    assert!((p.distance - (-0.3 - 0.05)).abs() < 1e-12, "{}", p.distance);
    check(&through, &id, &cube, &id, &p, "capsule through a box");
    // Overlapping boxes: negative.
    let near = Pose::from_translation(v(0.9, 0.0, 0.0));
    let p = distance(&cube, &id, &cube, &near);
    assert!((p.distance + 0.1).abs() < 1e-12 && (p.normal + Vector3::x()).norm() < 1e-12);
    check(&cube, &id, &cube, &near, &p, "overlapping boxes");
    let tilted = Pose::new(
        Rotation3::from_euler_angles(0.3, 0.2, 0.1),
        v(0.2, 0.7, 0.5),
    );
    let p = distance(&cube, &id, &cube, &tilted);
    check(&cube, &id, &cube, &tilted, &p, "overlapping tilted boxes");
}

#[test]
fn sphere_and_capsule_overlaps_are_exact_depths() {
    // d = (core distance) − r_a − r_b: the core distance by dense sampling of the segments.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for case in 0..20 {
        let (a, b) = (random_shape(&mut rng, 1), random_shape(&mut rng, case % 3));
        let (ga, gb) = (random_pose(&mut rng, 0.15), random_pose(&mut rng, 0.15));
        let p = distance(&a, &ga, &b, &gb);
        let core = |s: &Shape, g: &Pose| -> (Vec<Vector3<f64>>, f64) {
            match *s {
                Shape::Sphere { centre, radius } => (vec![g.transform_point(&centre)], radius),
                Shape::Capsule { a, b, radius } => (
                    (0..=2000)
                        .map(|i| g.transform_point(&(a + (b - a) * (i as f64 / 2000.0))))
                        .collect(),
                    radius,
                ),
                Shape::Box { .. } => unreachable!(),
            }
        };
        let ((ca, ra), (cb, rb)) = (core(&a, &ga), core(&b, &gb));
        let mut m = f64::INFINITY;
        for x in &ca {
            for y in &cb {
                m = m.min((x - y).norm());
            }
        }
        let sampled = m - ra - rb;
        assert!(
            sampled >= p.distance - 1e-12 && sampled <= p.distance + 1e-3,
            "case {case}: {sampled} vs {}",
            p.distance
        );
    }
}

#[test]
fn geometry_beyond_a_million_metres_is_refused_not_overflowed() {
    // A capsule end at 1e154 m made the squared distances overflow, and the
    // capsule a sphere.
    for shape in [
        Shape::Capsule {
            a: Vector3::zeros(),
            b: Vector3::new(1e154, 0.0, 0.0),
            radius: 0.1,
        },
        Shape::Sphere {
            centre: Vector3::zeros(),
            radius: 2e6,
        },
        Shape::Box {
            half_extents: Vector3::new(1.0, 1.0, 1e7),
        },
    ] {
        assert!(shape.validate().is_err(), "{shape:?}");
    }
    let fine = Shape::Capsule {
        a: Vector3::zeros(),
        b: Vector3::new(1e6, 0.0, 0.0),
        radius: 0.1,
    };
    assert!(fine.validate().is_ok());
}
