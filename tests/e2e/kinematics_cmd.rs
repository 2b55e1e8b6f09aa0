//! `qpstack kinematics` against an independent implementation: 4×4
//! homogeneous matrices built straight from the PR2 facts sheet (no URDF, no
//! qpstack code), with the geometric Jacobian from joint axes and origins.

use crate::{qpstack, scratch_dir, seeded};
use nalgebra::{Matrix4, Vector3};
use qpstack_core::numeric::nan_max;
use rand::Rng;
use serde_json::Value;

/// One joint of the facts sheet: name, offset in the parent, axis, revolute?
type Row = (&'static str, [f64; 3], [f64; 3], bool);

fn arm(side: char) -> Vec<Row> {
    let y = if side == 'l' { 0.188 } else { -0.188 };
    let n = |j: &str| -> &'static str { Box::leak(format!("{side}_{j}_joint").into_boxed_str()) };
    vec![
        (n("shoulder_pan"), [0.0, y, 0.0], [0.0, 0.0, 1.0], true),
        (n("shoulder_lift"), [0.1, 0.0, 0.0], [0.0, 1.0, 0.0], true),
        (n("upper_arm_roll"), [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], true),
        (n("elbow_flex"), [0.4, 0.0, 0.0], [0.0, 1.0, 0.0], true),
        (n("forearm_roll"), [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], true),
        (n("wrist_flex"), [0.321, 0.0, 0.0], [0.0, 1.0, 0.0], true),
        (n("wrist_roll"), [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], true),
    ]
}

fn rodrigues(axis: Vector3<f64>, angle: f64) -> Matrix4<f64> {
    let k = axis.normalize();
    let kx = nalgebra::Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    let r = nalgebra::Matrix3::identity() + kx * angle.sin() + kx * kx * (1.0 - angle.cos());
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m
}

fn translation(t: [f64; 3]) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m[(0, 3)] = t[0];
    m[(1, 3)] = t[1];
    m[(2, 3)] = t[2];
    m
}

/// World pose of the tool frame of `side` and the world-aligned frame-origin
/// Jacobian over `joints` (the report's column order).
fn independent(
    side: char,
    q: &dyn Fn(&str) -> f64,
    joints: &[String],
) -> (Matrix4<f64>, Vec<[f64; 6]>) {
    // (name, world axis, world point, revolute) per moving joint.
    let mut moving: Vec<(String, Vector3<f64>, Vector3<f64>, bool)> = Vec::new();
    let mut t = Matrix4::identity();
    let mut step =
        |t: &mut Matrix4<f64>, name: &str, offset: [f64; 3], axis: [f64; 3], revolute: bool| {
            *t *= translation(offset);
            let a = t.fixed_view::<3, 3>(0, 0) * Vector3::from(axis);
            moving.push((
                name.to_string(),
                a,
                t.fixed_view::<3, 1>(0, 3).into_owned(),
                revolute,
            ));
            *t *= if revolute {
                rodrigues(Vector3::from(axis), q(name))
            } else {
                translation((Vector3::from(axis) * q(name)).into())
            };
        };
    step(&mut t, "base_x", [0.0; 3], [1.0, 0.0, 0.0], false);
    step(&mut t, "base_y", [0.0; 3], [0.0, 1.0, 0.0], false);
    step(&mut t, "base_yaw", [0.0; 3], [0.0, 0.0, 1.0], true);
    t *= translation([0.0, 0.0, 0.051]);
    step(
        &mut t,
        "torso_lift_joint",
        [-0.05, 0.0, 0.739675],
        [0.0, 0.0, 1.0],
        false,
    );
    for (name, offset, axis, revolute) in arm(side) {
        step(&mut t, name, offset, axis, revolute);
    }
    t *= translation([0.18, 0.0, 0.0]);
    let p = t.fixed_view::<3, 1>(0, 3).into_owned();
    let columns = joints
        .iter()
        .map(|j| match moving.iter().find(|m| &m.0 == j) {
            None => [0.0; 6],
            Some((_, a, o, true)) => {
                let v = a.cross(&(p - o));
                [v.x, v.y, v.z, a.x, a.y, a.z]
            }
            Some((_, a, _, false)) => [a.x, a.y, a.z, 0.0, 0.0, 0.0],
        })
        .collect();
    (t, columns)
}

