//! Smooth motion (ARCHITECTURE.md, "Smooth motion"): every shipped spec, on
//! every built backend, and the PR2 paper specs at each amplitude of Fig. 4,
//! command motion a robot can execute — no reversal, no acceleration above
//! 50 rad/s² or the spec's own limits — and the backends follow one
//! trajectory. Each of these failed before the levels were damped (undamped,
//! `pr2_naive` reversed 15,004 times at 1,440 rad/s²; `--set
//! stages.<stage>.damping=0` brings that back).

use crate::{load, shared_run, shipped};
use qpstack_core::numeric::nan_max;
use qpstack_solvers::Backend;
use qpstack_specs::controller::Controller;
use qpstack_specs::load::LoadedSpec;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions, RunOutput};
use qpstack_specs::scenario::Scenario;
use std::collections::BTreeMap;

/// The largest acceleration allowed where a spec declares none (rad/s², m/s²).
const MAX_ACCELERATION: f64 = 50.0;

/// The acceleration limit a spec declares for each joint that has one.
fn declared_limits(loaded: &LoadedSpec) -> BTreeMap<String, f64> {
    let spec = &loaded.spec;
    let mut limits = BTreeMap::new();
    for stage in &spec.stages {
        let Some(a) = &stage.acceleration_limits else {
            continue;
        };
        for group in &stage.variables {
            for joint in spec.groups.get(group).into_iter().flatten() {
                if let Some(limit) = a.joints.get(joint).copied().or(a.max) {
                    limits.insert(joint.clone(), limit);
                }
            }
        }
    }
    limits
}

/// `x ≤ limit` to rounding; NaN is not.
fn at_most(x: f64, limit: f64) -> bool {
    matches!(
        x.partial_cmp(&(limit * (1.0 + 1e-9))),
        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
    )
}

/// What is wrong with a run's motion, if anything.
fn unsmooth(what: &str, loaded: &LoadedSpec, out: &RunOutput) -> Option<String> {
    let s = &out.summary;
    if s.failed_ticks > 0 {
        return Some(format!("{what}: {} failed ticks", s.failed_ticks));
    }
    let Some(m) = &s.motion else {
        return Some(format!("{what}: no motion measures"));
    };
    if m.reversals > 0 {
        return Some(format!("{what}: {} reversals", m.reversals));
    }
    let declared = declared_limits(loaded);
    // The first command's jump from rest is bounded only where the spec
    // declares acceleration limits (the start, reported apart).
    if let Some(limit) = declared.get(&m.start_acceleration_joint) {
        if !at_most(m.start_acceleration, *limit) {
            return Some(format!(
                "{what}: {} starts at {} (limit {limit})",
                m.start_acceleration_joint, m.start_acceleration
            ));
        }
    }
    for (joint, j) in &m.joints {
        let limit = declared.get(joint).copied().unwrap_or(MAX_ACCELERATION);
        if !at_most(j.max_acceleration, limit) {
            return Some(format!(
                "{what}: {joint} accelerates at {} (limit {limit}) at t = {} s",
                j.max_acceleration, j.max_acceleration_time
            ));
        }
    }
    None
}

fn run_with(loaded: &LoadedSpec, backend: Backend) -> RunOutput {
    let options = RunOptions {
        backend: Some(backend),
        ..RunOptions::default()
    };
    run(loaded, &Registry::new(), &options).unwrap()
}

