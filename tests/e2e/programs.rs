//! Programs: the two shipped ones do what their comments claim, a phase
//! switch does not jump, and the controller reports and takes transitions.

use crate::{load, qpstack, scratch_dir, spec_path};
use nalgebra::DVector;
use qpstack_core::numeric::nan_max;
use qpstack_core::{Frame, Pose};
use qpstack_specs::controller::{Controller, ControllerError};
use qpstack_specs::load::LoadedSpec;
use qpstack_specs::program::ProgramError;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions, RunOutput};
use qpstack_specs::scenario::Scenario;

/// One tick of a closed loop: its time, phase, command and the world poses of some links.
struct Row {
    t: f64,
    phase: String,
    qd: DVector<f64>,
    poses: Vec<Pose>,
}

/// The spec's scenario through the controller API (explicit Euler, as
/// `run`), recording the world poses of `links`.
fn follow(loaded: &LoadedSpec, links: &[&str]) -> Vec<Row> {
    let scenario = Scenario::new(loaded, "test").unwrap();
    let mut c = Controller::from_spec(loaded, &Registry::new()).unwrap();
    let tree = c.world().state.tree().clone();
    let ids: Vec<_> = links.iter().map(|l| tree.link(l).unwrap()).collect();
    let mut q = c.initial_positions();
    let mut rows = Vec::new();
    for k in 0..scenario.ticks {
        let t = k as f64 * scenario.dt;
        let tick = c
            .step(q.as_slice(), t, Some(&scenario.wrench.at(t)))
            .unwrap();
        let qd = tick.joint_velocities();
        let w = c.world();
        rows.push(Row {
            t,
            phase: c.phase().unwrap().to_string(),
            qd: qd.clone(),
            poses: ids
                .iter()
                .map(|&l| w.pose(&Frame::link(l), tree.root()).unwrap())
                .collect(),
        });
        q += qd * scenario.dt;
    }
    rows
}

fn in_phase<'a>(rows: &'a [Row], phase: &str) -> impl Iterator<Item = &'a Row> + 'a {
    let phase = phase.to_string();
    rows.iter().filter(move |r| r.phase == phase)
}

/// The last tick of `phase`.
fn end_of<'a>(rows: &'a [Row], phase: &str) -> &'a Row {
    in_phase(rows, phase).last().unwrap()
}

fn program_run(name: &str, overrides: &[String]) -> RunOutput {
    run(
        &load(name, overrides),
        &Registry::new(),
        &RunOptions::default(),
    )
    .unwrap()
}

#[test]
fn the_pick_and_place_runs_its_eight_phases_each_ended_by_convergence() {
    let out = program_run("ur5e_pick_place", &[]);
    let s = &out.summary;
    let p = s.program.as_ref().unwrap();
    let path: Vec<(&str, &str)> = p
        .transitions
        .iter()
        .map(|t| (t.from.as_str(), t.to.as_str()))
        .collect();
    let phases = [
        "approach", "descend", "hold", "lift", "carry", "place", "release", "retreat",
    ];
    let expected: Vec<(&str, &str)> = phases.windows(2).map(|w| (w[0], w[1])).collect();
    assert_eq!(path, expected);
    assert!(
        p.transitions.iter().all(|t| t.why.contains("converged")),
        "{:?}",
        p.transitions
    );
    assert!(p.transitions.windows(2).all(|w| w[0].time < w[1].time));
    assert!(p.finished && p.failure.is_none() && p.final_phase == "retreat");
    assert_eq!(s.failed_ticks, 0);
    // The phase column follows the transitions.
    let (t, phase) = (
        out.series.column("t").unwrap(),
        out.series.column("phase").unwrap(),
    );
    for (i, tr) in p.transitions.iter().enumerate() {
        let k = t.iter().position(|&x| x >= tr.time - 1e-9).unwrap();
        assert_eq!((phase[k - 1], phase[k]), (i as f64, i as f64 + 1.0));
    }
    // The hard collision damper keeps the arm 3 cm from the box throughout.
    let d = out.series.column("arm/box/min_distance").unwrap();
    let closest = d.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(closest >= 0.03 - 1e-6, "closest {closest}");
}

