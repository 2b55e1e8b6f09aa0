//! No input crashes the program, no failure looks like success, no run
//! loses or mixes its outputs: exit codes, refused runs, output folders,
//! stopping early. Each test is the one that failed before its fix.

use crate::{failing, qpstack, scratch_dir, spec_path};
use qpstack_specs::load::load_spec;
use qpstack_specs::output::default_folder;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

fn args<'a>(head: &[&'a str], set: &'a [String]) -> Vec<&'a str> {
    let mut a = head.to_vec();
    for s in set {
        a.extend(["--set", s.as_str()]);
    }
    a
}

fn stderr(out: &crate::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_run_whose_ticks_all_failed_exits_3_and_says_so_in_one_line() {
    let (path, set) = failing();
    let dir = scratch_dir("all-failed");
    let d = dir.join("run");
    let out = qpstack(&args(&["run", &path, "--out", d.to_str().unwrap()], &set));
    assert!(out.code == ExitCode::from(3), "{}", stderr(&out));
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("failed ticks 20 of 20"), "{printed}");
    assert!(
        printed.contains(
            "first failure at t = 0.000 s: stage `arm`, level 0: dense: the QP is infeasible"
        ),
        "{printed}"
    );
    assert!(printed.contains("tick time: no tick solved"), "{printed}");
    assert!(!printed.contains(" 0 µs"), "{printed}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["failed_ticks"], 20);
    assert!(
        summary.get("tick_time_us").is_none(),
        "no tick timed, no times"
    );
    assert_eq!(summary["complete"], true);
}

#[test]
fn runs_of_no_tick_or_too_many_ticks_are_refused_by_check_and_run() {
    let spec = spec_path("ur5e_circle");
    let spec = spec.to_str().unwrap();
    for (set, what) in [
        ("scenario.rate=1e-300", "no tick at all"),
        (
            "scenario.duration=1e9",
            "more than the 10000000 a run may have",
        ),
        ("scenario.rate=0", "finite numbers > 0"),
    ] {
        for command in ["check", "run"] {
            let out = qpstack(&[command, spec, "--set", set]);
            assert!(out.code == ExitCode::FAILURE, "{command} {set}");
            let err = stderr(&out);
            assert!(err.contains(what), "{command} {set}: {err}");
        }
    }
    let out = qpstack(&["bench", spec, "--ticks", "0"]);
    assert!(out.code == ExitCode::from(2), "{}", stderr(&out));
}

#[test]
fn solve_qp_of_a_problem_without_variables_answers_with_every_backend() {
    let path = scratch_dir("empty-qp").join("empty.json");
    std::fs::write(&path, r#"{"P": [], "q": [], "A": [], "l": [], "u": []}"#).unwrap();
    for backend in qpstack_solvers::Backend::built() {
        let out = qpstack(&[
            "solve-qp",
            path.to_str().unwrap(),
            "--solver",
            backend.name(),
        ]);
        assert!(out.success, "{}: {}", backend.name(), stderr(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["x"].as_array().unwrap().len(), 0);
        assert_eq!(v["status"], "solved");
    }
}

#[test]
fn a_run_into_an_old_run_s_folder_leaves_nothing_of_the_old_one() {
    let dir = scratch_dir("stale").join("run");
    let (path, set) = failing();
    let out = qpstack(&args(&["run", &path, "--out", dir.to_str().unwrap()], &set));
    assert!(out.code == ExitCode::from(3));
    assert!(dir.join("failures/tick_0.json").exists());
    // The same spec without the failure, into the same folder.
    let out = qpstack(&[
        "run",
        &path,
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "scenario.duration=0.1",
    ]);
    assert!(out.success, "{}", stderr(&out));
    assert!(!dir.join("failures").exists(), "stale failures/ removed");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["failed_ticks"], 0);
    // No staging folder is left beside it.
    let parent = dir.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn an_unwritable_output_folder_is_found_before_the_run() {
    let file = scratch_dir("unwritable").join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let target = file.join("run");
    let spec = spec_path("ur5e_circle");
    let out = qpstack(&[
        "run",
        spec.to_str().unwrap(),
        "--out",
        target.to_str().unwrap(),
    ]);
    assert!(out.code == ExitCode::FAILURE);
    assert!(stderr(&out).contains("cannot write"), "{}", stderr(&out));
    // Refused before the simulation: it printed no summary.
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

/// `qpstack run ur5e_circle` for 0.1 s into `target`.
fn short_run(target: &std::path::Path) -> crate::Output {
    let spec = spec_path("ur5e_circle");
    qpstack(&[
        "run",
        spec.to_str().unwrap(),
        "--no-replay",
        "--set",
        "scenario.duration=0.1",
        "--out",
        target.to_str().unwrap(),
    ])
}

/// The names in `dir`, sorted.
fn names_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_run_replaces_only_nothing_an_empty_folder_or_a_folder_a_run_wrote() {
    use qpstack_specs::output::MARKER;
    let dir = scratch_dir("replace");
    // A file, a folder of the user's own files, a link, a FIFO: refused,
    // before the run, and left as they were.
    let file = dir.join("file");
    std::fs::write(&file, "mine").unwrap();
    let own = dir.join("own");
    std::fs::create_dir_all(&own).unwrap();
    std::fs::write(own.join("notes.txt"), "mine").unwrap();
    let link = dir.join("link");
    let fifo = dir.join("fifo");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&own, &link).unwrap();
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
    }
    for (target, what) in [
        (&file, "it is a file"),
        (&own, "it is a folder of other files"),
        (&link, "it is a symbolic link"),
        (&fifo, "it is a device or other special file"),
    ] {
        if cfg!(not(unix)) && (target == &link || target == &fifo) {
            continue;
        }
        let out = short_run(target);
        assert!(out.code == ExitCode::FAILURE, "{what}");
        let err = stderr(&out);
        assert!(
            err.contains(what) && err.contains("give another --out"),
            "{err}"
        );
        assert!(out.stdout.is_empty(), "{what}: refused before the run");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    assert_eq!(names_in(&own), ["notes.txt"]);
    assert_eq!(
        std::fs::read_to_string(own.join("notes.txt")).unwrap(),
        "mine"
    );
    // An empty folder is replaced; the run's folder is marked, so the next
    // run replaces it in turn; nothing else is left beside it.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    for _ in 0..2 {
        let out = short_run(&empty);
        assert!(out.success, "{}", stderr(&out));
        assert!(empty.join(MARKER).is_file() && empty.join("summary.json").is_file());
    }
    let mut expected = vec!["empty", "file", "own"];
    if cfg!(unix) {
        expected.extend(["fifo", "link"]);
    }
    expected.sort();
    assert_eq!(names_in(&dir), expected);
}

#[test]
fn two_runs_into_one_folder_at_once_cannot_mix_and_leave_nothing_behind() {
    use qpstack_specs::output::RunFolder;
    let dir = scratch_dir("concurrent");
    let target = dir.join("run");
    // A run holding the target: a second one is refused and names why.
    let holder = RunFolder::create(&target).unwrap();
    let out = short_run(&target);
    assert!(out.code == ExitCode::FAILURE);
    let err = stderr(&out);
    assert!(
        err.contains("another qpstack run is writing it now"),
        "{err}"
    );
    drop(holder);
    assert!(names_in(&dir).is_empty(), "{:?}", names_in(&dir));
    // Four at once: each one lands whole or is refused, and only the
    // target is left.
    let outcomes: Vec<crate::Output> = std::thread::scope(|s| {
        let runs: Vec<_> = (0..4).map(|_| s.spawn(|| short_run(&target))).collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    for out in &outcomes {
        assert!(
            out.success || stderr(out).contains("another qpstack run is writing it now"),
            "{}",
            stderr(out)
        );
    }
    assert!(outcomes.iter().any(|o| o.success));
    assert_eq!(names_in(&dir), ["run"]);
    let csv = std::fs::read_to_string(target.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 51, "one run's 50 rows and its header");
}

#[test]
fn compare_checks_every_spec_before_running_any() {
    let dir = scratch_dir("compare-bad");
    let bad = dir.join("bad.ron");
    let text = std::fs::read_to_string(spec_path("pr2_master_slave")).unwrap();
    std::fs::write(&bad, text.replacen("\"left\"", "\"lefft\"", 1)).unwrap();
    let out_dir = dir.join("out");
    let good = spec_path("pr2_vkc");
    let out = qpstack(&[
        "compare",
        good.to_str().unwrap(),
        bad.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.code == ExitCode::FAILURE);
    assert!(stderr(&out).contains("bad.ron"), "{}", stderr(&out));
    assert!(
        !out_dir.join("pr2_vkc").exists(),
        "nothing run before the check"
    );
}

#[test]
fn overridden_runs_get_their_own_default_folder() {
    let plain = default_folder("pr2_vkc", &[]);
    assert_eq!(plain, std::path::Path::new("out/pr2_vkc"));
    let a = default_folder("pr2_vkc", &["scenario.duration=5".into()]);
    let b = default_folder("pr2_vkc", &["--solver clarabel".into()]);
    assert_ne!(a, plain);
    assert_ne!(a, b);
    assert_eq!(
        a,
        default_folder("pr2_vkc", &["scenario.duration=5".into()])
    );
    assert!(a.to_str().unwrap().starts_with("out/pr2_vkc@"), "{a:?}");
    // The summary says what a run was made with.
    let loaded = load_spec(&spec_path("ur5e_circle"), &["scenario.duration=0.1".into()]).unwrap();
    let options = RunOptions {
        overrides: vec!["scenario.duration=0.1".into()],
        ..RunOptions::default()
    };
    let out = run(&loaded, &Registry::new(), &options).unwrap();
    assert_eq!(out.summary.overrides, ["scenario.duration=0.1"]);
}

#[test]
fn a_spec_name_that_is_no_folder_name_is_refused() {
    let text = std::fs::read_to_string(spec_path("ur5e_circle")).unwrap();
    for name in ["../../x", "/tmp/abs", "", ".hidden", "a b"] {
        let path = scratch_dir("names").join("named.ron");
        let renamed = text.replacen("name: \"ur5e_circle\"", &format!("name: \"{name}\""), 1);
        std::fs::write(&path, renamed).unwrap();
        let out = qpstack(&["check", path.to_str().unwrap()]);
        assert!(out.code == ExitCode::FAILURE, "{name:?}");
        let err = stderr(&out);
        assert!(
            err.contains("cannot be a folder name") && err.contains("named.ron:"),
            "{err}"
        );
    }
}

#[test]
fn a_stop_request_ends_the_run_and_what_ran_is_written_as_incomplete() {
    let loaded = load_spec(&spec_path("ur5e_circle"), &[]).unwrap();
    let stop = AtomicBool::new(true);
    let dir = scratch_dir("stopped").join("run");
    let options = RunOptions {
        out: Some(&dir),
        stop: Some(&stop),
        ..RunOptions::default()
    };
    let out = run(&loaded, &Registry::new(), &options).unwrap();
    assert!(!out.summary.complete);
    assert_eq!(out.summary.ticks, 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], false);
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1, "the header, and no tick");
}

#[test]
fn a_long_run_keeps_a_bounded_series_in_memory_and_every_tick_on_disk() {
    let dir = scratch_dir("long").join("run");
    let loaded = load_spec(
        &spec_path("ur5e_circle"),
        &["scenario.duration=100".into()], // 50 000 ticks at 500 Hz
    )
    .unwrap();
    let options = RunOptions {
        out: Some(&dir),
        ..RunOptions::default()
    };
    let out = run(&loaded, &Registry::new(), &options).unwrap();
    assert_eq!(out.summary.ticks, 50_000);
    assert!(out.series.rows.len() <= qpstack_specs::record::Timeseries::KEEP);
    assert_eq!(out.series.stride, 4);
    let t = out.series.column("t").unwrap();
    assert!((t[1] - t[0] - 4.0 * 0.002).abs() < 1e-12);
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 50_001);
}

#[test]
fn every_shipped_spec_records_each_column_once() {
    for name in crate::shipped() {
        let spec = crate::load(&name, &["scenario.duration=0.02".to_string()]);
        let out = run(&spec, &Registry::new(), &RunOptions::default()).unwrap();
        let columns = &out.series.columns;
        let unique: std::collections::BTreeSet<&String> = columns.iter().collect();
        assert_eq!(unique.len(), columns.len(), "{name}: {columns:?}");
        assert!(columns.len() > 10, "{name}");
    }
}

#[test]
fn a_tiny_acceleration_limit_is_solved_by_the_exact_backend() {
    // 1e-9 rad/s² once failed most ticks as "too ill-conditioned".
    let set = [
        "stages.arm.acceleration_limits.max=1e-9".to_string(),
        "scenario.duration=0.5".to_string(),
    ];
    let spec = crate::load("ur5e_box", &set);
    let out = run(&spec, &Registry::new(), &RunOptions::default()).unwrap();
    assert_eq!(
        out.summary.failed_ticks, 0,
        "{:?}",
        out.summary.first_failure
    );
    assert_eq!(out.summary.degraded_ticks, 0);
    // Held to the limit, to the backend's feasibility: 1.00008e-9 measured
    // (a velocity change of 2e-12 rad/s a tick).
    let largest = out.summary.motion.as_ref().map(|m| m.max_acceleration);
    assert!(
        largest.is_some_and(|a| a <= 1e-9 * (1.0 + 1e-3)),
        "{largest:?}"
    );
}

#[test]
fn compare_writes_into_no_folder_of_the_user_s() {
    let dir = scratch_dir("compare-own");
    std::fs::write(dir.join("comparison.json"), "mine").unwrap();
    let spec = spec_path("ur5e_circle");
    let compare = |into: &std::path::Path| {
        let (spec, into) = (spec.to_str().unwrap(), into.to_str().unwrap());
        qpstack(&[
            "compare",
            spec,
            "--out",
            into,
            "--set",
            "scenario.duration=0.1",
        ])
    };
    let out = compare(&dir);
    assert!(out.code == ExitCode::FAILURE);
    let err = stderr(&out);
    assert!(err.contains("it is a folder of other files"), "{err}");
    let kept = std::fs::read_to_string(dir.join("comparison.json")).unwrap();
    assert_eq!(kept, "mine");
    // A fresh folder is marked, so the next compare may write into it again.
    for _ in 0..2 {
        let out = compare(&dir.join("fresh"));
        assert!(out.success, "{}", stderr(&out));
    }
}
