//! What a physics engine is given of a spec (`description::describe`): the
//! robot's URDF with its inertias, its base, and the collision bodies as
//! the spec resolves them.

use crate::spec_path;
use qpstack_core::collision::Shape;
use qpstack_specs::description::describe;
use qpstack_specs::load::load_spec;

#[test]
fn the_ur5e_box_gives_its_urdf_capsules_and_shelf() {
    let loaded = load_spec(&spec_path("ur5e_box"), &[]).unwrap();
    let d = describe(&loaded).unwrap();
    assert_eq!(d.urdf, qpstack_robots::UR5E_URDF);
    assert_eq!(d.urdf.matches("<inertial>").count(), 6);
    assert!(!d.mobile_base && d.locked.is_empty());
    assert_eq!(d.tree.variable_names(), qpstack_robots::UR5E_JOINTS);
    let links: Vec<&str> = d
        .robot_bodies
        .iter()
        .map(|b| d.tree.link_name(b.link))
        .collect();
    assert_eq!(
        links,
        [
            "shoulder_link",
            "upper_arm_link",
            "forearm_link",
            "wrist_1_link",
            "wrist_2_link",
            "wrist_3_link"
        ]
    );
    let [shelf] = &d.world_bodies[..] else {
        panic!("one world body: {:?}", d.world_bodies.len())
    };
    assert!(shelf.name.is_none() && !shelf.moving && shelf.kept_out);
    let shelf = &shelf.body;
    assert_eq!(
        shelf.offset.translation,
        nalgebra::Vector3::new(-0.49, -0.13, 0.25)
    );
    assert!(
        matches!(shelf.shape, Shape::Box { half_extents } if half_extents == nalgebra::Vector3::new(0.15, 0.15, 0.05))
    );
}

#[test]
fn the_pr2_says_it_stands_on_the_planar_base_with_its_torso_locked() {
    let loaded = load_spec(&spec_path("pr2_two_grippers"), &[]).unwrap();
    let d = describe(&loaded).unwrap();
    assert_eq!(d.urdf, qpstack_robots::PR2_URDF);
    assert!(d.mobile_base);
    assert_eq!(d.locked, [("torso_lift_joint".to_string(), 0.2)]);
    assert!(d.robot_bodies.is_empty() && d.world_bodies.is_empty());
}

#[test]
fn a_urdf_robot_gives_its_own_file() {
    let dir = crate::scratch_dir("description_urdf");
    let urdf = dir.join("arm.urdf");
    std::fs::write(&urdf, qpstack_robots::UR5E_URDF).unwrap();
    let text = std::fs::read_to_string(spec_path("ur5e_circle"))
        .unwrap()
        .replace(
            "model: \"ur5e\",",
            &format!("urdf: \"{}\",", urdf.display()),
        );
    let spec = dir.join("spec.ron");
    std::fs::write(&spec, text).unwrap();
    let d = describe(&load_spec(&spec, &[]).unwrap()).unwrap();
    assert_eq!(d.urdf, qpstack_robots::UR5E_URDF);
    assert!(!d.mobile_base);
}

#[test]
fn only_the_bodies_a_collision_task_keeps_the_robot_out_of_are_kept_out() {
    // The pick-and-place keeps out of the box, not the part it picks or its place.
    let loaded = load_spec(&spec_path("ur5e_pick_place"), &[]).unwrap();
    let d = describe(&loaded).unwrap();
    let kept: Vec<(Option<&str>, bool)> = d
        .world_bodies
        .iter()
        .map(|w| (w.name.as_deref(), w.kept_out))
        .collect();
    assert_eq!(
        kept,
        [
            (Some("box"), true),
            (Some("part"), false),
            (Some("place"), false)
        ]
    );
}
