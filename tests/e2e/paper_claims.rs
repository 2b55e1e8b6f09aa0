//! The paper's claims (Sec. V), checked on the shipped specs where they
//! hold; `specs/REPRODUCTION.md` reports the rest with the numbers.

use crate::{load, shared_run};
use nalgebra::DVector;
use qpstack_core::numeric::nan_max;
use qpstack_core::numeric::NanAmax;
use qpstack_core::Frame;
use qpstack_specs::controller::Controller;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions, Timeseries};
use qpstack_specs::scenario::Scenario;

fn col(s: &Timeseries, name: &str) -> Vec<f64> {
    s.column(name).unwrap_or_else(|| panic!("no column {name}"))
}

fn after(s: &Timeseries, name: &str, t0: f64) -> Vec<f64> {
    col(s, "t")
        .into_iter()
        .zip(col(s, name))
        .filter(|(t, _)| *t >= t0)
        .map(|(_, v)| v)
        .collect()
}

#[test]
fn fig5_both_constraints_start_violated_then_hold_and_the_obstacle_slack_vanishes() {
    let out = shared_run("pr2_constraints", None);
    let s = &out.series;
    let (radius, z_max) = (0.6, 0.47);
    let distance = "base_vkc/obstacle/distance";
    assert!(
        col(s, distance)[0] < radius - 0.05,
        "the base starts inside the keep-out"
    );
    assert!(col(s, "height_left")[0] > z_max + 0.02 && col(s, "height_right")[0] > z_max + 0.02);
    // The recorded distance is the task's own value: check it against the
    // geometry. The keep-out is planar (the spec's default): base_link is at
    // (base_x, base_y) in the floor plane, the obstacle at (−0.5, 0).
    let (x, y) = (col(s, "q/base_x"), col(s, "q/base_y"));
    for (i, d) in col(s, distance).into_iter().enumerate() {
        let geometric = (x[i] + 0.5).hypot(y[i]);
        assert!(
            (d - geometric).abs() < 1e-12,
            "row {i}: recorded distance {d}, geometry {geometric}"
        );
    }
    for d in after(s, distance, 5.0) {
        assert!(d >= radius - 1e-3, "distance {d} from t = 5 s on");
    }
    for side in ["height_left", "height_right"] {
        for z in after(s, side, 5.0) {
            assert!(z <= z_max + 1e-3, "{side} {z} from t = 5 s on");
        }
    }
    // The slack ν = score / w (w = 1e3): zero up to the solver's tolerance
    // once the base is out, even while the input pushes it at the boundary.
    let late_obstacle = after(s, "base_vkc/obstacle/score", 5.0);
    assert!(
        late_obstacle.iter().all(|v| v / 1e3 < 1e-6),
        "obstacle slack goes to zero"
    );
    assert!(
        col(s, "arms/height_left/score")[0] > 1.0,
        "the height slack starts large"
    );
    assert_eq!(out.summary.failed_ticks, 0);
}

#[test]
fn vkc_and_one_qp_master_slave_keep_the_grasp_closed_and_no_run_leaves_the_soft_limits() {
    // REPRODUCTION.md's bounds, at every amplitude: (m, rad).
    for (name, (metres, radians)) in [
        ("pr2_vkc", (5e-4, 7.5e-4)),
        ("pr2_master_slave", (1.5e-4, 4.5e-4)),
    ] {
        for a in [1.0, 2.0, 3.0] {
            let s = &shared_run(name, Some(a)).summary;
            let e = s.closed_loop_error.unwrap();
            assert!(
                e.translation_max < metres,
                "{name} at {a} N: {} m",
                e.translation_max
            );
            assert!(
                e.rotation_max < radians,
                "{name} at {a} N: {} rad",
                e.rotation_max
            );
            assert_eq!(s.failed_ticks, 0, "{name} at {a} N");
        }
    }
    for name in [
        "pr2_vkc",
        "pr2_master_slave",
        "pr2_master_slave_sequential",
        "pr2_naive",
    ] {
        for a in [1.0, 2.0, 3.0] {
            let s = &shared_run(name, Some(a)).summary;
            // A controller that fails every tick sends zero and never leaves them.
            assert_eq!(s.failed_ticks, 0, "{name} at {a} N");
            assert_eq!(s.joint_limit_violations, 0, "{name} at {a} N");
        }
    }
    assert_eq!(
        shared_run("pr2_constraints", None)
            .summary
            .joint_limit_violations,
        0
    );
}

