//! The shipped specs that are not the paper's, end to end, each checked for
//! what it claims: a fixed-base industrial arm visiting waypoints and
//! tracking a circle, strict priorities on a redundant arm; their outputs
//! describe that robot and nothing else.

use crate::{load, qpstack, scratch_dir, spec_path};
use qpstack_core::numeric::nan_max;
use qpstack_core::spatial::{rotation_log, Pose};
use qpstack_core::KinematicState;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions, RunOutput};
use std::sync::Arc;

use qpstack_robots::UR5E_JOINTS;

/// The joint positions of `joints` at every recorded tick of `out`, from
/// its `q/<joint>` columns.
fn recorded_configurations(out: &RunOutput, joints: &[&str]) -> Vec<Vec<f64>> {
    let columns: Vec<Vec<f64>> = joints
        .iter()
        .map(|j| out.series.column(&format!("q/{j}")).unwrap())
        .collect();
    (0..out.series.rows.len())
        .map(|k| columns.iter().map(|c| c[k]).collect())
        .collect()
}

/// The UR5e's tool pose at every tick of a run, from its recorded joint
/// positions and the robot's own kinematics.
fn tool_poses(out: &RunOutput) -> Vec<Pose> {
    let tree = Arc::new(qpstack_robots::ur5e().unwrap());
    let tool = tree.link("tool0").unwrap();
    recorded_configurations(out, &UR5E_JOINTS)
        .iter()
        .map(|q| {
            let s = KinematicState::new(tree.clone(), q).unwrap();
            s.relative_pose(tree.root(), tool)
        })
        .collect()
}

fn position_and_angle(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.translation - b.translation).norm(),
        rotation_log(&(a.rotation.inverse() * b.rotation)).norm(),
    )
}

fn run_spec(name: &str, overrides: &[String]) -> RunOutput {
    run(
        &load(name, overrides),
        &Registry::new(),
        &RunOptions::default(),
    )
    .unwrap()
}

/// The arm never exceeds its hard position (±2π) and velocity (π rad/s) limits.
fn within_ur5e_limits(out: &RunOutput) {
    for j in UR5E_JOINTS {
        let q = out.series.column(&format!("q/{j}")).unwrap();
        let qd = out.series.column(&format!("qd/{j}")).unwrap();
        assert!(q.iter().all(|x| x.abs() <= std::f64::consts::TAU), "{j}");
        assert!(
            qd.iter()
                .all(|v| v.abs() <= std::f64::consts::PI * (1.0 + 1e-9)),
            "{j}: {}",
            qd.iter().fold(0.0f64, |m, v| nan_max(m, v.abs()))
        );
    }
}

#[test]
fn the_ur5e_reaches_each_waypoint_within_1_mm_and_1_mrad_before_the_next_begins() {
    let loaded = load("ur5e_waypoints", &[]);
    let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(out.summary.failed_ticks, 0);
    within_ur5e_limits(&out);
    let poses = tool_poses(&out);
    let t = out.series.column("t").unwrap();
    let dt = out.summary.dt;
    // The spec's waypoints come in pairs (arrive, leave): the tool must be
    // there by the time the target leaves again.
    let kind = &loaded.spec.stages[0].tasks[0].kind;
    let qpstack_specs::spec::TaskKind::Track { target, .. } = kind else {
        panic!("the first task tracks the waypoints")
    };
    let points = target.waypoints.as_ref().unwrap();
    let mut checked = 0;
    for pair in points[1..].chunks(2) {
        let (arrive, leave) = (&pair[0], &pair[1]);
        assert_eq!(arrive.position, leave.position);
        let goal = Pose::from_xyz_rpy(arrive.position.unwrap().0, arrive.rpy.unwrap().0);
        let k = t.iter().position(|&x| x >= leave.time - dt - 1e-9).unwrap();
        let (dp, da) = position_and_angle(&poses[k], &goal);
        assert!(
            dp < 1e-3 && da < 1e-3,
            "waypoint at {} s: {dp:.2e} m, {da:.2e} rad at t = {}",
            arrive.time,
            t[k]
        );
        // And it got there on time, not just by the end of the hold.
        let k = t.iter().position(|&x| x >= arrive.time).unwrap();
        let (dp, da) = position_and_angle(&poses[k], &goal);
        assert!(dp < 1e-3 && da < 1e-3, "on arrival at {} s", arrive.time);
        checked += 1;
    }
    assert_eq!(checked, 4);
    // In between, the tool moved: it is not a test of standing still.
    let (travel, _) = position_and_angle(&poses[0], &poses[poses.len() / 2]);
    assert!(travel > 0.1, "{travel}");
}