#[test]
fn the_tool_reaches_each_place_and_keeps_its_orientation_over_the_box() {
    let loaded = load("ur5e_pick_place", &[]);
    let rows = follow(&loaded, &["tool0"]);
    let start = rows[0].poses[0];
    let near = |row: &Row, target: [f64; 3]| {
        (row.poses[0].translation - nalgebra::Vector3::from(target)).norm()
    };
    // Converged means within 2 mm of each target.
    for (phase, target) in [
        ("descend", [-0.45, -0.3, 0.05]),
        ("lift", [-0.45, -0.3, 0.32]),
        ("carry", [-0.45, 0.3, 0.32]),
        ("place", [-0.45, 0.3, 0.05]),
    ] {
        let e = near(end_of(&rows, phase), target);
        assert!(e <= 2e-3, "{phase}: {e} m from its target");
    }
    // Carrying, the tool points down as it started, within 2 mrad.
    let carry: Vec<&Row> = in_phase(&rows, "carry").collect();
    let tilt = carry
        .iter()
        .map(|r| (start.rotation.inverse() * r.poses[0].rotation).angle())
        .fold(0.0, nan_max);
    assert!(tilt < 2e-3, "tilted {tilt} rad");
    // It passes over the box (x in its 16 cm, y across it, above its 15 cm top).
    assert!(carry.iter().any(|r| {
        let p = r.poses[0].translation;
        (-0.53..=-0.37).contains(&p.x) && p.y.abs() < 0.04 && p.z > 0.15 + 0.03
    }));
}

#[test]
fn the_pr2_reaches_the_handles_then_carries_the_table_by_algorithm_1() {
    let out = program_run("pr2_reach_and_carry", &[]);
    let p = out.summary.program.as_ref().unwrap();
    assert_eq!(p.transitions.len(), 1, "{:?}", p.transitions);
    let switch = &p.transitions[0];
    assert_eq!(
        (switch.from.as_str(), switch.to.as_str()),
        ("reach", "carry")
    );
    assert!(switch.why.contains("reach_left, reach_right converged"));
    assert!(p.finished && out.summary.failed_ticks == 0);
    // The grasp holds while carrying: the closed-loop error counts from its closing.
    let cl = out.summary.closed_loop_error.unwrap();
    assert!(
        cl.translation_max < 1e-3 && cl.rotation_max < 2e-3,
        "{cl:?}"
    );
    let loaded = load("pr2_reach_and_carry", &[]);
    let rows = follow(
        &loaded,
        &["l_gripper_tool_frame", "r_gripper_tool_frame", "base_link"],
    );
    let at_switch = end_of(&rows, "reach");
    for (k, handle) in [[0.724, 0.266, 0.5], [0.724, -0.266, 0.5]]
        .iter()
        .enumerate()
    {
        let e = (at_switch.poses[k].translation - nalgebra::Vector3::from(*handle)).norm();
        assert!(e <= 2e-3, "gripper {k}: {e} m from its handle");
    }
    let base = |r: &Row| r.poses[2].translation;
    let drove = base(at_switch).x - base(&rows[0]).x;
    assert!((drove - 0.3).abs() < 2e-3, "the base drove {drove} m");
    // Under the human's wrench the admittance law moves the base.
    let moved = in_phase(&rows, "carry")
        .map(|r| (base(r) - base(at_switch)).norm())
        .fold(0.0, nan_max);
    assert!(moved > 0.02, "the base moved {moved} m while carrying");
}

/// The largest joint acceleration `|Δq̇| / Δt` from `t0` for `span` seconds.
fn largest_acceleration(rows: &[Row], t0: f64, span: f64) -> f64 {
    rows.windows(2)
        .filter(|w| w[1].t >= t0 && w[1].t <= t0 + span)
        .map(|w| (&w[1].qd - &w[0].qd).amax() / (w[1].t - w[0].t))
        .fold(0.0, nan_max)
}

