//! Heap allocations counted per thread (the `allocation-counter` allocator,
//! linked into this test binary only): the kinematics update and a
//! steady-state tick of every shipped spec (dense backend,
//! `Controller::step_into`) and the motion meter's tick allocate nothing.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use qpstack_core::jacobian::{JacobianKind, JointGroup};
use qpstack_core::numeric::NanAmax;
use qpstack_specs::controller::Controller;
use qpstack_specs::load::load_spec;
use qpstack_specs::registry::Registry;
use qpstack_specs::scenario::Scenario;

fn controller() -> (Controller, qpstack_specs::scenario::WrenchInput) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/pr2_vkc.ron");
    let spec = load_spec(path.as_ref(), &[]).unwrap();
    (
        Controller::from_spec(&spec, &Registry::new()).unwrap(),
        Scenario::new(&spec, "test").unwrap().wrench,
    )
}

#[test]
fn the_kinematics_update_and_a_gripper_jacobian_allocate_nothing() {
    let (c, _) = controller();
    let mut state = c.world().state.clone();
    let tree = state.tree().clone();
    let all = JointGroup::all(&tree);
    let (tip, torso) = (
        tree.link("l_gripper_tool_frame").unwrap(),
        tree.link("torso_lift_link").unwrap(),
    );
    let mut jac = nalgebra::Matrix6xX::zeros(all.len());
    let q: Vec<f64> = (0..tree.dof()).map(|i| 0.1 * i as f64).collect();
    let info = allocation_counter::measure(|| {
        state.update(&q).unwrap();
        state
            .jacobian_into(tip, torso, JacobianKind::OriginAligned, &all, &mut jac)
            .unwrap();
    });
    assert_eq!(info.count_total, 0, "{info:?}");
    assert!(jac.nan_amax() > 0.0);
}

/// The shipped specs, by file name.
const SHIPPED: [&str; 13] = [
    "pr2_vkc",
    "pr2_master_slave",
    "pr2_master_slave_sequential",
    "pr2_naive",
    "pr2_constraints",
    "pr2_arm_priorities",
    "ur5e_waypoints",
    "ur5e_circle",
    "ur5e_box",
    // Its 14-variable levels made nalgebra hand `H N` and the collision
    // rows' `G N` to matrixmultiply, which allocates packing buffers.
    "pr2_arms_squeeze",
    "pr2_two_grippers",
    // Programs, within a phase: their targets move every tick (a tick that
    // enters a phase records the transition, which allocates).
    "ur5e_pick_place",
    "pr2_reach_and_carry",
];

#[test]
fn every_shipped_spec_is_measured() {
    let mut found: Vec<String> = std::fs::read_dir(env!("CARGO_MANIFEST_DIR"))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "ron").then(|| p.file_stem()?.to_str().map(String::from))?
        })
        .collect();
    found.sort();
    let mut listed: Vec<String> = SHIPPED.iter().map(|s| s.to_string()).collect();
    listed.sort();
    assert_eq!(found, listed);
}

/// The allocations of each steady-state tick (ticks 10..60 of the closed
/// loop) of `spec`, stepping into one kept [`Tick`](qpstack_specs::controller::Tick).
fn tick_allocations(spec: &str) -> Vec<u64> {
    let path = format!("{}/{spec}.ron", env!("CARGO_MANIFEST_DIR"));
    let spec = load_spec(path.as_ref(), &[]).unwrap();
    let wrench = Scenario::new(&spec, "test").unwrap().wrench;
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    c.set_backend(qpstack_solvers::Backend::Dense).unwrap();
    let mut q = c.initial_positions();
    let mut tick = qpstack_specs::controller::Tick::default();
    let dt = 0.005;
    let mut counts = Vec::new();
    for k in 0..60 {
        let t = k as f64 * dt;
        let h = wrench.at(t);
        let info = allocation_counter::measure(|| {
            c.step_into(q.as_slice(), t, Some(&h), &mut tick).unwrap();
        });
        for (qi, vi) in q.iter_mut().zip(tick.joint_command()) {
            *qi += vi * dt;
        }
        if k >= 10 {
            counts.push(info.count_total);
        }
    }
    counts
}

