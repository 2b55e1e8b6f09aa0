//! Specs for the synthetic serial chains of
//! [`qpstack_robots::synthetic::serial_chain_urdf`]: the tip tracks a
//! position moving at constant velocity under hard joint limits. The
//! scaling benchmark of `BENCHMARKS.md` (`scripts/chain-growth`) runs them.

use qpstack_robots::synthetic::{serial_chain_joint, SERIAL_CHAIN_TIP};
use std::fmt::Write;

/// Every joint's initial angle (rad): the chain curls, away from singularity.
pub const SERIAL_CHAIN_INITIAL: f64 = 0.3;

/// The RON text of the spec for an `n`-joint chain whose URDF is the file
/// `urdf` (relative paths resolve against the spec's folder).
pub fn serial_chain_spec(n: usize, urdf: &str) -> String {
    let joints: Vec<String> = (0..n).map(serial_chain_joint).collect();
    let initial = joints
        .iter()
        .map(|j| format!("\"{j}\": {SERIAL_CHAIN_INITIAL}"))
        .collect::<Vec<_>>()
        .join(", ");
    let group = joints
        .iter()
        .map(|j| format!("\"{j}\""))
        .collect::<Vec<_>>()
        .join(", ");
    let mut s = String::new();
    // Writing into a `String` cannot fail, so the `write!` result is ignored.
    let _ = write!(
        s,
        r#"// A synthetic serial chain of {n} revolute joints (written by
// `cargo run --release -p qpstack-specs --example serial_chain -- {n} DIR`):
// the tip's position tracks a target moving at 2 cm/s from where the tip
// starts, under hard joint limits; the joints' velocities are regularised.
Spec(
    name: "serial_chain_{n}",
    description: "{n}-joint serial chain: the tip tracks a moving position under hard joint limits",
    robot: (
        urdf: "{urdf}",
        mobile_base: false,
        initial: {{ {initial} }},
    ),
    groups: {{ "chain": [{group}] }},
    stages: [
        (
            name: "chain",
            variables: ["chain"],
            objective_level: 1,
            tasks: [
                (name: "tip", kind: Track(frame: Link("{SERIAL_CHAIN_TIP}"),
                    target: (velocity: [0.02, 0.01, -0.01, 0, 0, 0]), part: Position),
                 gain: 10, weight: 1e3),
                (name: "joint_limits", kind: JointLimits(soft: false), gain: 5, margin: 0.05),
            ],
            objectives: [Regularisation(weight: 1e-3)],
        ),
    ],
    scenario: (rate: 500, duration: 10),
)
"#
    );
    s
}