/// The position error of the tool against the spec's circle, after the first turn.
fn circle_error(out: &RunOutput) -> f64 {
    let (centre, r, period) = (nalgebra::Vector3::new(-0.3919, -0.1333, 0.4879), 0.1, 5.0);
    let (u, v) = (
        nalgebra::Vector3::new(-1.0, 0.0, 0.0),
        nalgebra::Vector3::new(0.0, -1.0, 0.0), // n × u with n = +z
    );
    let t = out.series.column("t").unwrap();
    let poses = tool_poses(out);
    t.iter()
        .zip(&poses)
        .filter(|(t, _)| **t >= period)
        .map(|(t, p)| {
            let theta = std::f64::consts::TAU * t / period;
            let target = centre + (u * theta.cos() + v * theta.sin()) * r;
            (p.translation - target).norm()
        })
        .fold(0.0, nan_max)
}

#[test]
fn the_ur5e_tracks_a_circle_within_1_mm_and_clearly_worse_without_the_feed_forward() {
    let with = run_spec("ur5e_circle", &[]);
    assert_eq!(with.summary.failed_ticks, 0);
    within_ur5e_limits(&with);
    let without = run_spec(
        "ur5e_circle",
        &["stages.arm.tasks.tool.feed_forward=false".to_string()],
    );
    let (e_with, e_without) = (circle_error(&with), circle_error(&without));
    // The recorded target is the circle's own point at each tick.
    let t = with.series.column("t").unwrap();
    let tx = with.series.column("arm/tool/target_x").unwrap();
    let ty = with.series.column("arm/tool/target_y").unwrap();
    for k in (0..t.len()).step_by(97) {
        let theta = std::f64::consts::TAU * t[k] / 5.0;
        assert!(
            (tx[k] - (-0.3919 - 0.1 * theta.cos())).abs() < 1e-9,
            "x at {}",
            t[k]
        );
        assert!(
            (ty[k] - (-0.1333 - 0.1 * theta.sin())).abs() < 1e-9,
            "y at {}",
            t[k]
        );
    }
    assert!(e_with < 1e-3, "with the feed-forward: {e_with:.2e} m");
    // Without it the tool lags by about v / k = (2π · 0.1 / 5) / 10 = 12.6 mm.
    assert!(
        e_without > 5e-3 && e_without > 20.0 * e_with,
        "without: {e_without:.2e} m, with: {e_with:.2e} m"
    );
    // The circle's own numbers: it really goes round, 10 cm from the centre.
    let spread = tool_poses(&with)
        .iter()
        .map(|p| p.translation.y)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    assert!((spread.1 - spread.0 - 0.2).abs() < 2e-3, "{spread:?}");
}

#[test]
fn a_level_1_task_changes_the_motion_but_not_the_level_0_error() {
    let with = load("pr2_arm_priorities", &[]);
    let mut without = with.clone();
    without.spec.stages[0].tasks.retain(|t| t.name != "elbow");
    let runs: Vec<RunOutput> = [&with, &without]
        .iter()
        .map(|l| run(l, &Registry::new(), &RunOptions::default()).unwrap())
        .collect();
    for r in &runs {
        assert_eq!(r.summary.failed_ticks, 0);
        assert_eq!(r.summary.joint_limit_violations, 0);
    }
    let error = |r: &RunOutput| r.series.column("arm/gripper/value").unwrap();
    let (a, b) = (error(&runs[0]), error(&runs[1]));
    let worst = a.iter().chain(&b).fold(0.0f64, |m, e| nan_max(m, *e));
    let apart = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, nan_max);
    assert!(worst < 1e-4, "the gripper tracks in both: {worst:.2e}");
    assert!(apart < 1e-5, "the same level-0 error: {apart:.2e} apart");
    // …while the elbow moves differently: the upper arm rolls towards 0.8 rad.
    let roll = |r: &RunOutput| {
        *r.series
            .column("q/l_upper_arm_roll_joint")
            .unwrap()
            .last()
            .unwrap()
    };
    let (r_with, r_without) = (roll(&runs[0]), roll(&runs[1]));
    assert!(
        r_with - r_without > 0.05,
        "upper arm roll {r_with:.3} with the posture, {r_without:.3} without"
    );
    let posture = runs[0].summary.constraints["elbow"];
    assert!(posture.final_residual < 0.8 - 0.05, "{posture:?}");
}