#[test]
fn a_blended_switch_does_not_jump_and_one_at_once_does() {
    let blended = follow(&load("pr2_reach_and_carry", &[]), &[]);
    let at_once = follow(
        &load("pr2_reach_and_carry", &["phases.carry.blend=0".to_string()]),
        &[],
    );
    let switch = |rows: &[Row]| rows.iter().find(|r| r.phase == "carry").unwrap().t;
    let smooth = largest_acceleration(&blended, switch(&blended), 0.6);
    let jump = largest_acceleration(&at_once, switch(&at_once), 0.6);
    // The yardstick: the largest acceleration of the carry once blended,
    // under the human's wrench.
    let carry = largest_acceleration(&blended, switch(&blended) + 1.0, 100.0);
    assert!(
        smooth <= carry && jump > 10.0 * smooth,
        "blended {smooth}, at once {jump} rad/s² (the carry after: {carry})"
    );
}

#[test]
fn the_controller_reports_its_phase_and_takes_a_requested_transition() {
    let loaded = load("ur5e_pick_place", &[]);
    let mut c = Controller::from_spec(&loaded, &Registry::new()).unwrap();
    assert_eq!(c.phase(), Some("approach"));
    let q = c.initial_positions();
    let tick = c.step(q.as_slice(), 0.0, None).unwrap();
    assert_eq!(tick.phase, Some(0));
    c.request_transition("carry").unwrap();
    let tick = c.step(q.as_slice(), 0.002, None).unwrap();
    assert_eq!((tick.phase, c.phase()), (Some(4), Some("carry")));
    let t = &c.transitions()[0];
    assert_eq!(
        (t.time, t.from.as_str(), t.to.as_str(), t.why.as_str()),
        (0.002, "approach", "carry", "requested")
    );
    assert!(matches!(
        c.request_transition("cary"),
        Err(ControllerError::Program(ProgramError::UnknownPhase { .. }))
    ));
    // Without a program there is no phase to go to.
    let mut plain = Controller::from_spec(&load("ur5e_circle", &[]), &Registry::new()).unwrap();
    assert_eq!(plain.phase(), None);
    assert!(plain.request_transition("carry").is_err());
}

#[test]
fn a_timeout_with_nowhere_to_go_fails_the_program_and_stops_the_robot() {
    let set = ["phases.approach.timeout.after=0.5".to_string()];
    let loaded = load("ur5e_pick_place", &set);
    let mut c = Controller::from_spec(&loaded, &Registry::new()).unwrap();
    let mut q = c.initial_positions();
    let mut failed_at = None;
    for k in 0..400 {
        let t = k as f64 * 0.002;
        match c.step(q.as_slice(), t, None) {
            Ok(tick) => q += tick.joint_velocities() * 0.002,
            Err(ControllerError::Program(ProgramError::TimedOut { phase, after })) => {
                assert_eq!((phase.as_str(), after), ("approach", 0.5));
                assert!(c.stop_command().iter().all(|v| *v == 0.0));
                failed_at.get_or_insert(t);
            }
            Err(e) => panic!("{e}"),
        }
    }
    let t = failed_at.unwrap();
    assert!((0.5..0.51).contains(&t), "failed at {t}");
    // A refused tick still counts: time goes forward (0.6 s is after the
    // last tick that solved, 0.5 s, and before the last refused, 0.798 s).
    assert!(matches!(
        c.step(q.as_slice(), 0.6, None),
        Err(ControllerError::Time { .. })
    ));
    // `run` says so in its files and its exit code.
    let dir = scratch_dir("timeout").join("out");
    let out = qpstack(&[
        "run",
        spec_path("ur5e_pick_place").to_str().unwrap(),
        "--set",
        &set[0],
        "--out",
        dir.to_str().unwrap(),
        "--no-replay",
    ]);
    assert_eq!(out.code, std::process::ExitCode::from(3));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        stdout.contains(
            "program: ended in phase `approach`, failed: phase `approach` timed out after 0.5 s"
        ),
        "{stdout}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["program"]["finished"], false);
    assert_eq!(
        summary["program"]["failure"],
        "phase `approach` timed out after 0.5 s"
    );
}