#[test]
fn the_slave_arm_cannot_always_follow_so_the_loop_opens() {
    // REPRODUCTION.md: the sequential master-slave and the naive method let
    // the master pull the table where the slave arm reaches a joint-limit
    // damper; their closed loop opens by 2.5 cm at 2 N and 11 cm at 3 N
    // (to 20 %), while VKC's and the one-QP master-slave's stay below 1 mm
    // (the grasp test).
    for name in ["pr2_master_slave_sequential", "pr2_naive"] {
        for (a, claimed) in [(2.0, 0.025), (3.0, 0.11)] {
            let e = shared_run(name, Some(a)).summary.closed_loop_error.unwrap();
            assert!(
                (e.translation_max / claimed - 1.0).abs() < 0.2,
                "{name} at {a} N: the loop opens by {} m",
                e.translation_max
            );
        }
    }
}

#[test]
fn the_naive_base_commands_disagree_when_the_table_turns_and_vkc_has_one() {
    // REPRODUCTION.md's means, to 5 %: 1.7e-4 at 1 N, 4.4e-3 at 2 N, 2.1e-2 at 3 N.
    for (a, claimed) in [(1.0, 1.7e-4), (2.0, 4.4e-3), (3.0, 2.1e-2)] {
        let naive = shared_run("pr2_naive", Some(a));
        let mean = naive.summary.base_command_disagreement.unwrap().mean;
        assert!(
            (mean / claimed - 1.0).abs() < 0.05,
            "at {a} N: {mean:e} (claimed {claimed:e})"
        );
        // VKC solves the base in one stage: there is nothing to disagree,
        // so no measure (not a 0 written by construction).
        let vkc = shared_run("pr2_vkc", Some(a));
        assert!(vkc.summary.base_command_disagreement.is_none());
        assert!(vkc.series.column("base_disagreement").is_none());
    }
}

#[test]
fn vkc_translational_dual_arm_manipulability_varies_less_than_sequential_master_slave() {
    // REPRODUCTION.md: "at every amplitude".
    for a in [1.0, 2.0, 3.0] {
        let vkc = shared_run("pr2_vkc", Some(a))
            .summary
            .dual_arm_manipulability_translational
            .unwrap();
        let seq = shared_run("pr2_master_slave_sequential", Some(a))
            .summary
            .dual_arm_manipulability_translational
            .unwrap();
        assert!(
            vkc.std < seq.std,
            "at {a} N: VKC std {} vs sequential {}",
            vkc.std,
            seq.std
        );
    }
}