#[test]
fn every_shipped_spec_commands_smooth_motion_on_every_built_backend() {
    let mut failures = Vec::new();
    for name in shipped() {
        let loaded = load(&name, &[]);
        for backend in Backend::built() {
            let out = if backend == Backend::Dense {
                // The spec's own runs, shared with the other tests, are dense.
                let out = shared_run(&name, None);
                assert_eq!(out.summary.solver, "dense", "{name}");
                unsmooth(&format!("{name} (dense)"), &loaded, &out)
            } else {
                let out = run_with(&loaded, backend);
                // docs/commands.md: OSQP degrades no tick of pr2_vkc, pr2_constraints
                // and pr2_master_slave, at most 5 % of the sequential
                // master-slave's, the naive method's and pr2_arms_squeeze's
                // (74 and 118 of 4000, 3 of 1600 measured); Clarabel none.
                let s = &out.summary;
                let allowed = match (backend, name.as_str()) {
                    (
                        Backend::Osqp,
                        "pr2_master_slave_sequential" | "pr2_naive" | "pr2_arms_squeeze",
                    ) => s.ticks / 20,
                    _ => 0,
                };
                if s.degraded_ticks > allowed {
                    failures.push(format!(
                        "{name} ({}): {} degraded ticks",
                        backend.name(),
                        s.degraded_ticks
                    ));
                }
                unsmooth(&format!("{name} ({})", backend.name()), &loaded, &out)
            };
            failures.extend(out);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn the_pr2_paper_specs_are_smooth_at_every_amplitude_of_fig4() {
    let mut failures = Vec::new();
    for name in [
        "pr2_vkc",
        "pr2_naive",
        "pr2_master_slave",
        "pr2_master_slave_sequential",
        "pr2_constraints",
    ] {
        for a in [1.0, 2.0, 3.0] {
            let out = shared_run(name, Some(a));
            let loaded = load(name, &[crate::amplitude(a)]);
            failures.extend(unsmooth(&format!("{name} at {a} N"), &loaded, &out));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn without_damping_the_naive_baseline_chatters_as_it_did() {
    // The negative control of the two tests above: exact levels bring the
    // period-2 cycle back (one second of it is enough).
    let set: Vec<String> = [
        "stages.left_chain.damping=0",
        "stages.right_chain.damping=0",
        "scenario.duration=4",
    ]
    .map(String::from)
    .to_vec();
    let loaded = load("pr2_naive", &set);
    let out = run(&loaded, &Registry::new(), &RunOptions::default()).unwrap();
    let m = out.summary.motion.as_ref().unwrap();
    assert!(m.reversals > 100, "{} reversals", m.reversals);
    assert!(m.max_acceleration > 1000.0, "{}", m.max_acceleration);
}

#[test]
fn the_backends_follow_one_trajectory_along_the_20_s_pr2_vkc_run() {
    let dense = shared_run("pr2_vkc", None);
    let loaded = load("pr2_vkc", &[]);
    let column = |out: &RunOutput, name: &str| out.series.column(name).unwrap();
    for backend in Backend::built().filter(|b| *b != Backend::Dense) {
        let other = run_with(&loaded, backend);
        assert_eq!(other.summary.failed_ticks, 0, "{}", backend.name());
        assert_eq!(other.summary.degraded_ticks, 0, "{}", backend.name());
        let (a, b) = (
            column(&dense, "dual_arm_manipulability"),
            column(&other, "dual_arm_manipulability"),
        );
        assert_eq!(a.len(), 4000);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs() / x.abs())
            .fold(0.0, nan_max);
        assert!(
            worst <= 1e-6,
            "{}: dual-arm manipulability {worst:e} relative",
            backend.name()
        );
        for speed in ["chi_dot_norm", "base_speed"] {
            let (a, b) = (column(&dense, speed), column(&other, speed));
            let worst = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, nan_max);
            assert!(worst <= 1e-6, "{}: {speed} {worst:e} apart", backend.name());
        }
    }
}

/// The smallest ratio of a level's Cholesky pivots, smallest to largest, over
/// the first `ticks` ticks of a spec's closed loop (0 where `P` is not
/// positive definite), and where it was.
fn worst_pivot_ratio(loaded: &LoadedSpec, ticks: usize) -> (f64, String) {
    let mut controller = Controller::from_spec(loaded, &Registry::new()).unwrap();
    let scenario = Scenario::new(loaded, "test").unwrap();
    let mut q = controller.initial_positions();
    let mut worst = (f64::INFINITY, String::new());
    for k in 0..ticks {
        let t = k as f64 * scenario.dt;
        let tick = controller
            .step(q.as_slice(), t, Some(&scenario.wrench.at(t)))
            .unwrap();
        for stage in controller.stack().stages() {
            for (level, qp) in stage.level_problems().enumerate() {
                let ratio = qp.p().clone().cholesky().map_or(0.0, |c| {
                    let d = c.l().diagonal();
                    d.min() / d.max()
                });
                assert!(!ratio.is_nan());
                if ratio < worst.0 {
                    worst = (
                        ratio,
                        format!("tick {k}, stage {}, level {level}", stage.name()),
                    );
                }
            }
        }
        q += tick.joint_velocities() * scenario.dt;
    }
    worst
}

#[test]
fn with_the_default_damping_every_level_of_every_shipped_spec_is_strictly_convex() {
    // The dense backend's plain path: P's Cholesky factor has pivots above
    // 1e-7 of the largest, so no level needs the proximal iterations a
    // semidefinite P took before the levels were damped.
    for name in shipped() {
        let (ratio, at) = worst_pivot_ratio(&load(&name, &[]), 200);
        assert!(ratio > 1e-7, "{name}, {at}: pivot ratio {ratio:e}");
    }
    // The negative control: undamped, the naive baseline's levels are
    // semidefinite (the arms' self-motion is flat).
    let exact = [
        "stages.left_chain.damping=0",
        "stages.right_chain.damping=0",
    ]
    .map(String::from);
    let (ratio, at) = worst_pivot_ratio(&load("pr2_naive", &exact), 200);
    assert!(
        ratio <= 1e-7,
        "undamped, the worst pivot ratio is {ratio:e} ({at})"
    );
}
