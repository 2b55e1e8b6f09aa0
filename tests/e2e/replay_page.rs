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
