//! `summary.json`'s `motion` against the measures recomputed here from the
//! `qd/` columns of `timeseries.csv`, by their definitions.

use crate::{qpstack, scratch_dir, spec_path};
use std::collections::BTreeMap;

/// `ur5e_circle` run for `duration` s with the arm's velocity bounds at
/// `velocity_limits` (a fraction, or `None`) into a scratch folder `tag`:
/// the folder and what the run printed.
fn run_ur5e(tag: &str, duration: f64, velocity_limits: &str) -> (std::path::PathBuf, String) {
    let dir = scratch_dir(tag);
    let spec = spec_path("ur5e_circle");
    let out = qpstack(&[
        "run",
        spec.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--no-replay",
        "--set",
        &format!("scenario.duration={duration}"),
        "--set",
        &format!("stages.arm.velocity_limits={velocity_limits}"),
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    (dir, String::from_utf8(out.stdout).unwrap())
}

/// One joint's measures, recomputed.
#[derive(Debug, Default)]
struct Measured {
    max_acceleration: f64,
    max_acceleration_time: f64,
    reversals: u64,
    at_bound: usize,
}

#[test]
fn the_motion_measures_are_those_of_the_command_in_the_time_series() {
    // Velocity bounds at 5 % of the URDF's: some joints at them, some not.
    let fraction = 0.05;
    let (dir, printed) = run_ur5e("motion-ur5e", 1.0, &fraction.to_string());
    assert!(
        printed.contains("  motion: largest acceleration ")
            && printed.contains("% of ticks at a velocity bound"),
        "{printed}"
    );
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let t = header.iter().position(|c| *c == "t").unwrap();
    // The robot's joints: `qd/<joint>`, not a virtual chain's `qd/<chain>/<joint>`.
    let joints: Vec<(usize, &str)> = header
        .iter()
        .enumerate()
        .filter_map(|(i, c)| Some((i, c.strip_prefix("qd/")?)))
        .filter(|(_, name)| !name.contains('/'))
        .collect();
    assert_eq!(joints.len(), 6);
    let tree = qpstack_robots::by_name("ur5e").unwrap();
    let dt = 1.0 / 500.0;
    let mut measured: BTreeMap<&str, Measured> = BTreeMap::new();
    let mut any_at_bound = 0;
    let mut overall: Option<(f64, &str, f64)> = None;
    let mut start: Option<(f64, &str)> = None;
    for (k, row) in rows.iter().enumerate() {
        let mut any = false;
        for &(i, name) in &joints {
            let now = row[i];
            let before = if k == 0 { 0.0 } else { rows[k - 1][i] };
            let a = (now - before).abs() / dt;
            let m = measured.entry(name).or_default();
            if k == 0 {
                // The first command's jump from rest is the start, kept apart.
                if !matches!(start, Some((b, _)) if b >= a) {
                    start = Some((a, name));
                }
            } else {
                if k == 1 || a > m.max_acceleration {
                    (m.max_acceleration, m.max_acceleration_time) = (a, row[t]);
                }
                if !matches!(overall, Some((b, _, _)) if b >= a) {
                    overall = Some((a, name, row[t]));
                }
            }
            if now * before < 0.0 && (now - before).abs() > 0.1 {
                m.reversals += 1;
            }
            let joint = tree.variable_joint(tree.variable(name).unwrap());
            let bound = joint.spec.limits.velocity * fraction;
            if now.abs() >= (1.0 - 1e-3) * bound {
                m.at_bound += 1;
                any = true;
            }
        }
        any_at_bound += usize::from(any);
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let motion = &summary["motion"];
    let close = |json: &serde_json::Value, x: f64, what: &str| {
        let v = json.as_f64().unwrap_or_else(|| panic!("{what}: {json}"));
        assert!(
            (v - x).abs() <= 1e-9,
            "{what}: {v} in summary.json, {x} recomputed"
        );
    };
    let ticks = rows.len() as f64;
    assert_eq!(ticks, 500.0);
    let (a, joint, at) = overall.unwrap();
    close(&motion["max_acceleration"], a, "max_acceleration");
    assert_eq!(motion["max_acceleration_joint"], joint);
    close(
        &motion["max_acceleration_time"],
        at,
        "max_acceleration_time",
    );
    let (a, joint) = start.unwrap();
    close(&motion["start_acceleration"], a, "start_acceleration");
    assert_eq!(motion["start_acceleration_joint"], joint);
    let reversals: u64 = measured.values().map(|m| m.reversals).sum();
    assert_eq!(motion["reversals"].as_u64(), Some(reversals));
    let reversing = measured.values().filter(|m| m.reversals > 0).count() as u64;
    assert_eq!(motion["reversal_joints"].as_u64(), Some(reversing));
    close(
        &motion["at_velocity_bound"],
        any_at_bound as f64 / ticks,
        "at_velocity_bound",
    );
    let per_joint = motion["joints"].as_object().unwrap();
    assert_eq!(per_joint.len(), joints.len());
    let mut fractions = Vec::new();
    for (name, m) in &measured {
        let j = &per_joint[*name];
        close(&j["max_acceleration"], m.max_acceleration, name);
        close(&j["max_acceleration_time"], m.max_acceleration_time, name);
        assert_eq!(j["reversals"].as_u64(), Some(m.reversals), "{name}");
        let f = m.at_bound as f64 / ticks;
        close(&j["at_velocity_bound"], f, name);
        fractions.push(f);
    }
    // The run is a test of the fraction: some joints at their bounds, some not.
    assert!(fractions.contains(&0.0) && fractions.iter().any(|f| *f > 0.0));
}

#[test]
fn a_run_without_velocity_bounds_leaves_the_fraction_out() {
    let (dir, printed) = run_ur5e("motion-unbounded", 0.1, "None");
    assert!(
        printed.contains("reversals, no velocity bound"),
        "{printed}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let motion = &summary["motion"];
    assert!(motion["max_acceleration"].as_f64().unwrap().is_finite());
    assert!(motion.get("at_velocity_bound").is_none(), "{motion}");
    for (name, j) in motion["joints"].as_object().unwrap() {
        assert!(j.get("at_velocity_bound").is_none(), "{name}: {j}");
        assert!(j["reversals"].is_u64(), "{name}: {j}");
    }
}