#[test]
fn a_steady_state_tick_of_every_shipped_spec_allocates_nothing() {
    let mut report = Vec::new();
    for spec in SHIPPED {
        let counts = tick_allocations(spec);
        let max = counts.iter().copied().max().unwrap_or(0);
        println!("{spec}: allocations per steady-state tick, max {max}");
        report.push((spec, max));
    }
    assert!(report.iter().all(|(_, max)| *max == 0), "{report:?}");
}

#[test]
fn the_motion_meter_allocates_nothing_per_tick() {
    use qpstack_specs::motion::{MeteredJoint, MotionMeter};
    let joints = (0..7)
        .map(|i| MeteredJoint {
            name: format!("j{i}"),
            bound: 1.0,
            linear: false,
        })
        .collect();
    let mut meter = MotionMeter::new(joints);
    let mut command = [0.0; 7];
    let info = allocation_counter::measure(|| {
        for k in 0..100 {
            for (i, c) in command.iter_mut().enumerate() {
                *c = if (k + i) % 2 == 0 { 1.0 } else { -1.0 };
            }
            meter.push(&command, 0.005).unwrap();
        }
    });
    assert_eq!(info.count_total, 0, "{info:?}");
    assert_eq!(meter.finish().unwrap().reversals, 7 * 99);
}

/// docs/commands.md's "memory stays flat however long the run": the peak heap of a
/// run (its recorder keeps at most `Timeseries::KEEP` rows, its tick times
/// a fixed-size histogram) does not grow from 2·10⁴ to 2·10⁵ ticks.
#[test]
fn a_run_s_peak_heap_does_not_grow_with_its_length() {
    use qpstack_specs::runner::{run, RunOptions};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/ur5e_circle.ron");
    // ur5e_circle ticks at 500 Hz: 40 s and 400 s.
    let peak = |seconds: u32| {
        let set = [format!("scenario.duration={seconds}")];
        let spec = load_spec(path.as_ref(), &set).unwrap();
        let mut ticks = 0;
        let info = allocation_counter::measure(|| {
            ticks = run(&spec, &Registry::new(), &RunOptions::default())
                .unwrap()
                .summary
                .ticks;
        });
        (ticks, info.bytes_max)
    };
    let (short, long) = (peak(40), peak(400));
    println!("peak heap: {short:?} and {long:?} (ticks, bytes)");
    assert_eq!((short.0, long.0), (20_000, 200_000));
    assert!(long.1 <= short.1 + 64 * 1024, "{short:?} → {long:?}");
}

/// A program blending one phase into the next (pr2_reach_and_carry's grasp:
/// five tasks coming in, three going) allocates nothing per tick either,
/// once its first tick has sized the levels for the rows coming in.
#[test]
fn a_tick_of_a_blended_switch_allocates_nothing() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/pr2_reach_and_carry.ron");
    let spec = load_spec(path.as_ref(), &[]).unwrap();
    let wrench = Scenario::new(&spec, "test").unwrap().wrench;
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let mut q = c.initial_positions();
    let mut tick = qpstack_specs::controller::Tick::default();
    let dt = 0.005;
    let (mut counts, mut entered) = (Vec::new(), None);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let h = wrench.at(t);
        let info = allocation_counter::measure(|| {
            c.step_into(q.as_slice(), t, Some(&h), &mut tick).unwrap();
        });
        for (qi, vi) in q.iter_mut().zip(tick.joint_command()) {
            *qi += vi * dt;
        }
        match entered {
            None if c.phase() == Some("carry") => entered = Some(k),
            Some(e) if k > e + 1 && k <= e + 81 => counts.push(info.count_total),
            Some(e) if k > e + 81 => break,
            _ => {}
        }
    }
    assert_eq!(counts.len(), 80, "the grasp closed");
    assert_eq!(counts.iter().max(), Some(&0), "{counts:?}");
}