#[test]
fn fig3_the_two_velocity_norms_differ_by_convention_not_by_method() {
    // REPRODUCTION.md's Fig. 3 row, for every method at every amplitude of
    // Fig. 4: with Murray's spatial twists (rigid-body consistent) a closed
    // grasp gives ‖J₁q̇₁‖ = ‖J₂q̇₂‖ (to 4e-4 of the speed for the one-QP
    // master-slave, 0.4 % for VKC); each gripper origin's own velocity
    // differs by ω × r (5–10 % of the speed); the sequential master-slave
    // and the naive method add a real gap (2–3 % at 2 N).
    for a in [1.0, 2.0, 3.0] {
        for name in [
            "pr2_vkc",
            "pr2_master_slave",
            "pr2_master_slave_sequential",
            "pr2_naive",
        ] {
            let s = &shared_run(name, Some(a)).series;
            let mean_gap = |a: &str, b: &str| {
                let (x, y) = (col(s, a), col(s, b));
                x.iter().zip(&y).map(|(p, q)| (p - q).abs()).sum::<f64>() / x.len() as f64
            };
            let speed = col(s, "j1_qdot1_spatial").iter().sum::<f64>() / s.rows.len() as f64;
            let spatial = mean_gap("j1_qdot1_spatial", "j2_qdot2_spatial") / speed;
            let origin = mean_gap("j1_qdot1_origin", "j2_qdot2_origin") / speed;
            let what = format!("{name} at {a} N: spatial gap {spatial:e}, origin gap {origin:e}");
            assert!((0.05..=0.10).contains(&origin), "{what}");
            match name {
                "pr2_master_slave" => assert!(spatial < 4e-4, "{what}"),
                "pr2_vkc" => assert!(spatial < 4e-3, "{what}"),
                _ if a == 2.0 => assert!((0.02..=0.03).contains(&spatial), "{what}"),
                _ => assert!(spatial.is_finite(), "{what}"),
            }
        }
    }
}

#[test]
fn coordination_8_both_grippers_follow_the_vkc_velocity_to_the_solver_tolerance() {
    // Exact levels: (8) holds to the accuracy rule; the rows hold to 1e-7,
    // the angular rows carry E ≈ ½I.
    let exact = coordination_mismatch(&["stages.arms.damping=0".into()]);
    assert!(
        exact < 1e-6,
        "exact: largest |J_i q̇_i − J_tv χ̇| = {exact:e}"
    );
    // Damped (the default, λ = 0.01 for the coordinations, the level's
    // lightest tasks): what the damping leaves along the arms' weakest
    // directions, 1.1e-4 over these 300 ticks; the gains close it at the
    // position level (the closed-loop error of REPRODUCTION.md).
    let damped = coordination_mismatch(&[]);
    assert!(
        damped < 2e-4,
        "damped: largest |J_i q̇_i − J_tv χ̇| = {damped:e}"
    );
    assert!(damped > exact, "the damping is what moves it");
}

/// The largest `|J_i q̇_i − J_tv χ̇|` over 300 ticks of `pr2_vkc` at the
/// velocity level exactly as (8): no drift correction in stage 2.
fn coordination_mismatch(extra: &[String]) -> f64 {
    let mut overrides: Vec<String> = [
        "closed_loop_orientation",
        "closed_loop_translation",
        "coordination_left",
        "coordination_right",
    ]
    .iter()
    .map(|t| format!("stages.arms.tasks.{t}.gain=0"))
    .collect();
    overrides.extend(extra.iter().cloned());
    let spec = load("pr2_vkc", &overrides);
    let mut controller = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let wrench = Scenario::new(&spec, "test").unwrap().wrench;
    let (vkc, g) = controller.followed()[0];
    let carried = qpstack_tasks::carried_midpoints(controller.world(), g.e1, g.e2);
    let mut q = controller.initial_positions();
    let dt = 0.005;
    let mut worst: f64 = 0.0;
    for k in 0..300 {
        let t = k as f64 * dt;
        let tick = controller
            .step(q.as_slice(), t, Some(&wrench.at(t)))
            .unwrap();
        let v: &DVector<f64> = &tick.stack.velocities;
        let w = controller.world();
        let tip = w
            .jacobian(&Frame::VirtualTip { chain: vkc }, g.reference)
            .unwrap()
            * v;
        assert!(tip.norm() > 1e-4 || k == 0, "the VKC moves");
        for f in &carried {
            let gripper = w.jacobian(f, g.reference).unwrap() * v;
            worst = nan_max(worst, (gripper - tip).nan_amax());
        }
        q += tick.joint_velocities() * dt;
    }
    worst
}

