//! `replay.html`: written by every `run` (not with `--no-replay`), one
//! self-contained page whose embedded frames match the time series.

use crate::{load, qpstack, scratch_dir, spec_path};
use qpstack_specs::registry::Registry;
use qpstack_specs::replay::{parse_page, ReplayData, MAX_FRAMES, POSITION_SCALE};
use qpstack_specs::runner::{run, RunOptions, RunOutput};

fn column(out: &RunOutput, name: &str) -> Vec<f64> {
    out.series.column(name).unwrap()
}

/// Runs `name` for `duration` s into a scratch folder; the output and the page's data.
fn replay_of(name: &str, duration: f64) -> (RunOutput, ReplayData, String) {
    let dir = scratch_dir(&format!("replay-{name}-{duration}"));
    let loaded = load(name, &[format!("scenario.duration={duration}")]);
    let out = run(
        &loaded,
        &Registry::new(),
        &RunOptions {
            out: Some(&dir),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let html = std::fs::read_to_string(dir.join("replay.html")).unwrap();
    let data = parse_page(&html).expect("the page embeds its data");
    (out, data, html)
}

fn check_frames(out: &RunOutput, data: &ReplayData) {
    let ticks = out.series.rows.len();
    let frames = data.tick.len();
    assert_eq!(data.ticks, ticks);
    assert!(frames <= MAX_FRAMES + 1, "{frames} frames");
    assert_eq!(data.tick[0], 0);
    assert_eq!(
        *data.tick.last().unwrap(),
        ticks - 1,
        "the last tick is shown"
    );
    assert!(data
        .tick
        .windows(2)
        .all(|w| w[1] > w[0] && w[1] - w[0] <= data.step));
    assert_eq!(data.t.len(), frames);
    assert_eq!(data.positions.len(), frames);
    assert_eq!(data.failed.len(), frames);
    assert_eq!(data.parents.len(), data.links.len());
    let t = column(out, "t");
    for (i, &k) in data.tick.iter().enumerate() {
        assert_eq!(data.t[i], t[k], "frame {i} shows tick {k}");
        assert_eq!(data.positions[i].len(), 3 * data.links.len());
    }
    for (name, values) in &data.series {
        assert_eq!(values.len(), frames, "{name}");
        let recorded = column(out, name);
        for (i, &k) in data.tick.iter().enumerate() {
            // An entry is left out (`null`) exactly where the recorded value
            // is not finite: an all-`null` page fails here.
            match values[i] {
                Some(v) => assert!(
                    (v - recorded[k]).abs() <= 1e-3 * recorded[k].abs(),
                    "{name} at tick {k}: {v} against {}",
                    recorded[k]
                ),
                None => assert!(
                    !recorded[k].is_finite(),
                    "{name} at tick {k}: left out, recorded {}",
                    recorded[k]
                ),
            }
        }
    }
}

#[test]
fn the_pr2_page_draws_the_grippers_where_the_time_series_has_them() {
    let (out, data, html) = replay_of("pr2_vkc", 1.0);
    check_frames(&out, &data);
    assert_eq!(data.step, 1, "200 ticks: every one shown");
    assert!(
        !html.contains(" src=") && !html.contains("://") && !html.contains(" href="),
        "self-contained"
    );
    let [left, right] = data.grasp.expect("the spec has a grasp");
    assert_eq!(data.links[left], "l_gripper_tool_frame");
    assert_eq!(data.links[right], "r_gripper_tool_frame");
    // The grippers' heights are recorded columns: the frames must agree with them.
    for (link, col) in [(left, "height_left"), (right, "height_right")] {
        let heights = column(&out, col);
        for (i, &k) in data.tick.iter().enumerate() {
            let z = data.positions[i][3 * link + 2] as f64 / POSITION_SCALE;
            assert!(
                (z - heights[k]).abs() < 1e-4,
                "{col} at tick {k}: {z} vs {}",
                heights[k]
            );
        }
    }
    // The base moves: the root's child carries base_x and base_y.
    let base = data.links.iter().position(|l| l == "base_link").unwrap();
    let x = column(&out, "q/base_x");
    let y = column(&out, "q/base_y");
    let last = data.tick.len() - 1;
    let k = data.tick[last];
    let p = &data.positions[last][3 * base..3 * base + 2];
    assert!((p[0] as f64 / POSITION_SCALE - x[k]).abs() < 1e-3);
    assert!((p[1] as f64 / POSITION_SCALE - y[k]).abs() < 1e-3);
}

#[test]
fn a_long_run_is_decimated_and_says_so() {
    let (out, data, _) = replay_of("ur5e_circle", 5.0);
    check_frames(&out, &data);
    assert_eq!(data.ticks, 2500);
    assert_eq!(data.step, 3);
    assert_eq!(
        data.tools,
        vec![(
            "tool".to_string(),
            data.links.iter().position(|l| l == "tool0").unwrap()
        )]
    );
    assert!(data.grasp.is_none() && data.obstacles.is_empty());
}

#[test]
fn obstacles_and_height_limits_come_from_the_spec() {
    let (out, data, _) = replay_of("pr2_constraints", 0.2);
    check_frames(&out, &data);
    assert_eq!(data.obstacles.len(), 1);
    assert_eq!(data.obstacles[0].radius, 0.6);
    assert_eq!(data.links[data.obstacles[0].frame], "base_link");
    assert_eq!(data.heights.len(), 2);
    assert!(data.heights.iter().all(|h| h.max == 0.47));
}

#[test]
fn no_replay_skips_the_page() {
    let dir = scratch_dir("no-replay");
    let spec = spec_path("ur5e_circle");
    let args = [
        "run",
        spec.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "scenario.duration=0.1",
    ];
    let with_flag: Vec<&str> = args.iter().copied().chain(["--no-replay"]).collect();
    let out = qpstack(&with_flag);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(dir.join("timeseries.csv").exists() && !dir.join("replay.html").exists());
    let out = qpstack(&args);
    assert!(out.success);
    assert!(dir.join("replay.html").exists());
    assert!(String::from_utf8(out.stdout)
        .unwrap()
        .contains("replay.html in a browser"));
}

/// The world position of solid carrier `k` in `frame`, and its rotation
/// as a unit quaternion `[w, x, y, z]`, as the page decodes them.
fn carrier(data: &ReplayData, frame: usize, k: usize) -> ([f64; 3], [f64; 4]) {
    let p = &data.poses[frame][7 * k..7 * k + 7];
    let t = [0, 1, 2].map(|i| p[i] as f64 / POSITION_SCALE);
    let q = [3, 4, 5, 6].map(|i| p[i] as f64 / qpstack_specs::scene::QUATERNION_SCALE);
    (t, q)
}

#[test]
fn the_robot_is_drawn_as_its_shapes_posed_where_the_time_series_puts_its_links() {
    use qpstack_specs::scene::{Role, SolidShape};
    let (out, data, _) = replay_of("ur5e_circle", 0.5);
    // The spec lists no bodies: the shipped model's capsules are drawn.
    assert!(!data.solids.is_empty());
    assert!(data.solids.iter().all(|s| s.role == Role::Robot));
    assert!(data
        .solids
        .iter()
        .any(|s| matches!(s.shape, SolidShape::Capsule { .. })));
    let carriers = 1 + data.solids.iter().filter_map(|s| s.carrier).max().unwrap();
    assert_eq!(data.poses.len(), data.t.len());
    assert!(data.poses.iter().all(|p| p.len() == 7 * carriers));
    // Every carrier's decoded pose is its link's, from the recorded q, at
    // the page's 0.1 mm and 1e-4 quaternion resolution.
    let loaded = load("ur5e_circle", &[]);
    let controller =
        qpstack_specs::controller::Controller::from_spec(&loaded, &Registry::new()).unwrap();
    let world = controller.world();
    let tree = world.state.tree().clone();
    let last = data.t.len() - 1;
    let q: Vec<f64> = world
        .robot_columns()
        .map(|c| column(&out, &format!("q/{}", world.column_name(c)))[data.tick[last]])
        .collect();
    let state = qpstack_core::KinematicState::new(tree.clone(), &q).unwrap();
    let mut matched = 0;
    for link in (0..tree.links().len()).map(qpstack_core::LinkId) {
        let pose = state.relative_pose(tree.root(), link);
        for k in 0..carriers {
            let (t, quat) = carrier(&data, last, k);
            let close = (0..3).all(|i| (t[i] - pose.translation[i]).abs() < 1e-4);
            let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                quat[0], quat[1], quat[2], quat[3],
            ));
            if close && r.to_rotation_matrix().angle_to(&pose.rotation) < 1e-3 {
                matched += 1;
            }
        }
    }
    assert!(
        matched >= carriers,
        "{matched} of {carriers} carriers posed as a link"
    );
}

