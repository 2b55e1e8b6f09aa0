//! `qpstack run`, `compare` and `check` as a user runs them: every shipped
//! spec runs and writes its time series, summary and plots.

use crate::{qpstack, scratch_dir, spec_path};

const SPECS: [&str; 5] = [
    "pr2_vkc",
    "pr2_master_slave",
    "pr2_master_slave_sequential",
    "pr2_naive",
    "pr2_constraints",
];

fn is_png(path: &std::path::Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG"))
}

#[test]
fn every_pr2_paper_spec_runs_and_writes_the_paper_s_outputs() {
    for name in SPECS {
        let dir = scratch_dir(&format!("run-{name}"));
        let spec = spec_path(name);
        let out = qpstack(&[
            "run",
            spec.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--set",
            "scenario.duration=0.5",
        ]);
        assert!(
            out.success,
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let printed = String::from_utf8(out.stdout).unwrap();
        assert!(
            printed.contains("100 ticks at 200 Hz") && printed.contains("timeseries.csv"),
            "{printed}"
        );
        let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        for column in [
            "t",
            "manipulability_left",
            "manipulability_right",
            "dual_arm_manipulability",
            "dual_arm_manipulability_translational",
            "j1_qdot1_spatial",
            "j2_qdot2_origin",
            "closed_loop_translation_error",
            "joint_limit_margin",
            "tick_us",
            "q/base_x",
            "qd/l_elbow_flex_joint",
        ] {
            assert!(header.contains(&column), "{name}: column {column}");
        }
        // The disagreement of two base commands exists where two stages command the base.
        assert_eq!(
            header.contains(&"base_disagreement"),
            name == "pr2_naive",
            "{name}"
        );
        // With one base command there is nothing to disagree: no key, not a 0.
        let summary_text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        assert_eq!(
            summary_text.contains("\"base_command_disagreement\""),
            name == "pr2_naive",
            "{name}"
        );
        assert!(
            header.iter().any(|c| c.ends_with("/score"))
                && header.iter().any(|c| c.ends_with("/solve_us"))
        );
        assert_eq!(
            csv.lines().count(),
            101,
            "{name}: a header and one row per tick"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        for key in [
            "spec",
            "solver",
            "ticks",
            "dt",
            "dual_arm_manipulability",
            "dual_arm_manipulability_translational",
            "manipulability",
            "closed_loop_error",
            "constraints",
            "joint_limit_violations",
            "tick_time_us",
            "motion",
        ] {
            assert!(summary.get(key).is_some(), "{name}: summary.{key}");
        }
        assert_eq!(summary["spec"], name);
        assert_eq!(summary["ticks"], 100);
        for stat in ["mean", "std", "min", "max"] {
            assert!(
                summary["manipulability"]["left"][stat].is_number()
                    && summary["dual_arm_manipulability"][stat].is_number()
            );
        }
        for p in ["p50", "p99", "max"] {
            assert!(summary["tick_time_us"][p].as_f64().unwrap() > 0.0);
        }
        let constraints = summary["constraints"].as_object().unwrap();
        assert!(!constraints.is_empty());
        for c in constraints.values() {
            assert!(c["final_value"].is_number() && c["satisfied_at_end"].is_boolean());
            // A soft task has a score, a hard one none (not a 0).
            let hard = c["final_score"].is_null();
            assert!(hard || c["final_score"].is_number(), "{c}");
        }
        assert!(constraints.values().any(|c| c["final_score"].is_number()));
        if name == "pr2_vkc" {
            // Its joint limits are hard.
            assert!(constraints["joint_limits"]["final_score"].is_null());
        }
        for fig in [
            "tasks",
            "joints",
            "fig3_velocity_norms",
            "fig4_manipulability",
            "fig5_constraints",
        ] {
            assert!(is_png(&dir.join(format!("{fig}.png"))), "{name}: {fig}.png");
            let svg = std::fs::read_to_string(dir.join(format!("{fig}.svg"))).unwrap();
            assert!(
                svg.contains("<svg") && svg.contains("<text"),
                "{name}: {fig}.svg has text"
            );
        }
        // The joint figure's legend names every joint with a velocity limit:
        // the arms' (`*_joint`), not the base's (it has none) nor the
        // virtual chains' (`vkc/x`, …).
        let joints = std::fs::read_to_string(dir.join("joints.svg")).unwrap();
        let legend: Vec<&str> = joints.lines().map(str::trim).collect();
        for joint in header.iter().filter_map(|c| c.strip_prefix("qd/")) {
            assert_eq!(
                legend.contains(&joint),
                joint.ends_with("_joint"),
                "{name}: joint {joint} in joints.svg"
            );
        }
        assert!(
            !dir.join("summary.tmp").exists(),
            "no half-written summary is left"
        );
    }
}

#[test]
fn compare_writes_a_table_json_and_overlay_plots() {
    let dir = scratch_dir("compare");
    let (a, b) = (spec_path("pr2_vkc"), spec_path("pr2_master_slave"));
    let out = qpstack(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "scenario.duration=0.25",
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("comparison.json")).unwrap())
            .unwrap();
    for name in ["pr2_vkc", "pr2_master_slave"] {
        assert_eq!(json["specs"][name]["ticks"], 50, "{name}");
        // The motion measures side by side, each as in the spec's summary.
        let motion = &json["motion"][name];
        let own = &json["specs"][name]["motion"];
        for key in ["max_acceleration", "reversals", "at_velocity_bound"] {
            assert!(
                motion[key].is_number() && motion[key] == own[key],
                "{name}: {key}"
            );
        }
        assert!(motion.get("joints").is_none(), "{name}");
    }
    let table = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(table.contains("| pr2_vkc |") && table.contains("| pr2_master_slave |"));
    assert!(
        table.contains("| largest acceleration (joint) | reversals | ticks at a velocity bound |"),
        "{table}"
    );
    assert!(is_png(&dir.join("comparison_dual_arm_manipulability.png")));
    assert!(is_png(&dir.join("comparison_manipulability.png")));
    // The overlay any specs get, the specs as its legend.
    assert!(is_png(&dir.join("comparison_tasks.png")));
    let svg = std::fs::read_to_string(dir.join("comparison_tasks.svg")).unwrap();
    assert!(
        svg.contains("pr2_vkc") && svg.contains("residual"),
        "legend and panels"
    );
}

#[test]
fn compare_runs_every_spec_on_the_first_spec_s_scenario() {
    use qpstack_specs::registry::Registry;
    use qpstack_specs::runner::{run, RunOptions};
    // Fig. 5's input (forces along y, z and a torque about x) is not pr2_vkc's.
    let dir = scratch_dir("compare-scenario");
    let set = ["scenario.duration=0.5".to_string()];
    let (first, second) = (spec_path("pr2_constraints"), spec_path("pr2_vkc"));
    let out = qpstack(&[
        "compare",
        first.to_str().unwrap(),
        second.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--set",
        &set[0],
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("comparison.json")).unwrap())
            .unwrap();
    assert_eq!(json["scenario_from"], first.display().to_string());
    let compared = &json["specs"]["pr2_vkc"];
    // The same spec run by the library on each scenario.
    let summary_on = |scenario_of: &str| {
        let mut spec = crate::load("pr2_vkc", &set);
        spec.spec.scenario = crate::load(scenario_of, &set).spec.scenario;
        let summary = run(&spec, &Registry::new(), &RunOptions::default())
            .unwrap()
            .summary;
        serde_json::to_value(summary).unwrap()
    };
    let (on_first, on_own) = (summary_on("pr2_constraints"), summary_on("pr2_vkc"));
    for key in ["closed_loop_error", "dual_arm_manipulability", "motion"] {
        assert!(compared[key].is_object(), "{key}");
        assert_eq!(
            compared[key], on_first[key],
            "{key} is the first scenario's"
        );
        assert_ne!(
            compared[key], on_own[key],
            "{key} differs on its own scenario"
        );
    }
}

#[test]
fn a_run_that_cannot_start_fails_with_a_message_and_writes_nothing() {
    let dir = scratch_dir("run-bad");
    let spec = spec_path("pr2_vkc");
    for (args, message) in [
        (
            vec!["--solver", "gurobi"],
            "no solver backend named `gurobi`",
        ),
        (
            vec!["--set", "scenario.duration=-1"],
            "`rate` and `duration` must be finite numbers > 0",
        ),
    ] {
        let mut argv = vec![
            "run",
            spec.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ];
        argv.extend(args);
        let out = qpstack(&argv);
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(!out.success && err.contains(message), "{err}");
        assert!(!dir.join("summary.json").exists());
    }
    let missing = qpstack(&["run", "no/such/spec.ron"]);
    assert!(
        !missing.success
            && String::from_utf8(missing.stderr)
                .unwrap()
                .contains("cannot read the spec")
    );
}

#[test]
fn wrench_inputs_add_up_and_a_measured_csv_is_interpolated() {
    let dir = scratch_dir("wrench-csv");
    std::fs::write(
        dir.join("h.csv"),
        "t,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,0\n1,2,0,0,0,0,-1\n2,2,4,0,0,0,-1\n",
    )
    .unwrap();
    let spec = std::fs::read_to_string(spec_path("pr2_vkc")).unwrap();
    let start = spec.find("wrench: [").unwrap();
    let close = "\n        ],";
    let end = start + spec[start..].find(close).unwrap() + close.len();
    let inputs = "wrench: [Csv(\"h.csv\"), Step(at: 1.5, value: [0, 0, 1, 0, 0, 0]), Ramp(start: 0, end: 2, value: [0, 0, 0, 0, 2, 0])],";
    let path = dir.join("csv.ron");
    std::fs::write(&path, format!("{}{inputs}{}", &spec[..start], &spec[end..])).unwrap();
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    let h = qpstack_specs::scenario::Scenario::new(&loaded, "test")
        .unwrap()
        .wrench;
    let at = |t: f64| h.at(t);
    assert_eq!(at(0.5)[0], 1.0, "halfway between the first two rows");
    assert_eq!(at(0.5)[5], -0.5);
    assert_eq!(at(1.75)[1], 3.0);
    assert_eq!(at(1.75)[2], 1.0, "the step is on");
    assert_eq!(at(1.0)[4], 1.0, "the ramp is halfway");
    assert_eq!(at(9.0)[1], 4.0, "the last row is held");
    assert_eq!(at(9.0)[4], 2.0);
    // A CSV with the wrong header is refused with the reason.
    std::fs::write(dir.join("h.csv"), "time,fx\n0,1\n").unwrap();
    let loaded = qpstack_specs::load::load_spec(&path, &[]).unwrap();
    let err = qpstack_specs::scenario::Scenario::new(&loaded, "run")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("the header must be `t,fx,fy,fz,tx,ty,tz`"),
        "{err}"
    );
}