#[test]
fn tracking_a_moving_target_lags_less_with_the_feed_forward() {
    let spec = format!(
        "{}/specs/track_moving_target.ron",
        env!("CARGO_MANIFEST_DIR")
    );
    let lag = |feed_forward: bool| {
        let set = vec![format!(
            "stages.arm.tasks.track.feed_forward={feed_forward}"
        )];
        let loaded = qpstack_specs::load::load_spec(spec.as_ref(), &set).unwrap();
        let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
        // A failed tick records NaN and sends zero: none may hide in the lag.
        assert_eq!(out.summary.failed_ticks, 0, "feed-forward {feed_forward}");
        let errors = after(&out.series, "arm/track/value", 1.0);
        errors.iter().copied().fold(0.0, nan_max)
    };
    let (with, without) = (lag(true), lag(false));
    // Without it the lag is v/k = 0.05 / 2 m; with it, only the integration error.
    assert!(without > 0.02, "without feed-forward: {without}");
    assert!(
        with < 0.1 * without,
        "with feed-forward {with} vs without {without}"
    );
}

/// `printed` (as REPRODUCTION.md's tables print it: `4.9627e-3`, `0.0329`)
/// matches `value` to one unit of its last printed digit.
fn matches_printed(printed: &str, value: f64) -> bool {
    let (mantissa, exponent) = printed.split_once('e').unwrap_or((printed, "0"));
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len());
    let unit = 10f64.powi(exponent.parse::<i32>().unwrap() - decimals as i32);
    let p: f64 = printed.parse().unwrap();
    (p - value).abs() <= unit * (1.0 + 1e-9)
}

#[test]
fn reproduction_md_s_tables_are_the_runs_numbers() {
    // Every number of REPRODUCTION.md's first table at each amplitude (but
    // the tick time) against the same run's summary: the table is what
    // `scripts/reproduce` printed, and a change that moves a number must
    // regenerate it.
    let text = std::fs::read_to_string(format!(
        "{}/../specs/REPRODUCTION.md",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let mut checked = 0;
    for (a, section) in [(1.0, "#### 1 N"), (2.0, "#### 2 N"), (3.0, "#### 3 N")] {
        let start = text.find(section).unwrap();
        for line in text[start..].lines().skip(4).take(4) {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            let s = &shared_run(cells[0], Some(a)).summary;
            let what = format!("{} at {a} N", cells[0]);
            let (d6, d3) = (
                s.dual_arm_manipulability.unwrap(),
                s.dual_arm_manipulability_translational.unwrap(),
            );
            let arms = s.manipulability.as_ref().unwrap();
            let closed = s.closed_loop_error.unwrap();
            let motion = s.motion.as_ref().unwrap();
            let (m, rad) = cells[7].split_once(", ").unwrap();
            for (cell, value) in [
                (cells[1], d6.mean),
                (cells[2], d6.std),
                (cells[3], d3.mean),
                (cells[4], d3.std),
                (cells[5], arms.left.mean),
                (cells[6], arms.right.mean),
                (m, closed.translation_max),
                (rad, closed.rotation_max),
            ] {
                assert!(
                    matches_printed(cell, value),
                    "{what}: {cell} printed, {value:e} run"
                );
            }
            match s.base_command_disagreement {
                Some(d) => assert!(matches_printed(cells[8], d.mean), "{what}: {}", cells[8]),
                None => assert_eq!(cells[8], "—", "{what}"),
            }
            let (accel, joint) = cells[9].split_once(" (").unwrap();
            assert!(
                matches_printed(accel, motion.max_acceleration),
                "{what}: {accel}"
            );
            assert_eq!(
                joint.trim_end_matches(')'),
                motion.max_acceleration_joint,
                "{what}"
            );
            assert_eq!(cells[10], motion.reversals.to_string(), "{what}");
            assert_eq!(cells[12], s.joint_limit_violations.to_string(), "{what}");
            assert_eq!(cells[13], s.failed_ticks.to_string(), "{what}");
            checked += 1;
        }
    }
    assert_eq!(checked, 12);
}