#[test]
fn a_urdf_s_visual_meshes_are_drawn_and_the_rest_listed() {
    use qpstack_specs::scene::{Role, SolidShape};
    let dir = scratch_dir("visual-meshes");
    std::fs::write(
        dir.join("arm.urdf"),
        r#"<robot name="arm">
  <link name="base"><visual><geometry><box size="0.4 0.2 0.1"/></geometry></visual></link>
  <link name="arm">
    <visual><origin xyz="0.25 0 0"/><geometry><mesh filename="arm.stl" scale="0.5 0.5 0.5"/></geometry></visual>
    <visual><geometry><mesh filename="hand.dae"/></geometry></visual>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
</robot>"#,
    )
    .unwrap();
    std::fs::write(
        dir.join("arm.stl"),
        "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid a\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("arm.ron"),
        r#"Spec(name: "arm", robot: (urdf: "arm.urdf"), groups: {"arm": ["j"]},
  stages: [(name: "s", variables: ["arm"],
    tasks: [(name: "hold", kind: Posture(), weight: 1.0)])],
  scenario: (rate: 100, duration: 0.05))"#,
    )
    .unwrap();
    let loaded = qpstack_specs::load::load_spec(&dir.join("arm.ron"), &[]).unwrap();
    let out_dir = dir.join("out");
    run(
        &loaded,
        &Registry::new(),
        &RunOptions {
            out: Some(&out_dir),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let html = std::fs::read_to_string(out_dir.join("replay.html")).unwrap();
    let data = parse_page(&html).unwrap();
    let visual: Vec<_> = data
        .solids
        .iter()
        .filter(|s| s.role == Role::Visual)
        .collect();
    assert_eq!(visual.len(), 2, "the box and the STL");
    let SolidShape::Mesh {
        vertices,
        triangles,
    } = &visual[1].shape
    else {
        panic!("the STL is a mesh")
    };
    assert_eq!(triangles.len(), 3);
    // Scaled by 0.5, in 0.1 mm: the vertex (1, 0, 0) is 5000.
    assert!(
        vertices.chunks(3).any(|v| v == [5000, 0, 0]),
        "{vertices:?}"
    );
    assert_eq!(visual[1].pose[0], 2500, "at its origin, 0.25 m along x");
    assert_eq!(data.not_drawn.len(), 1);
    assert!(
        data.not_drawn[0].contains("hand.dae"),
        "{:?}",
        data.not_drawn
    );
}