/// The `qd/` columns and the rows of a run's timeseries.csv.
fn commands(dir: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect::<Vec<_>>());
    let head = lines.next().unwrap();
    (head, lines.collect())
}

#[test]
fn run_states_feeds_another_run_s_measured_states_and_gives_its_commands() {
    let dir = scratch_dir("states");
    let spec = spec_path("pr2_vkc");
    let spec = spec.to_str().unwrap();
    let (closed, replayed) = (dir.join("closed"), dir.join("replayed"));
    let short = "scenario.duration=0.5";
    let out = qpstack(&[
        "run",
        spec,
        "--set",
        short,
        "--out",
        closed.to_str().unwrap(),
        "--no-replay",
    ]);
    assert!(out.success);
    // The same spec, fed the closed loop's states.
    let states = closed.join("timeseries.csv");
    let args = [
        "run",
        spec,
        "--set",
        short,
        "--states",
        states.to_str().unwrap(),
        "--out",
        replayed.to_str().unwrap(),
        "--no-replay",
    ];
    assert!(qpstack(&args).success);
    let ((head, a), (head_b, b)) = (commands(&closed), commands(&replayed));
    assert_eq!((head.clone(), a.len()), (head_b, b.len()));
    // The same build at the same states: every `q/` and `qd/` cell to the bit.
    for (i, h) in head.iter().enumerate() {
        if h.starts_with("q/") || h.starts_with("qd/") {
            assert!(a.iter().zip(&b).all(|(x, y)| x[i] == y[i]), "{h}");
        }
    }
    let summary = std::fs::read_to_string(replayed.join("summary.json")).unwrap();
    assert!(
        summary.contains("--states "),
        "the summary says what was replayed"
    );
    // A states file of another robot lacks its joints: a clear error, nothing written.
    let other = dir.join("other");
    let circle = spec_path("ur5e_circle");
    let out = qpstack(&[
        "run",
        circle.to_str().unwrap(),
        "--states",
        states.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        !out.success && err.contains("no column `q/shoulder_pan_joint`"),
        "{err}"
    );
    assert!(!other.exists());
    // A cell that is no number names its line.
    let text = std::fs::read_to_string(&states).unwrap();
    let broken = dir.join("broken.csv");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let q = lines[0].split(',').position(|h| h == "q/base_x").unwrap();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    cells[q] = "NaN".into();
    lines[3] = cells.join(",");
    std::fs::write(&broken, lines.join("\n")).unwrap();
    let out = qpstack(&[
        "run",
        spec,
        "--states",
        broken.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("line 4: `q/base_x` is not a finite number"),
        "{err}"
    );
}

#[test]
fn the_help_describes_the_program_to_its_user() {
    let out = qpstack(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.success, "{text}");
    for words in [
        "robot motion",
        "qpstack run SPEC",
        "specs/README.md",
        "run ",
        "check ",
        "bench ",
    ] {
        assert!(text.contains(words), "--help lacks `{words}`:\n{text}");
    }
    // Not the crate's description.
    assert!(!text.contains("the scenario runner and the qpstack command-line program"));
}
