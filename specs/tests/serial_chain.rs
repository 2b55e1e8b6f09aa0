//! The synthetic serial chains' specs (`examples/serial_chain.rs`,
//! [`qpstack_specs::synthetic`]) pass `check` and track their moving target.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use qpstack_core::numeric::nan_max;
use qpstack_core::numeric::NanAmax;
use qpstack_robots::synthetic::serial_chain_urdf;
use qpstack_specs::controller::{Controller, Tick};
use qpstack_specs::load::load_spec;
use qpstack_specs::registry::Registry;
use qpstack_specs::synthetic::serial_chain_spec;
use std::path::PathBuf;

/// Writes the chain of `n` joints and its spec as the example does; the spec's path.
fn write_chain(n: usize) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("qpstack-serial-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = format!("serial_chain_{n}.urdf");
    std::fs::write(dir.join(&urdf), serial_chain_urdf(n)).unwrap();
    let spec = dir.join(format!("serial_chain_{n}.ron"));
    std::fs::write(&spec, serial_chain_spec(n, &urdf)).unwrap();
    spec
}

#[test]
fn the_chains_specs_check_and_track_the_moving_target() {
    for n in [7, 28] {
        let path = write_chain(n);
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let code = qpstack_specs::cli::run(
            [
                "qpstack".into(),
                "check".into(),
                path.clone().into_os_string(),
            ],
            &mut out,
            &mut err,
        );
        let (out, err) = (
            String::from_utf8(out).unwrap(),
            String::from_utf8(err).unwrap(),
        );
        assert_eq!(code, std::process::ExitCode::SUCCESS, "{out}{err}");
        assert!(out.contains(&format!("{n} velocities")), "{out}");

        let spec = load_spec(&path, &[]).unwrap();
        let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
        let mut q = c.initial_positions();
        assert_eq!(q.len(), n);
        assert!(q.iter().all(|&v| v == 0.3));
        let mut tick = Tick::default();
        let dt = 1.0 / 500.0;
        let mut largest_speed = 0.0f64;
        for k in 0..40 {
            c.step_into(q.as_slice(), k as f64 * dt, None, &mut tick)
                .unwrap_or_else(|e| panic!("chain of {n}, tick {k}: {e}"));
            let v = tick.joint_velocities();
            assert!(v.iter().all(|v| v.abs() <= 2.0 + 1e-9), "{v}");
            largest_speed = nan_max(largest_speed, v.nan_amax());
            q += v * dt;
        }
        // The tip follows the target moving at 2.4 cm/s: the joints move, and
        // the position error stays far below what 40 ticks of lag would give
        // (2 ms × 40 × 2.4 cm/s ≈ 2 mm).
        assert!(largest_speed > 1e-4, "chain of {n}: at rest");
        let tip = tick.stack.stages[0].task("tip").unwrap();
        assert_eq!(tip.value.len(), 3);
        assert!(
            tip.value.norm() < 1e-4,
            "chain of {n}: tip error {}",
            tip.value.norm()
        );
        assert!(q.iter().all(|v| v.abs() < 2.8 - 0.05));
    }
}
