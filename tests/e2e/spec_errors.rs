//! A misspelt or wrong spec gets an error naming the file, line and column
//! and what to write instead; `check` exits non-zero and never panics.

use crate::{qpstack, scratch_dir};

fn shipped(name: &str) -> String {
    std::fs::read_to_string(format!("{}/../specs/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Writes the VKC spec with `from` replaced by `to`, checks it, returns stderr.
fn check_broken(test: &str, from: &str, to: &str) -> String {
    check_broken_in("pr2_vkc.ron", test, from, to)
}

/// Writes shipped spec `spec` with `from` replaced by `to`, checks it, returns stderr.
fn check_broken_in(spec: &str, test: &str, from: &str, to: &str) -> String {
    let text = shipped(spec);
    assert!(text.contains(from), "the spec has `{from}`");
    let path = scratch_dir(test).join("broken.ron");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    assert!(!out.success, "{test}: a broken spec must fail");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains(path.to_str().unwrap()),
        "{test}: names the file: {err}"
    );
    err
}

/// The `line:column` the error gives, and the text found there.
fn located(err: &str, path_end: &str) -> (usize, usize) {
    let at = err.find(path_end).unwrap() + path_end.len();
    let rest: Vec<&str> = err[at..].splitn(4, ':').collect();
    (rest[1].parse().unwrap(), rest[2].parse().unwrap())
}

#[test]
fn every_shipped_spec_checks() {
    for name in crate::shipped() {
        let spec = format!("{name}.ron");
        let path = format!("{}/../specs/{spec}", env!("CARGO_MANIFEST_DIR"));
        let out = qpstack(&["check", &path]);
        assert!(
            out.success,
            "{spec}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8(out.stdout).unwrap().contains(": ok ("));
    }
}

#[test]
fn a_misspelt_field_gets_its_line_column_and_the_right_name() {
    let err = check_broken("field", "damping:", "dampng:");
    assert!(
        err.contains("unknown field `dampng`") && err.contains("write `damping` instead"),
        "{err}"
    );
    let (line, column) = located(&err, "broken.ron");
    let text = shipped("pr2_vkc.ron");
    let row = text.lines().nth(line - 1).unwrap();
    assert!(row.contains("damping"), "line {line} is `{row}`");
    assert!(
        column >= row.find("damping").unwrap(),
        "column {column} in `{row}`"
    );
}

#[test]
fn a_misspelt_task_kind_gets_the_closest_kind() {
    let err = check_broken("kind", "kind: Coordination(", "kind: Coordinaton(");
    assert!(
        err.contains("unknown kind `Coordinaton`") && err.contains("write `Coordination` instead"),
        "{err}"
    );
}

#[test]
fn a_misspelt_frame_joint_group_or_chain_names_the_closest_one() {
    let cases = [
        (
            "frame",
            "grasp: (left: \"left\"",
            "grasp: (left: \"lefft\"",
            "unknown frame `lefft`",
            "write `\"left\"` instead",
        ),
        (
            "joint",
            "\"l_elbow_flex_joint\": -0.5",
            "\"l_elbow_flx_joint\": -0.5",
            "unknown joint `l_elbow_flx_joint`",
            "`\"l_elbow_flex_joint\"`",
        ),
        (
            "group",
            "variables: [\"left_arm\", \"right_arm\"]",
            "variables: [\"left_arm\", \"rigt_arm\"]",
            "unknown stage variable",
            "`\"right_arm\"`",
        ),
        (
            "chain",
            "chain: \"vkc\"",
            "chain: \"vck\"",
            "unknown virtual chain `vck`",
            "`\"vkc\"`",
        ),
        (
            "backend",
            "backend: \"dense\"",
            "backend: \"dens\"",
            "no solver backend named `dens`",
            "`\"dense\"`",
        ),
    ];
    for (test, from, to, what, help) in cases {
        let err = check_broken(test, from, to);
        assert!(err.contains(what) && err.contains(help), "{test}: {err}");
        let (line, _) = located(&err, "broken.ron");
        let text = shipped("pr2_vkc.ron").replacen(from, to, 1);
        let bad = to.split('"').nth(1).unwrap_or(to);
        assert!(
            text.lines().nth(line - 1).unwrap().contains(bad),
            "{test}: line {line}"
        );
    }
}

#[test]
fn bad_numbers_are_refused_with_the_reason() {
    let cases = [
        (
            "gain",
            "gain: 0, weight: 1e4",
            "gain: -1, weight: 1e4",
            "gain must be a finite number ≥ 0",
        ),
        (
            "weight",
            "gain: 0, weight: 1e4",
            "gain: 0, weight: -5",
            "slack weight must be a finite number > 0",
        ),
        (
            "nan",
            "\"l_elbow_flex_joint\": -0.5",
            "\"l_elbow_flex_joint\": NaN",
            "must be a finite number",
        ),
        (
            "damping",
            "damping: [30, 30, 80, 40, 40, 40]",
            "damping: [30, 30, 80, 40, 40]",
            "expected a list of 6 numbers, got 5",
        ),
        (
            "zero damping",
            "damping: [30, 30, 80, 40, 40, 40]",
            "damping: [30, 0, 80, 40, 40, 40]",
            "every damping entry must be a finite number > 0",
        ),
        (
            "dimension",
            "kind: ClosedLoopTranslation, gain: 5",
            "kind: ClosedLoopTranslation, desired: [0, 0], gain: 5",
            "desired value must be 3 finite numbers, got 2",
        ),
        ("syntax", "stages: [", "stages: [[", "Expected"),
    ];
    for (test, from, to, what) in cases {
        let err = check_broken(test, from, to);
        assert!(err.contains(what), "{test}: {err}");
        assert!(
            located(&err, "broken.ron").0 > 0,
            "{test}: has a line: {err}"
        );
    }
}

#[test]
fn set_overrides_by_path_and_names_a_wrong_path() {
    let spec = format!("{}/../specs/pr2_vkc.ron", env!("CARGO_MANIFEST_DIR"));
    let ok = qpstack(&[
        "check",
        &spec,
        "--set",
        "stages.arms.tasks.coordination_left.weight=50",
        "--set",
        "scenario.wrench.0.amplitude=[1,1,1,1,1,1]",
    ]);
    assert!(ok.success, "{}", String::from_utf8_lossy(&ok.stderr));
    let bad = qpstack(&["check", &spec, "--set", "scenario.durration=5"]);
    let err = String::from_utf8(bad.stderr).unwrap();
    assert!(
        !bad.success
            && err.contains("no field `durration`")
            && err.contains("write `duration` instead"),
        "{err}"
    );
    let bad = qpstack(&["check", &spec, "--set", "stages.arm.gain=1"]);
    let err = String::from_utf8(bad.stderr).unwrap();
    assert!(
        err.contains("no entry named `arm`") && err.contains("`arms`"),
        "{err}"
    );
}

#[test]
fn bad_targets_are_refused_where_the_task_is_named() {
    let cases = [
        (
            "ur5e_waypoints.ron",
            "times",
            "(time: 2.0, position",
            "(time: 1.0, position",
            "increas",
        ),
        (
            "ur5e_waypoints.ron",
            "nan time",
            "(time: 3.5, position",
            "(time: NaN, position",
            "finite",
        ),
        (
            "ur5e_circle.ron",
            "radius",
            "radius: 0.1,",
            "radius: 0.0,",
            "radius",
        ),
        (
            "ur5e_circle.ron",
            "normal",
            "normal: [0, 0, 1]",
            "normal: [0, 0, 0]",
            "normal",
        ),
        (
            "ur5e_circle.ron",
            "two targets",
            "circle: (",
            "velocity: [0, 0.1, 0, 0, 0, 0], circle: (",
            "a target is one of",
        ),
        (
            "ur5e_circle.ron",
            "missing csv",
            "circle: (centre: [-0.3919, -0.1333, 0.4879], radius: 0.1, period: 5.0,\n                             normal: [0, 0, 1], start: [-1, 0, 0]),",
            "csv: \"no_such_poses.csv\",",
            "pose file",
        ),
    ];
    for (spec, test, from, to, what) in cases {
        let err = check_broken_in(spec, test, from, to);
        assert!(err.contains(what), "{test}: {err}");
        let (line, _) = located(&err, "broken.ron");
        assert!(line > 0, "{test}: located: {err}");
    }
}

#[test]
fn a_spec_without_a_scenario_checks_and_builds_but_does_not_run() {
    let text = shipped("ur5e_circle.ron");
    let start = text.find("    scenario: (").unwrap();
    let path = scratch_dir("no-scenario").join("controller_only.ron");
    std::fs::write(&path, format!("{})\n", &text[..start])).unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    assert!(qpstack_specs::controller::Controller::from_spec(
        &loaded,
        &qpstack_specs::registry::Registry::new()
    )
    .is_ok());
    for command in ["run", "bench"] {
        let out = qpstack(&[command, path.to_str().unwrap()]);
        assert!(!out.success, "{command}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(
            err.contains(&format!("`{command}` simulates the spec's `scenario`"))
                && err.contains("add `scenario: (rate: 200, duration: 10)`"),
            "{command}: {err}"
        );
    }
}

#[test]
fn a_misspelt_solver_on_the_command_line_is_a_usage_error_naming_the_known_ones() {
    let spec = format!("{}/../specs/ur5e_circle.ron", env!("CARGO_MANIFEST_DIR"));
    let out = qpstack(&["run", &spec, "--solver", "clarabl"]);
    assert!(!out.success);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("no solver backend named `clarabl`") && err.contains("\"clarabel\""),
        "{err}"
    );
}

#[test]
fn check_refuses_what_run_would_and_nonsense_besides_each_located() {
    let cases = [
        (
            "same gripper",
            "grasp: (left: \"left\", right: \"right\"",
            "grasp: (left: \"left\", right: \"left\"",
            "the grasp's `left` and `right` are the same frame",
            "grasp:",
        ),
        (
            "two stages",
            "name: \"arms\",",
            "name: \"base_vkc\",",
            "two stages are called `base_vkc`",
            "name: \"base_vkc\",",
        ),
        (
            "objective outside",
            "Regularisation(weight: 1e-2),",
            "Regularisation(weight: 1e-2, variables: [\"base\"]),",
            "`base_x` is not a variable of this stage",
            "Regularisation(weight: 1e-2, variables",
        ),
        (
            "arm of the other gripper",
            "Manipulability(of: Arm(gripper: \"left\", group: \"left_arm\")",
            "Manipulability(of: Arm(gripper: \"left\", group: \"right_arm\")",
            "does not move `left`",
            "\"right_arm\"",
        ),
        (
            "empty group",
            "\"base\": [\"base_x\", \"base_y\", \"base_yaw\"],",
            "\"base\": [\"base_x\", \"base_y\", \"base_yaw\"], \"nothing\": [],",
            "joint group `nothing` has no joint",
            "\"nothing\"",
        ),
        (
            "nan step",
            "Sinusoid(amplitude",
            "Step(at: NaN, value: [1, 0, 0, 0, 0, 0]), Sinusoid(amplitude",
            "a step needs a finite time `at`",
            "Step",
        ),
        (
            "alias to a typo",
            "\"torso\": \"torso_lift_link\"",
            "\"torso\": \"torso_lift_lnk\"",
            "unknown link (in `frames`) `torso_lift_lnk`",
            "\"torso_lift_lnk\"",
        ),
        (
            "key twice",
            "\"left\": \"l_gripper_tool_frame\",",
            "\"left\": \"l_gripper_tool_frame\", \"left\": \"r_gripper_tool_frame\",",
            "`left` is given twice",
            "\"left\": \"r_gripper_tool_frame\"",
        ),
    ];
    for (test, from, to, what, at) in cases {
        let err = check_broken(test, from, to);
        assert!(err.contains(what), "{test}: {err}");
        let (line, _) = located(&err, "broken.ron");
        let text = shipped("pr2_vkc.ron").replacen(from, to, 1);
        assert!(
            text.lines().nth(line - 1).is_some_and(|l| l.contains(at)),
            "{test}: line {line} has no `{at}`: {err}"
        );
    }
}

#[test]
fn a_task_given_twice_is_located_where_it_is_given_the_second_time() {
    let from = "(name: \"closed_loop_translation\", kind: ClosedLoopTranslation";
    let err = check_broken(
        "task twice",
        from,
        "(name: \"closed_loop_orientation\", kind: ClosedLoopTranslation",
    );
    assert!(
        err.contains("two tasks of stage `arms` are called `closed_loop_orientation`"),
        "{err}"
    );
    let (line, _) = located(&err, "broken.ron");
    let text = shipped("pr2_vkc.ron");
    let second = text.lines().position(|l| l.contains(from)).unwrap() + 1;
    assert_eq!(line, second, "{err}");
}

#[test]
fn overrides_with_non_finite_numbers_say_so() {
    let spec = format!("{}/../specs/pr2_vkc.ron", env!("CARGO_MANIFEST_DIR"));
    for set in [
        "scenario.duration=NaN",
        "scenario.wrench.0.amplitude=[1,inf,1,1,1,1]",
    ] {
        let out = qpstack(&["check", &spec, "--set", set]);
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(
            !out.success && err.contains("is not a finite number"),
            "{set}: {err}"
        );
        assert!(!err.contains("invalid type: null"), "{err}");
    }
}

#[test]
fn a_flag_that_would_be_ignored_is_a_usage_error() {
    let out = qpstack(&["kinematics", "--robot", "pr2", "--mobile-base"]);
    assert!(out.code == std::process::ExitCode::from(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("cannot be used with"), "{err}");
    // And a configuration naming a joint twice is refused, not last-wins.
    let path = scratch_dir("config-twice").join("q.json");
    std::fs::write(
        &path,
        r#"{"l_elbow_flex_joint": -0.5, "l_elbow_flex_joint": -1.0}"#,
    )
    .unwrap();
    let out = qpstack(&[
        "kinematics",
        "--robot",
        "pr2",
        "--config",
        path.to_str().unwrap(),
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("`l_elbow_flex_joint` is given twice"),
        "{err}"
    );
}

/// A value given by `--set` is not in the file: its mistake names the
/// override, not a line of the file; the file's own mistakes stay located.
#[test]
fn a_bad_value_given_by_set_names_the_override_not_a_line() {
    let spec = format!("{}/../specs/ur5e_circle.ron", env!("CARGO_MANIFEST_DIR"));
    let fine = "stages.arm.tasks.tool.weight=50";
    for (bad, says) in [
        (
            "stages.arm.tasks.tool.gain=-1",
            "gain must be a finite number ≥ 0",
        ),
        ("scenario.rate=-5", "must be finite numbers > 0"),
    ] {
        let out = qpstack(&["check", &spec, "--set", fine, "--set", bad]);
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(!out.success, "{bad}: {err}");
        assert!(
            err.contains(&format!("ur5e_circle.ron: --set {bad}: ")) && err.contains(says),
            "{bad}: {err}"
        );
        assert!(!err.contains(&format!("--set {fine}")), "{bad}: {err}");
    }
    let text = shipped("ur5e_circle.ron").replacen("gain: 10", "gain: -1", 1);
    let path = scratch_dir("set_blame").join("broken.ron");
    std::fs::write(&path, text).unwrap();
    let out = qpstack(&["check", path.to_str().unwrap(), "--set", fine]);
    let err = String::from_utf8(out.stderr).unwrap();
    let (line, _) = located(&err, "broken.ron");
    assert!(line > 0 && !err.contains("--set"), "{err}");
}

/// A bare word is not a value: RON would read it as `()` and clear the field.
#[test]
fn a_bare_word_given_by_set_is_refused_with_the_quoted_form() {
    let spec = format!("{}/../specs/ur5e_circle.ron", env!("CARGO_MANIFEST_DIR"));
    let out = qpstack(&["check", &spec, "--set", "stages.arm.tasks.tool.weight=abc"]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("`abc` is not a value") && err.contains("\"abc\""),
        "{err}"
    );
}

#[test]
fn bad_acceleration_limits_are_located_with_a_fix() {
    let here = "acceleration_limits: (max: 3.0)";
    let line_of = |to: &str| {
        shipped("ur5e_box.ron")
            .replacen(here, to, 1)
            .lines()
            .position(|l| l.contains("acceleration_limits:"))
            .unwrap()
            + 1
    };
    let cases = [
        (
            "negative",
            "acceleration_limits: (max: -1.0)",
            "finite number > 0",
        ),
        (
            "zero",
            "acceleration_limits: (max: 0.0)",
            "finite number > 0",
        ),
        ("nan", "acceleration_limits: (max: NaN)", "NaN"),
        (
            "unknown joint",
            "acceleration_limits: (joints: {\"elbow_jiont\": 2.0})",
            "elbow_joint",
        ),
        ("empty", "acceleration_limits: ()", "`max`"),
        (
            "period",
            "acceleration_limits: (max: 3.0, period: 0.005)",
            "scenario",
        ),
    ];
    for (test, to, what) in cases {
        let err = check_broken_in("ur5e_box.ron", test, here, to);
        assert!(err.contains(what), "{test}: {err}");
        let (line, _) = located(&err, "broken.ron");
        assert!(
            line == line_of(to) || test == "nan",
            "{test}: line {line}: {err}"
        );
    }
    // Without a scenario the period must be given.
    let text = shipped("ur5e_box.ron");
    let cut = text.find("    scenario:").unwrap();
    let path = scratch_dir("accel-no-scenario").join("broken.ron");
    std::fs::write(&path, format!("{})\n", &text[..cut])).unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.success && err.contains("add `period"), "{err}");
}

#[test]
fn a_slash_or_a_control_character_in_a_stage_or_task_name_is_refused_where_it_is() {
    // `arm/tool/score` would be both stage `arm` task `tool` and stage `arm/tool`.
    for (from, to, what) in [
        ("name: \"arm\"", "name: \"arm/x\"", "stage name `arm/x`"),
        ("name: \"tool\"", "name: \"to/ol\"", "task name `to/ol`"),
        (
            "name: \"tool\"",
            "name: \"to\\u{0}ol\"",
            "task name `to\\0ol`",
        ),
    ] {
        let err = check_broken_in("ur5e_circle.ron", "slash", from, to);
        assert!(err.contains(what), "{err}");
        let (line, _) = located(&err, "broken.ron");
        let text = shipped("ur5e_circle.ron");
        let row = text.lines().nth(line - 1).unwrap();
        assert!(row.contains(from), "{what}: line {line} is `{row}`");
    }
}

#[test]
fn a_frame_alias_must_name_a_link_be_no_link_s_name_and_be_used() {
    let from = "frames: { \"tool\": \"tool0\" }";
    for (to, what) in [
        (
            "frames: { \"tool\": \"tool0\", \"tool0\": \"base_link\" }",
            "frame alias `tool0` is also the name of a link",
        ),
        (
            "frames: { \"tool\": \"tool0\", \"tip\": \"tool\" }",
            "frame alias `tip` names another alias, `tool`, not a link",
        ),
        (
            "frames: { \"tool\": \"tool0\", \"me\": \"me\" }",
            "frame alias `me` names itself",
        ),
        (
            "frames: { \"tool\": \"tool0\", \"spare\": \"tool0\" }",
            "frame alias `spare` is never used",
        ),
    ] {
        let err = check_broken_in("ur5e_circle.ron", "alias", from, to);
        assert!(err.contains(what), "{err}");
        let (line, column) = located(&err, "broken.ron");
        let row = shipped("ur5e_circle.ron").replacen(from, to, 1);
        let row = row.lines().nth(line - 1).unwrap();
        let alias = what.split('`').nth(1).unwrap();
        assert!(
            row[column - 1..].starts_with(&format!("\"{alias}\":")),
            "{what}: at `{row}` column {column}"
        );
    }
}

#[test]
fn a_task_s_error_is_located_at_the_task_not_at_an_alias_of_its_name() {
    // The task `tool` and the alias `tool` (line 15): the error is the task's.
    let err = check_broken_in(
        "ur5e_circle.ron",
        "task-line",
        "radius: 0.1",
        "radius: -0.1",
    );
    assert!(err.contains("radius"), "{err}");
    let (line, _) = located(&err, "broken.ron");
    let text = shipped("ur5e_circle.ron");
    let row = text.lines().nth(line - 1).unwrap();
    assert!(row.contains("(name: \"tool\""), "line {line} is `{row}`");
}

#[test]
fn set_takes_a_kind_written_as_in_the_file() {
    use qpstack_specs::load::load_spec;
    use qpstack_specs::spec::{InterpolationSpec, TaskKind};
    let spec = |name: &str| format!("{}/../specs/{name}.ron", env!("CARGO_MANIFEST_DIR"));
    let waypoints = spec("ur5e_waypoints");
    let tool = |s: &qpstack_specs::spec::Spec| s.stages[0].tasks[0].clone();
    for (value, cubic) in [("Linear", false), ("Cubic", true)] {
        let set = [format!(
            "stages.arm.tasks.tool.kind.target.interpolation={value}"
        )];
        let loaded = load_spec(waypoints.as_ref(), &set).unwrap();
        let TaskKind::Track { target, .. } = tool(&loaded.spec).kind else {
            panic!("a Track")
        };
        assert_eq!(
            target.interpolation == InterpolationSpec::Cubic,
            cubic,
            "{value}"
        );
    }
    let circle = spec("ur5e_circle");
    let set = ["stages.arm.tasks.joint_limits.kind=Posture(reference: [0, 0, 0, 0, 0, 0])".into()];
    let loaded = load_spec(circle.as_ref(), &set).unwrap();
    assert_eq!(
        loaded.spec.stages[0].tasks[1].kind,
        TaskKind::Posture {
            reference: Some(vec![0.0; 6])
        }
    );
    // `Posture()`: every field at its default.
    let set = ["stages.arm.tasks.joint_limits.kind=Posture()".into()];
    let loaded = load_spec(circle.as_ref(), &set).unwrap();
    assert_eq!(
        loaded.spec.stages[0].tasks[1].kind,
        TaskKind::Posture { reference: None }
    );
    // RON's own options are still options; a misspelt kind names the valid ones.
    let set = ["stages.arm.tasks.tool.weight=Some(5)".into()];
    assert_eq!(
        load_spec(circle.as_ref(), &set).unwrap().spec.stages[0].tasks[0].weight,
        Some(5.0)
    );
    let set = ["stages.arm.tasks.tool.kind.target.interpolation=Cubik".into()];
    let err = load_spec(waypoints.as_ref(), &set).unwrap_err().to_string();
    assert!(
        err.contains("unknown variant `Cubik`, expected `Linear` or `Cubic`"),
        "{err}"
    );
}

#[test]
fn a_hard_collision_pair_closer_than_min_distance_at_the_start_is_found_by_check() {
    // It failed every tick with only "the QP is infeasible".
    let err = check_broken_in(
        "ur5e_box.ron",
        "collision-start",
        "position: [-0.49, -0.13, 0.25]",
        "position: [0, 0, 0.1]",
    );
    assert!(
        err.contains("task `box`: the bodies of `shoulder_link` and `world body 1` are")
            && err.contains("(overlapping), closer than its min_distance 0.05 m"),
        "{err}"
    );
    assert!(err.contains("leave the pair out"), "{err}");
    let (line, _) = located(&err, "broken.ron");
    let row = shipped("ur5e_box.ron")
        .lines()
        .nth(line - 1)
        .unwrap()
        .to_string();
    assert!(row.contains("(name: \"box\""), "line {line} is `{row}`");
}

#[test]
fn a_value_nested_too_deep_is_an_error_in_the_spec_s_words() {
    let deep = format!(
        "params: (deep: {}{}, ",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let text = std::fs::read_to_string(format!(
        "{}/../examples/custom_task.ron",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .replacen("params: (", &deep, 1);
    let path = scratch_dir("deep-ron").join("deep.ron");
    std::fs::write(&path, text).unwrap();
    let out = qpstack(&["check", path.to_str().unwrap()]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("values nested too deep (more than 128 levels)"),
        "{err}"
    );
    assert!(!err.contains("serde_stacker"), "{err}");
}

#[test]
fn a_coupling_names_two_joints_of_the_robot_and_its_follower_is_a_stage_variable() {
    let from = "(name: \"joint_limits\"";
    let gear = |joint: &str, follows: &str| {
        format!(
            "(name: \"gear\", kind: Coupling(joint: \"{joint}\", follows: \"{follows}\")),\n{from}"
        )
    };
    let err = check_broken_in(
        "ur5e_circle.ron",
        "coupling-typo",
        from,
        &gear("wrist_3_jiont", "wrist_2_joint"),
    );
    assert!(err.contains("write `\"wrist_3_joint\"` instead"), "{err}");
    let err = check_broken_in(
        "ur5e_circle.ron",
        "coupling-self",
        from,
        &gear("wrist_3_joint", "wrist_3_joint"),
    );
    assert!(err.contains("cannot be coupled to itself"), "{err}");
}

#[test]
fn a_look_at_takes_one_point_or_one_target_and_an_axis_x_y_or_z() {
    let from = "(name: \"joint_limits\"";
    let with = |kind: &str| format!("(name: \"look\", kind: {kind}),\n{from}");
    for (kind, what) in [
        (
            "LookAt(frame: Link(\"tool\"))",
            "look at a `point` or a `target`",
        ),
        (
            "LookAt(frame: Link(\"tool\"), point: [1, 0, 0], target: Link(\"tool\"))",
            "look at a `point` or a `target`",
        ),
        (
            "AxisAlign(frame: Link(\"tool\"), axis: \"w\", direction: [0, 0, 1])",
            "the pointing axis is \"x\", \"y\" or \"z\", got \"w\"",
        ),
        (
            "AxisAlign(frame: Link(\"tool\"), direction: [0, 0, 0])",
            "not all 0",
        ),
    ] {
        let err = check_broken_in("ur5e_circle.ron", "look-at", from, &with(kind));
        assert!(err.contains(what), "{kind}: {err}");
    }
}

/// The line of the first `needle` in shipped spec `spec` (1-based).
fn line_of(spec: &str, needle: &str) -> usize {
    let text = shipped(spec);
    text[..text.find(needle).unwrap()].matches('\n').count() + 1
}

#[test]
fn a_transition_to_an_unknown_phase_names_the_closest() {
    let err = check_broken_in(
        "ur5e_pick_place.ron",
        "phase-to",
        "(to: \"descend\",",
        "(to: \"decend\",",
    );
    assert!(
        err.contains("unknown phase `decend`") && err.contains("write `\"descend\"` instead"),
        "{err}"
    );
    let (line, _) = located(&err, "broken.ron");
    assert_eq!(line, line_of("ur5e_pick_place.ron", "(to: \"descend\","));
}

#[test]
fn a_phase_no_transition_leads_to_is_found_where_it_is_named() {
    // `descend` now skips `hold`, which nothing else enters.
    let err = check_broken_in(
        "ur5e_pick_place.ron",
        "unreachable",
        "(to: \"hold\",",
        "(to: \"lift\",",
    );
    assert!(
        err.contains("phase `hold` can never be entered")
            && err.contains("from the first phase, `approach`"),
        "{err}"
    );
    let (line, _) = located(&err, "broken.ron");
    assert_eq!(line, line_of("ur5e_pick_place.ron", "(name: \"hold\""));
}

#[test]
fn a_condition_on_an_unknown_task_names_the_closest() {
    let err = check_broken_in(
        "ur5e_pick_place.ron",
        "condition",
        "Converged(tasks: [\"tool\"]",
        "Converged(tasks: [\"tol\"]",
    );
    assert!(
        err.contains("unknown task `tol`") && err.contains("write `\"tool\"` instead"),
        "{err}"
    );
    let err = check_broken_in(
        "pr2_reach_and_carry.ron",
        "quantity",
        "Converged(tasks: [\"reach_left\", \"reach_right\"], tolerance: 0.002, hold: 0.2)",
        "Below(quantity: Residual(\"arms/reach_lef\"), value: 0.002)",
    );
    assert!(
        err.contains("unknown task `arms/reach_lef`")
            && err.contains("write `\"arms/reach_left\"` instead"),
        "{err}"
    );
}

#[test]
fn a_phase_switches_only_soft_tasks_and_sets_only_track_targets() {
    let err = check_broken_in(
        "pr2_reach_and_carry.ron",
        "hard",
        "tasks: [\"drive\", ",
        "tasks: [\"joint_limits\", \"drive\", ",
    );
    assert!(
        err.contains("phase `reach` switches or weighs `joint_limits`, a hard task")
            && err.contains("give the task a `weight`"),
        "{err}"
    );
    let err = check_broken_in(
        "pr2_reach_and_carry.ron",
        "target",
        "\"drive\": (relative_to",
        "\"admittance\": (relative_to",
    );
    assert!(err.contains("which is no `Track` task"), "{err}");
    let err = check_broken_in(
        "ur5e_pick_place.ron",
        "relative",
        "relative_to: \"part\"",
        "relative_to: \"prat\"",
    );
    assert!(
        err.contains("unknown body or frame `prat`") && err.contains("write `\"part\"` instead"),
        "{err}"
    );
    for (from, to, what) in [
        (
            "tolerance: 0.002, hold: 0.1",
            "tolerance: 0, hold: 0.1",
            "`tolerance` must be a finite number > 0",
        ),
        (
            "timeout: (after: 6)",
            "timeout: (after: -1)",
            "`timeout`'s `after` must be",
        ),
        (
            "(name: \"approach\", blend: 0,",
            "(name: \"approach\", blend: -1,",
            "`blend` must be",
        ),
        (
            "(name: \"descend\",",
            "(name: \"approach\",",
            "two phases are called `approach`",
        ),
    ] {
        let err = check_broken_in("ur5e_pick_place.ron", "numbers", from, to);
        assert!(err.contains(what), "{to}: {err}");
    }
}