/// `ur5e_pick_place` with its first transition's condition replaced by `when`.
fn pick_place_when(test: &str, when: &str) -> RunOutput {
    let text = std::fs::read_to_string(spec_path("ur5e_pick_place")).unwrap();
    let from = "when: Converged(tasks: [\"tool\"], tolerance: 0.002, hold: 0.1))],\n         timeout: (after: 6)";
    assert!(text.contains(from));
    let path = scratch_dir(test).join("spec.ron");
    let text = text.replacen(
        from,
        &format!("when: {when})],\n         timeout: (after: 6)"),
        1,
    );
    std::fs::write(&path, text).unwrap();
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    run(&loaded, &Registry::new(), &RunOptions::default()).unwrap()
}

#[test]
fn a_transition_fires_on_a_distance_or_the_time_in_its_phase() {
    let out = pick_place_when(
        "distance",
        "Below(quantity: Distance(\"tool\", \"part\"), value: 0.2)",
    );
    let first = &out.summary.program.as_ref().unwrap().transitions[0];
    assert!(
        first.why.starts_with("distance(tool, part) 0.1"),
        "{first:?}"
    );
    assert!(first.why.ends_with("< 0.2"), "{first:?}");
    // The tool starts 0.49 m from the part and ends the approach 0.15 m above it.
    assert!((0.5..2.0).contains(&first.time), "{first:?}");
    let out = pick_place_when("elapsed", "Above(quantity: Elapsed, value: 0.3)");
    let first = &out.summary.program.as_ref().unwrap().transitions[0];
    // Tested after each 2 ms tick; entered at the next.
    assert!((first.time - 0.304).abs() < 1e-9, "{first:?}");
    assert_eq!(first.why, "elapsed time 0.3020 > 0.3");
}

#[test]
fn a_phase_s_weights_and_gains_blend_in_and_go_back_after_it() {
    // `hold` doubles the tool's gain and weighs it 10x, blended over 0.2 s.
    let text = std::fs::read_to_string(spec_path("ur5e_pick_place")).unwrap();
    let from = "(name: \"hold\", blend: 0,";
    assert!(text.contains(from));
    let to = "(name: \"hold\", blend: 0.2, gains: { \"tool\": 10 }, weights: { \"tool\": 1e4 },";
    let path = scratch_dir("weights").join("spec.ron");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    let mut c = Controller::from_spec(&loaded, &Registry::new()).unwrap();
    let rule = |c: &Controller| {
        let r = &c.stack().stages()[0].constraints()[0].rule;
        (r.gain(), r.slack_weight().unwrap())
    };
    assert_eq!(rule(&c), (5.0, 1e3));
    let mut q = c.initial_positions();
    let mut seen = Vec::new();
    for k in 0..5000 {
        let t = k as f64 * 0.002;
        let tick = c.step(q.as_slice(), t, None).unwrap();
        q += tick.joint_velocities() * 0.002;
        seen.push((t, c.phase().unwrap().to_string(), rule(&c)));
    }
    let entered = seen.iter().find(|s| s.1 == "hold").unwrap().0;
    let at = |t: f64| seen.iter().find(|s| s.0 >= t - 1e-9).unwrap().2;
    // Halfway through the smoothstep: the gain halfway, the weight at the geometric mean.
    let (k, w) = at(entered + 0.1);
    assert!(
        (k - 7.5).abs() < 1e-9 && (w - 1e3 * 10f64.sqrt()).abs() < 1e-6,
        "{k} {w}"
    );
    assert_eq!(at(entered + 0.2), (10.0, 1e4));
    // `lift` has its own blend (0): back to the task's own at once.
    let lift = seen.iter().find(|s| s.1 == "lift").unwrap().0;
    assert_eq!(at(lift), (5.0, 1e3));
}
