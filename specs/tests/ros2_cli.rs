//! `qpstack ros2` as a user starts it, without a robot: bad settings are
//! one clear error (exit 1), and without joint states the node sends only
//! the stop command until Ctrl-C, then exits 0 with its report.
#![cfg(unix)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SPEC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/ur5e_circle.ron");

fn qpstack(args: &[&str], domain: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_qpstack"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .output()
        .unwrap()
}

#[test]
fn bad_settings_are_one_clear_error() {
    let out = qpstack(
        &[
            "ros2",
            SPEC,
            "--command-joints",
            "shoulder_pan_joint,elbow_joint",
        ],
        "17",
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--command-joints must name every joint the spec drives; missing shoulder_lift_joint, wrist_1_joint"),
        "{err}"
    );
    let out = qpstack(&["ros2", SPEC], "many");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ROS_DOMAIN_ID is a number"));
    let out = qpstack(&["ros2", SPEC, "--joint-states", "/joint states"], "17");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not a ROS 2 topic name"));
    let out = qpstack(&["ros2", SPEC, "--clock", "gps"], "17");
    assert_eq!(out.status.code(), Some(2));
    let help = qpstack(&["ros2", "--help"], "17");
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--stale-ticks",
        "--clock",
        "--command-joints",
        "forward_velocity_controller",
    ] {
        assert!(help.contains(flag), "{flag} in {help}");
    }
}

#[test]
fn without_joint_states_only_the_stop_command_is_sent_and_ctrl_c_ends_it() {
    let dir = std::env::temp_dir().join(format!("qpstack-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("report.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_qpstack"))
        .args(["ros2", SPEC, "--report"])
        .arg(&report)
        .env("ROS_DOMAIN_ID", "211")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    std::thread::sleep(Duration::from_millis(700));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the node ended on its own"
    );
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    assert!(start.elapsed() < Duration::from_secs(10));
    assert_eq!(out.status.code(), Some(0));
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        log.contains("node /ur5e_circle on domain 211 at 500 Hz"),
        "{log}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let ticks = r["ticks"].as_u64().unwrap();
    assert!(ticks > 100, "{r}");
    assert_eq!(r["commands"], 0);
    // One stop command per tick, and two more on Ctrl-C.
    assert_eq!(r["stop_commands"].as_u64(), Some(ticks + 2));
    // No command was computed: no latency to report, and none is written as 0.
    assert!(r.get("latency_us").is_none(), "{r}");
    std::fs::remove_dir_all(&dir).unwrap();
}
