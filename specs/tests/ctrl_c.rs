//! The binary's Ctrl-C (docs/commands.md): SIGINT stops `qpstack run` at
//! the end of a tick, writes what ran with `"complete": false` and exits
//! 130.
#![cfg(unix)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Whether `parent` holds the staging folder (`.NAME.partial-PID`) of a run
/// into `name`: the runner makes it once the handler is installed.
fn staging_exists(parent: &Path, name: &str) -> bool {
    std::fs::read_dir(parent).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!(".{name}.partial-"))
        })
    })
}

#[test]
fn sigint_stops_a_run_writes_what_ran_and_exits_130() {
    let parent = std::env::temp_dir().join(format!("qpstack-ctrl-c-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&parent);
    std::fs::create_dir_all(&parent).unwrap();
    let dir = parent.join("run");
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/ur5e_circle.ron");
    // 10⁶ ticks: far longer than the wait for the staging folder below.
    let mut child = Command::new(env!("CARGO_BIN_EXE_qpstack"))
        .args([
            "run",
            spec,
            "--no-replay",
            "--set",
            "scenario.duration=2000",
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !staging_exists(&parent, "run") {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run never started"
        );
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let it run a few hundred ticks first.
    std::thread::sleep(Duration::from_millis(300));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], false);
    let ticks = summary["ticks"].as_u64().unwrap();
    assert!(ticks > 0 && ticks < 1_000_000, "{ticks} ticks ran");
    // Every tick that ran is in the time series, one row each.
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64,
        ticks + 1,
        "header and one row a tick"
    );
    assert!(
        !staging_exists(&parent, "run"),
        "the staging folder was moved into place"
    );
    let _ = std::fs::remove_dir_all(&parent);
}