#[test]
fn kinematics_agrees_with_an_independent_implementation() {
    let mut rng = seeded(11);
    let dir = scratch_dir("kinematics");
    for trial in 0..20 {
        let names = ["base_x", "base_y", "base_yaw", "torso_lift_joint"]
            .into_iter()
            .map(String::from)
            .chain(
                arm('l')
                    .into_iter()
                    .chain(arm('r'))
                    .map(|r| r.0.to_string()),
            );
        let config: serde_json::Map<String, Value> = names
            .map(|n| (n, Value::from(rng.gen_range(-2.0..2.0))))
            .collect();
        let path = dir.join(format!("config{trial}.json"));
        std::fs::write(&path, Value::Object(config.clone()).to_string()).unwrap();
        let out = qpstack(&[
            "kinematics",
            "--robot",
            "pr2",
            "--config",
            path.to_str().unwrap(),
            "--frames",
            "l_gripper_tool_frame,r_gripper_tool_frame",
        ]);
        assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        let joints: Vec<String> = report["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j.as_str().unwrap().to_string())
            .collect();
        assert_eq!(joints.len(), 18);
        let q = |n: &str| config[n].as_f64().unwrap();
        for (side, frame) in [('l', "l_gripper_tool_frame"), ('r', "r_gripper_tool_frame")] {
            let (t, columns) = independent(side, &q, &joints);
            let f = &report["frames"][frame];
            let mut worst: f64 = 0.0;
            for i in 0..3 {
                worst = nan_max(
                    worst,
                    (f["position"][i].as_f64().unwrap() - t[(i, 3)]).abs(),
                );
                for k in 0..3 {
                    worst = nan_max(
                        worst,
                        (f["rotation"][i][k].as_f64().unwrap() - t[(i, k)]).abs(),
                    );
                }
            }
            for (c, col) in columns.iter().enumerate() {
                for (row, expected) in col.iter().enumerate() {
                    worst = nan_max(
                        worst,
                        (f["jacobian"][row][c].as_f64().unwrap() - expected).abs(),
                    );
                }
            }
            assert!(worst < 1e-9, "trial {trial} {frame}: differs by {worst:e}");
        }
    }
}

#[test]
fn kinematics_prints_every_link_without_frames() {
    let out = qpstack(&["kinematics", "--robot", "pr2"]);
    assert!(out.success);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = report["frames"].as_object().unwrap();
    // 25 PR2 links + world and the two base links.
    assert_eq!(frames.len(), 28);
    assert!(frames.contains_key("world") && frames.contains_key("r_wrist_roll_link"));
}

#[test]
fn kinematics_reports_bad_input_with_a_non_zero_exit() {
    let dir = scratch_dir("kinematics-errors");
    let bad_joint = dir.join("bad_joint.json");
    std::fs::write(&bad_joint, r#"{"l_elbow_flx_joint": 0.3}"#).unwrap();
    let out = qpstack(&[
        "kinematics",
        "--robot",
        "pr2",
        "--config",
        bad_joint.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.success && err.contains("l_elbow_flex_joint"), "{err}");

    let out = qpstack(&[
        "kinematics",
        "--robot",
        "pr2",
        "--frames",
        "l_gripper_tool_frme",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.success && err.contains("l_gripper_tool_frame"),
        "{err}"
    );

    let not_json = dir.join("not.json");
    std::fs::write(&not_json, "{\"a\": }").unwrap();
    let out = qpstack(&[
        "kinematics",
        "--robot",
        "pr2",
        "--config",
        not_json.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.success && err.contains("not.json:1:"), "{err}");

    let out = qpstack(&["kinematics", "--urdf", "/nonexistent.urdf"]);
    assert!(!out.success);
    let out = qpstack(&["kinematics"]);
    assert!(!out.success);
}

#[test]
fn kinematics_loads_a_urdf_and_adds_the_mobile_base_on_request() {
    let urdf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/tests/fixtures/twist_arm.urdf"
    );
    let joints = |args: &[&str]| -> Vec<String> {
        let out = qpstack(args);
        assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        report["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j.as_str().unwrap().to_string())
            .collect()
    };
    // j6 mimics j5, so it is not a column.
    assert_eq!(
        joints(&["kinematics", "--urdf", urdf, "--frames", "tool"]),
        ["j1", "j2", "j3", "j4", "j5"]
    );
    let with_base = joints(&[
        "kinematics",
        "--urdf",
        urdf,
        "--mobile-base",
        "--frames",
        "tool",
    ]);
    assert_eq!(&with_base[..3], &["base_x", "base_y", "base_yaw"]);
    assert_eq!(with_base.len(), 8);
}
