//! A URDF's `<collision>` primitives become bodies at their origins; meshes
//! are skipped and listed.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use nalgebra::Vector3;
use qpstack_core::collision::Shape;
use qpstack_robots::{parse_urdf, parse_urdf_collision, UrdfOptions};

const URDF: &str = include_str!("fixtures/two_links_collision.urdf");

#[test]
fn spheres_cylinders_and_boxes_are_read_at_their_origins_and_meshes_skipped() {
    let tree = parse_urdf(URDF, "test", &UrdfOptions::default()).unwrap();
    let c = parse_urdf_collision(URDF, "test", &tree).unwrap();
    assert_eq!(c.bodies.len(), 3);
    assert_eq!(c.skipped, vec!["arm: mesh `package://two_links/arm.stl`"]);
    let (base, arm) = (tree.link("base").unwrap(), tree.link("arm").unwrap());
    assert_eq!(c.bodies[0].link, base);
    assert_eq!(
        c.bodies[0].shape,
        Shape::Box {
            half_extents: Vector3::new(0.2, 0.1, 0.05)
        }
    );
    assert!((c.bodies[0].offset.translation - Vector3::new(0.0, 0.0, 0.05)).norm() < 1e-15);
    // The cylinder: a capsule along its own z, which the origin's pitch
    // turns onto the link's x, spanning x ∈ [0, 0.5].
    let Shape::Capsule { a, b, radius } = c.bodies[1].shape else {
        panic!("a cylinder is a capsule: {:?}", c.bodies[1].shape)
    };
    assert_eq!(radius, 0.04);
    let o = c.bodies[1].offset;
    let (a, b) = (o.transform_point(&a), o.transform_point(&b));
    assert_eq!(c.bodies[1].link, arm);
    assert!(a.norm() < 1e-12, "{a}");
    assert!((b - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12, "{b}");
    assert_eq!(
        c.bodies[2].shape,
        Shape::Sphere {
            centre: Vector3::zeros(),
            radius: 0.06
        }
    );
    assert!((c.bodies[2].offset.translation - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
}

#[test]
fn a_degenerate_shape_or_a_link_the_tree_lacks_is_an_error_naming_the_link() {
    let tree = parse_urdf(URDF, "test", &UrdfOptions::default()).unwrap();
    let flat = URDF.replace("radius=\"0.06\"", "radius=\"0\"");
    let err = parse_urdf_collision(&flat, "test", &tree)
        .unwrap_err()
        .to_string();
    assert!(err.contains("link `arm`"), "{err}");
    let other = parse_urdf(
        "<robot name=\"r\"><link name=\"base\"/></robot>",
        "o",
        &UrdfOptions::default(),
    )
    .unwrap();
    let err = parse_urdf_collision(URDF, "test", &other)
        .unwrap_err()
        .to_string();
    assert!(err.contains("link `arm`"), "{err}");
}

#[test]
fn the_reference_pr2_urdf_s_primitives_load_where_it_is_installed() {
    // The full PR2 description lives outside the repository, in `shared/`
    // beside the checkout (as in robots.rs).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/robots/reference-urdf/pr2_description_1.13.1.urdf");
    if !path.exists() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have shared/robots/reference-urdf beside the checkout"
        );
        eprintln!("skipped: no shared/robots/reference-urdf beside the checkout");
        return;
    }
    let path = path.as_path();
    let tree = qpstack_robots::load_urdf(path, &UrdfOptions::default()).unwrap();
    let c = qpstack_robots::load_urdf_collision(path, &tree).unwrap();
    // Links' <collision> elements (Gazebo's own are not links'): each a
    // body or a skipped mesh.
    let text = std::fs::read_to_string(path).unwrap();
    let elements = text.matches("<collision>").count() + text.matches("<collision ").count();
    assert!(c.bodies.len() >= 10, "{}", c.bodies.len());
    assert!(c.bodies.len() + c.skipped.len() <= elements);
    assert!(c.skipped.iter().all(|s| s.contains("mesh")));
}