#[test]
fn a_fixed_base_arm_s_outputs_describe_that_arm_and_nothing_else() {
    let dir = scratch_dir("ur5e-outputs");
    let spec = spec_path("ur5e_circle");
    let out = qpstack(&[
        "run",
        spec.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "scenario.duration=0.2",
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let printed = String::from_utf8(out.stdout).unwrap();
    for absent in ["dual-arm", "closed-loop", "disagreement", "NaN", "fig3"] {
        assert!(!printed.contains(absent), "{absent} in: {printed}");
    }
    assert!(printed.contains("task tool"), "{printed}");
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for j in UR5E_JOINTS {
        assert!(header.contains(&format!("q/{j}").as_str()), "q/{j}");
        assert!(header.contains(&format!("qd/{j}").as_str()), "qd/{j}");
    }
    for present in [
        "t",
        "arm/tool/value",
        "arm/tool/residual",
        "arm/status",
        "arm/solve_us",
        "tick_us",
    ] {
        assert!(header.contains(&present), "{present}");
    }
    for absent in [
        "manipulability_left",
        "dual_arm_manipulability",
        "j1_qdot1_spatial",
        "closed_loop_translation_error",
        "height_left",
        "base_speed",
        "chi_dot_norm",
        "base_disagreement",
        "h_fx",
    ] {
        assert!(!header.contains(&absent), "{absent}");
    }
    // t, q/ and qd/ of 6 joints, the margin, 4 per soft task (value, desired,
    // score, residual), 3 per hard one (no score), the tool's target, 2 per
    // stage, 4 tick columns.
    assert_eq!(
        header.len(),
        1 + 2 * 6 + 1 + 4 + 3 + 3 + 2 + 4,
        "{header:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for absent in [
        "dual_arm_manipulability",
        "dual_arm_manipulability_translational",
        "manipulability",
        "closed_loop_error",
        "base_command_disagreement",
    ] {
        assert!(summary.get(absent).is_none(), "summary.{absent}");
    }
    assert!(
        summary["constraints"]["tool"]["final_residual"]
            .as_f64()
            .unwrap()
            < 1e-3
    );
    for fig in ["tasks", "joints"] {
        assert!(dir.join(format!("{fig}.png")).exists(), "{fig}");
    }
    for fig in [
        "fig3_velocity_norms",
        "fig4_manipulability",
        "fig5_constraints",
    ] {
        assert!(!dir.join(format!("{fig}.png")).exists(), "{fig}");
    }
}

#[test]
fn the_readme_s_own_robot_spec_runs_on_a_urdf_beside_it() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let start = readme.find("<!-- your-own-robot -->").unwrap();
    let block = &readme[start..];
    let open = block.find("```ron\n").unwrap() + "```ron\n".len();
    let close = block[open..].find("```").unwrap();
    let spec = &block[open..open + close];
    let dir = scratch_dir("own-robot");
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/ur5e/ur5e.urdf"),
        dir.join("my_arm.urdf"),
    )
    .unwrap();
    let path = dir.join("my_arm.ron");
    std::fs::write(&path, spec).unwrap();
    let check = qpstack(&["check", path.to_str().unwrap()]);
    assert!(check.success, "{}", String::from_utf8_lossy(&check.stderr));
    let out_dir = dir.join("out");
    let out = qpstack(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("task tool: final value"), "{printed}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["failed_ticks"], 0);
    assert!(
        summary["constraints"]["tool"]["max_residual"]
            .as_f64()
            .unwrap()
            < 1e-3
    );
    assert!(summary.get("dual_arm_manipulability").is_none());
    let csv = std::fs::read_to_string(out_dir.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains("q/shoulder_pan_joint") && !header.contains("base_speed"));
}

#[test]
fn a_target_read_from_a_csv_of_timed_poses_is_followed() {
    // The circle spec's tool, sent along three timed poses from a file instead.
    let text = std::fs::read_to_string(spec_path("ur5e_circle")).unwrap();
    let from = "circle: (centre: [-0.3919, -0.1333, 0.4879], radius: 0.1, period: 5.0,\n                             normal: [0, 0, 1], start: [-1, 0, 0]),";
    assert!(text.contains(from));
    let dir = scratch_dir("csv-target");
    let rpy = "3.141592653589793,0,1.5707963267948966";
    std::fs::write(
        dir.join("poses.csv"),
        format!(
            "t,x,y,z,roll,pitch,yaw\n0,-0.4919,-0.1333,0.4879,{rpy}\n1.5,-0.4919,-0.0333,0.4879,{rpy}\n3,-0.4419,-0.0333,0.5379,{rpy}\n"
        ),
    )
    .unwrap();
    let path = dir.join("csv.ron");
    let spec = text
        .replacen(from, "csv: \"poses.csv\", interpolation: Cubic,", 1)
        .replacen("duration: 15", "duration: 4", 1);
    std::fs::write(&path, spec).unwrap();
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(out.summary.failed_ticks, 0);
    let last = tool_poses(&out).pop().unwrap();
    let goal = Pose::from_xyz_rpy(
        [-0.4419, -0.0333, 0.5379],
        [std::f64::consts::PI, 0.0, std::f64::consts::FRAC_PI_2],
    );
    let (dp, da) = position_and_angle(&last, &goal);
    assert!(
        dp < 1e-3 && da < 1e-3,
        "{dp:.2e} m, {da:.2e} rad from the last pose"
    );
    // A file whose times go back is refused, and says where.
    std::fs::write(
        dir.join("poses.csv"),
        format!("t,x,y,z,roll,pitch,yaw\n0,0,0,0,{rpy}\n2,0,0,0,{rpy}\n1,0,0,0,{rpy}\n"),
    )
    .unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("line 4: times must increase"),
        "{err}"
    );
}

/// The smallest distance between any two non-adjacent bodies of the PR2's
/// capsule set along a run, from its recorded joint positions.
fn smallest_body_distance(out: &RunOutput, loaded: &qpstack_specs::load::LoadedSpec) -> f64 {
    let c = qpstack_specs::controller::Controller::from_spec(loaded, &Registry::new()).unwrap();
    let tree = c.world().state.tree().clone();
    let bodies = qpstack_robots::pr2_collision_bodies(&tree).unwrap();
    let damper = qpstack_tasks::Damper::new(0.05, 0.25, 0.5).unwrap();
    let task = qpstack_tasks::SelfCollision::new(&tree, bodies, damper).unwrap();
    smallest_along_run(out, &tree, |world| task.proximities(world))
}

/// The smallest of the `proximities` distances at every recorded tick of
/// `out`, the world rebuilt from the recorded `q/` of `tree`'s variables.
fn smallest_along_run(
    out: &RunOutput,
    tree: &Arc<qpstack_core::KinematicTree>,
    proximities: impl Fn(&qpstack_core::World) -> Vec<qpstack_core::collision::Proximity>,
) -> f64 {
    recorded_configurations(out, &tree.variable_names())
        .iter()
        .map(|q| {
            let world =
                qpstack_core::World::new(KinematicState::new(tree.clone(), q).unwrap(), vec![])
                    .unwrap();
            proximities(&world)
                .iter()
                .map(|p| p.distance)
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn self_collision_keeps_the_squeezed_arms_apart_and_without_it_they_intersect() {
    let with = load("pr2_arms_squeeze", &[]);
    let out = run(&with, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(out.summary.failed_ticks, 0);
    assert_eq!(
        out.summary.degraded_ticks, 0,
        "{:?}",
        out.summary.first_degradation
    );
    let recorded = out
        .series
        .column("arms/self_collision/min_distance")
        .unwrap()
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let measured = smallest_body_distance(&out, &with);
    assert!(
        measured >= 0.05 - 1e-3 && (recorded - measured).abs() < 1e-9,
        "kept apart: {measured:.4} m (recorded {recorded:.4} m)"
    );
    // The tracking tasks gave way, by priority: while the arms were in each
    // other's way their targets were far (the arms may find a way round later).
    for task in ["left_in", "right_in"] {
        assert!(out.summary.constraints[task].max_residual > 0.1, "{task}");
    }
    // Without the task, the same targets drive the capsules into each other.
    let mut without = with.clone();
    without.spec.stages[0]
        .tasks
        .retain(|t| t.name != "self_collision");
    let out = run(&without, &Registry::new(), &RunOptions::default()).unwrap();
    let measured = smallest_body_distance(&out, &without);
    assert!(measured < 0.0, "they intersect: {measured:.4} m");
}

/// The smallest distance between the UR5e's capsules and `ur5e_box`'s shelf
/// along a run, from its recorded joint positions (exact, not clipped).
fn smallest_box_distance(out: &RunOutput) -> f64 {
    let tree = Arc::new(qpstack_robots::ur5e().unwrap());
    let bodies = qpstack_robots::ur5e_collision_bodies(&tree).unwrap();
    let shelf = qpstack_core::Body::fixed(
        &tree,
        Pose::from_xyz_rpy([-0.49, -0.13, 0.25], [0.0; 3]),
        qpstack_core::Shape::Box {
            half_extents: nalgebra::Vector3::new(0.15, 0.15, 0.05),
        },
    )
    .unwrap();
    let damper = qpstack_tasks::Damper::new(0.05, 0.2, 0.5).unwrap();
    let task = qpstack_tasks::Collision::new(&tree, bodies, vec![shelf], damper).unwrap();
    smallest_along_run(out, &tree, |world| task.proximities(world))
}

/// The largest change of one joint's recorded command between two ticks
/// (the first from rest), per joint of the UR5e.
fn largest_command_changes(out: &RunOutput) -> Vec<f64> {
    UR5E_JOINTS
        .iter()
        .map(|j| {
            let qd = out.series.column(&format!("qd/{j}")).unwrap();
            std::iter::once(0.0)
                .chain(qd.iter().copied())
                .collect::<Vec<_>>()
                .windows(2)
                .map(|w| (w[1] - w[0]).abs())
                .fold(0.0, nan_max)
        })
        .collect()
}

#[test]
fn the_box_stops_the_ur5e_at_the_safety_distance_and_without_it_the_tool_goes_through() {
    let with = load("ur5e_box", &[]);
    let out = run(&with, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(
        out.summary.failed_ticks, 0,
        "{:?}",
        out.summary.first_failure
    );
    let measured = smallest_box_distance(&out);
    let recorded = out
        .series
        .column("arm/box/min_distance")
        .unwrap()
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    assert!(
        measured >= 0.05 - 1e-4 && (recorded - measured).abs() < 1e-9,
        "kept out: {measured:.5} m (recorded {recorded:.5} m)"
    );
    // It went as close as it may: the target pulled it to the safety distance.
    assert!(measured < 0.05 + 1e-3, "{measured}");
    assert!(out.summary.constraints["tool"].final_residual > 0.2);
    // Without the task the tracking drives the wrist into the shelf.
    let mut without = with.clone();
    without.spec.stages[0].tasks.retain(|t| t.name != "box");
    let out = run(&without, &Registry::new(), &RunOptions::default()).unwrap();
    let measured = smallest_box_distance(&out);
    assert!(measured < 0.0, "it goes through: {measured:.4} m");
}

#[test]
fn acceleration_limits_bound_every_command_change_and_the_position_limits_hold() {
    let out = run_spec("ur5e_box", &[]);
    assert_eq!(out.summary.failed_ticks, 0);
    assert_eq!(out.summary.joint_limit_violations, 0);
    within_ur5e_limits(&out);
    let bound = 3.0 * out.summary.dt; // the spec's `max: 3.0`
    let changes = largest_command_changes(&out);
    assert!(
        changes.iter().all(|c| *c <= bound + 1e-9),
        "{changes:?} against {bound}"
    );
    let reported = out.summary.max_command_change.unwrap();
    let largest = changes.iter().copied().fold(0.0, nan_max);
    assert!(
        (reported - largest).abs() < 1e-12,
        "{reported} vs {largest}"
    );
    // The limit binds: the tracking alone would jump at once.
    assert!(largest > 0.99 * bound, "{largest}");
    let free = run_spec(
        "ur5e_box",
        &["stages.arm.acceleration_limits=None".to_string()],
    );
    assert!(free.summary.max_command_change.unwrap() > 10.0 * bound);
}

#[test]
fn a_joint_started_past_its_limit_is_driven_back_within_the_acceleration_limits() {
    // The shoulder pan 0.037 rad past its damper's edge (2π − 0.05).
    let mut loaded = load("ur5e_box", &[]);
    loaded
        .spec
        .robot
        .initial
        .insert("shoulder_pan_joint".into(), 6.27);
    let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(
        out.summary.failed_ticks, 0,
        "{:?}",
        out.summary.first_failure
    );
    assert_eq!(out.summary.degraded_ticks, 0);
    let bound = 3.0 * out.summary.dt;
    assert!(largest_command_changes(&out)
        .iter()
        .all(|c| *c <= bound + 1e-9));
    let pan = out.series.column("q/shoulder_pan_joint").unwrap();
    let edge = std::f64::consts::TAU - 0.05;
    assert!(
        pan[0] > edge && *pan.last().unwrap() <= edge + 1e-6,
        "{:?}",
        pan.last()
    );
}

#[test]
fn every_run_reports_its_largest_command_change() {
    let out = run_spec("ur5e_circle", &["scenario.duration=0.2".to_string()]);
    let reported = out.summary.max_command_change.unwrap();
    let largest = largest_command_changes(&out).into_iter().fold(0.0, nan_max);
    assert!(reported > 0.0 && (reported - largest).abs() < 1e-12);
    let json = serde_json::to_value(&out.summary).unwrap();
    assert_eq!(json["max_command_change"].as_f64(), Some(reported));
}

/// A one-joint robot whose URDF has a box, a cylinder, a sphere and a mesh
/// as `<collision>` elements.
fn colliding_urdf() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/tests/fixtures/two_links_collision.urdf"
    );
    std::fs::read_to_string(path).unwrap()
}

/// The spec of that robot with `from_urdf` bodies (and `bodies`), a world
/// sphere above the arm's tip, one tick of a `Collision` task.
fn from_urdf_spec(dir: &std::path::Path, bodies: &str) -> std::path::PathBuf {
    std::fs::write(dir.join("two_links.urdf"), colliding_urdf()).unwrap();
    let spec = format!(
        r#"Spec(name: "from_urdf", robot: (urdf: "two_links.urdf"), groups: {{"arm": ["j"]}},
  collision: (from_urdf: true, bodies: [{bodies}],
    world: [(position: [0.5, 0, 0.6], sphere: (radius: 0.1))]),
  stages: [(name: "s", variables: ["arm"],
    tasks: [(name: "keep_out", kind: Collision(links: ["arm"], min_distance: 0.01, influence_distance: 1.0))])],
  scenario: (rate: 200, duration: 0.005))"#
    );
    let path = dir.join("from_urdf.ron");
    std::fs::write(&path, spec).unwrap();
    path
}

#[test]
fn a_urdf_s_collision_primitives_are_the_spec_s_bodies_and_spec_bodies_replace_a_link_s() {
    let dir = scratch_dir("from-urdf");
    let distance = |path: &std::path::Path| {
        let loaded = qpstack_specs::load::load_spec(path, &[]).unwrap();
        let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
        out.series.column("s/keep_out/min_distance").unwrap()[0]
    };
    // The URDF's sphere (r 0.06 at the arm's tip, 0.3 m up) is nearest.
    let path = from_urdf_spec(&dir, "");
    assert!((distance(&path) - (0.3 - 0.16)).abs() < 1e-9);
    let out = qpstack(&["check", path.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(out.success && text.contains("skipped arm: mesh"), "{text}");
    // A spec body on `arm` (a 1 cm ball at its origin) replaces its three.
    let path = from_urdf_spec(&dir, r#"(link: "arm", sphere: (radius: 0.01))"#);
    let expected = (0.5f64 * 0.5 + 0.3 * 0.3).sqrt() - 0.11;
    assert!(
        (distance(&path) - expected).abs() < 1e-9,
        "{}",
        distance(&path)
    );
}

/// The worst (NaN-propagating max) of `value(i)` over the rows from `t0` s on.
fn worst_from(t: &[f64], t0: f64, value: impl Fn(usize) -> f64) -> f64 {
    (0..t.len())
        .filter(|&i| t[i] >= t0)
        .map(value)
        .fold(0.0, nan_max)
}

/// `ur5e_circle` with `task` (RON text) added before its joint limits, run
/// with `set`.
fn ur5e_circle_with(task: &str, set: &[&str]) -> RunOutput {
    let text = std::fs::read_to_string(spec_path("ur5e_circle")).unwrap();
    let anchor = "(name: \"joint_limits\"";
    let text = text.replacen(anchor, &format!("{task},\n                {anchor}"), 1);
    // One file per task: tests run at once.
    let mut hash = std::collections::hash_map::DefaultHasher::new();
    std::hash::Hash::hash(task, &mut hash);
    let name = format!("{:016x}.ron", std::hash::Hasher::finish(&hash));
    let path = scratch_dir("with-task").join(name);
    std::fs::write(&path, text).unwrap();
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = qpstack_specs::load::load_spec(&path, &set).unwrap();
    run(&loaded, &Registry::new(), &RunOptions::default()).unwrap()
}

#[test]
fn a_coupled_joint_follows_its_leader_and_the_tool_still_tracks_its_circle_s_points() {
    // wrist_3 = 0.5 · wrist_2 + 0.6854, hard at gain 10, from 0.1 rad off at
    // the start (wrist_3 at 0, wrist_2 at −π/2: 0 + 0.7854 − 0.6854), which
    // asks 1 rad/s of the wrist, within its π rad/s.
    // Five free joints: the tool's position, not its whole pose.
    let out = ur5e_circle_with(
        "(name: \"gear\", kind: Coupling(joint: \"wrist_3_joint\", follows: \"wrist_2_joint\", \
         ratio: 0.5, offset: 0.6854), gain: 10)",
        &[
            "scenario.duration=3",
            "stages.arm.tasks.tool.kind.part=Position",
        ],
    );
    assert_eq!(out.summary.failed_ticks, 0);
    let s = &out.series;
    let (t, a, b) = (
        s.column("t").unwrap(),
        s.column("q/wrist_3_joint").unwrap(),
        s.column("q/wrist_2_joint").unwrap(),
    );
    let gap = |i: usize| a[i] - 0.5 * b[i] - 0.6854;
    assert!(
        (gap(0) - 0.1).abs() < 1e-4,
        "it starts uncoupled: {}",
        gap(0)
    );
    // e(t) = e(0)·exp(−10 t) for a hard equality at gain 10 (explicit Euler
    // at 2 ms: (1 − 0.02)^k): below 1e-6 from 1.5 s on.
    let worst = worst_from(&t, 1.5, |i| gap(i).abs());
    assert!(worst < 1e-6, "coupling error {worst:e} after 1.5 s");
    // The coupling takes the wrist roll's freedom, not the tool's position:
    // 2.75e-5 m at most from 2 s on (2.24e-5 uncoupled, whole pose).
    let residual = s.column("arm/tool/residual").unwrap();
    let late = worst_from(&t, 2.0, |i| residual[i]);
    assert!(late < 1e-4);
}

#[test]
fn a_distance_limit_keeps_the_tool_within_reach_of_the_base_where_the_circle_leaves_it() {
    // Unconstrained, the circle takes the tool 0.58–0.71 m from the base.
    // At most 0.65 m (hard, gain 5): from 0.706 m at the start it converges
    // to the limit and holds it, the circle giving way.
    let out = ur5e_circle_with(
        "(name: \"reach\", kind: Distance(a: Link(\"tool\"), b: Link(\"base_link\"), \
         max: 0.65), gain: 5)",
        &[],
    );
    assert_eq!(out.summary.failed_ticks, 0);
    let (t, d) = (
        out.series.column("t").unwrap(),
        out.series.column("arm/reach/value").unwrap(),
    );
    // The recorded distance is the geometry's: the tool's and base's origins.
    let tool = tool_poses(&out);
    for i in [0, t.len() / 2, t.len() - 1] {
        assert!((tool[i].translation.norm() - d[i]).abs() < 1e-9, "row {i}");
    }
    assert!(d[0] > 0.70, "it starts beyond the limit: {}", d[0]);
    let farthest = worst_from(&t, 3.0, |i| d[i]);
    assert!(farthest <= 0.65 + 1e-6, "{farthest}");
    assert!(farthest >= 0.65 - 1e-4, "the limit binds: {farthest}");
}

#[test]
fn a_tool_that_looks_at_a_point_keeps_its_axis_on_it_while_it_moves() {
    // The tool's position follows the circle; its z axis, at gain 5, turns
    // to the point 0.49 m below the circle's centre and stays on it.
    let out = ur5e_circle_with(
        "(name: \"look\", kind: LookAt(frame: Link(\"tool\"), point: [-0.3919, -0.1333, 0.0]), \
         gain: 5)",
        &[
            "scenario.duration=5",
            "stages.arm.tasks.tool.kind.part=Position",
        ],
    );
    assert_eq!(out.summary.failed_ticks, 0);
    // The angle between the tool's z axis and the point, from the recorded
    // joints' forward kinematics.
    let point = nalgebra::Vector3::new(-0.3919, -0.1333, 0.0);
    let angle = |pose: &Pose| {
        let axis = pose.rotation * nalgebra::Vector3::z();
        axis.angle(&(point - pose.translation))
    };
    let (t, poses) = (out.series.column("t").unwrap(), tool_poses(&out));
    assert!(
        angle(&poses[0]) > 0.1,
        "it starts off: {}",
        angle(&poses[0])
    );
    let worst = worst_from(&t, 2.0, |i| angle(&poses[i]));
    assert!(worst < 1e-4, "{worst} rad off the point after 2 s");
    let residual = out.series.column("arm/tool/residual").unwrap();
    let late = worst_from(&t, 2.0, |i| residual[i]);
    assert!(late < 1e-4, "the circle is still followed");
}

#[test]
fn a_tool_axis_aligned_with_a_direction_stays_aligned_while_it_moves() {
    let out = ur5e_circle_with(
        "(name: \"align\", kind: AxisAlign(frame: Link(\"tool\"), axis: \"z\", \
         direction: [0, 0.3, -1]), gain: 5)",
        &[
            "scenario.duration=5",
            "stages.arm.tasks.tool.kind.part=Position",
        ],
    );
    assert_eq!(out.summary.failed_ticks, 0);
    let direction = nalgebra::Vector3::new(0.0, 0.3, -1.0);
    let angle = |pose: &Pose| (pose.rotation * nalgebra::Vector3::z()).angle(&direction);
    let (t, poses) = (out.series.column("t").unwrap(), tool_poses(&out));
    assert!(
        angle(&poses[0]) > 0.2,
        "it starts off: {}",
        angle(&poses[0])
    );
    let worst = worst_from(&t, 2.0, |i| angle(&poses[i]));
    // 3.6e-6 at the end: Euler steps of a moving arm at 2 ms.
    assert!(worst < 2e-5, "{worst} rad off the direction after 2 s");
}

#[test]
fn region_constraints_cut_the_circle_where_it_leaves_them() {
    // The circle: centre (−0.3919, −0.1333), radius 0.1, in a horizontal
    // plane; unconstrained, the tool's y spans −0.233..−0.033.
    let side = ur5e_circle_with(
        "(name: \"side\", kind: HalfSpace(frame: Link(\"tool\"), normal: [0, 1, 0], \
         offset: -0.18), gain: 5)",
        &[],
    );
    assert_eq!(side.summary.failed_ticks, 0);
    let y: Vec<f64> = tool_poses(&side).iter().map(|p| p.translation.y).collect();
    let lowest = y.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(y.iter().all(|v| !v.is_nan()));
    assert!((-0.18 - 1e-9..=-0.18 + 1e-3).contains(&lowest), "{lowest}");
    // The box cuts x to ±0.07 about the centre: from 0.1 out at the start.
    let boxed = ur5e_circle_with(
        "(name: \"box\", kind: InBox(frame: Link(\"tool\"), centre: [-0.3919, -0.1333, 0.4879], \
         half_extents: [0.07, 0.5, 0.5]), gain: 5)",
        &[],
    );
    assert_eq!(boxed.summary.failed_ticks, 0);
    let t = boxed.series.column("t").unwrap();
    let x: Vec<f64> = tool_poses(&boxed)
        .iter()
        .map(|p| (p.translation.x + 0.3919).abs())
        .collect();
    assert!(x[0] > 0.09, "it starts outside: {}", x[0]);
    let widest = worst_from(&t, 2.0, |i| x[i]);
    assert!((0.07 - 1e-3..=0.07 + 1e-6).contains(&widest), "{widest}");
    // The cone about the vertical through the centre, apex 0.4879 m below
    // the plane: its 0.17 rad half angle (0.084 m at the plane) cuts the
    // 0.1 m circle too.
    let cone = ur5e_circle_with(
        "(name: \"cone\", kind: InCone(frame: Link(\"tool\"), apex: [-0.3919, -0.1333, 0.0], \
         axis: [0, 0, 1], half_angle: 0.17), gain: 5)",
        &[],
    );
    assert_eq!(cone.summary.failed_ticks, 0);
    let t = cone.series.column("t").unwrap();
    let angle: Vec<f64> = tool_poses(&cone)
        .iter()
        .map(|p| {
            let r = p.translation - nalgebra::Vector3::new(-0.3919, -0.1333, 0.0);
            r.angle(&nalgebra::Vector3::z())
        })
        .collect();
    // 6.8e-5 rad over: each 2 ms Euler step along the curved boundary leaks
    // outward (κ v² Δt²/2) until the gain's pull (k γ Δt) balances it.
    let widest = worst_from(&t, 2.0, |i| angle[i]);
    assert!((0.17 - 1e-3..=0.17 + 1e-4).contains(&widest), "{widest}");
}

#[test]
fn placo_s_two_gripper_problem_tracks_both_circles_in_one_qp() {
    // `pr2_two_grippers`, the speed reference: the recorded targets are the
    // circles (5 cm about their centres, in the y-z plane), and each gripper
    // stays within 0.5 mm and 1 mrad of its target throughout.
    let out = run_spec("pr2_two_grippers", &[]);
    assert_eq!(out.summary.failed_ticks, 0);
    assert_eq!(out.summary.motion.as_ref().unwrap().reversals, 0);
    for (side, centre) in [
        ("left", [0.7239, 0.2157, 0.5002]),
        ("right", [0.7239, -0.2157, 0.5002]),
    ] {
        let c = |axis: &str| {
            out.series
                .column(&format!("body/{side}_position/target_{axis}"))
                .unwrap()
        };
        let (x, y, z) = (c("x"), c("y"), c("z"));
        for k in 0..x.len() {
            let r = ((y[k] - centre[1]).powi(2) + (z[k] - centre[2]).powi(2)).sqrt();
            assert!(
                (x[k] - centre[0]).abs() < 1e-12 && (r - 0.05).abs() < 1e-12,
                "{side} {k}"
            );
        }
        // A full turn in 5 s: the target is back at the start at t = 5.
        let t = out.series.column("t").unwrap();
        let k5 = t.iter().position(|&t| t >= 5.0 - 1e-9).unwrap();
        assert!((y[k5] - y[0]).abs() < 1e-9 && (z[k5] - z[0]).abs() < 1e-9);
        let position = &out.summary.constraints[&format!("{side}_position")];
        let orientation = &out.summary.constraints[&format!("{side}_orientation")];
        assert!(
            position.max_residual < 5e-4,
            "{side}: {}",
            position.max_residual
        );
        assert!(
            orientation.max_residual < 1e-3,
            "{side}: {}",
            orientation.max_residual
        );
    }
}
