//! Synthetic serial chains for scaling benchmarks and tests: `n` revolute
//! joints, 0.1 m apart, their axes alternating z, y, x, each limited to
//! ±2.8 rad and 2 rad/s. Not a real robot: a model whose size is a parameter.

use std::fmt::Write;

/// The name of joint `i` (from 0) of [`serial_chain_urdf`]'s chain.
pub fn serial_chain_joint(i: usize) -> String {
    format!("j{i}")
}

/// The tip link of [`serial_chain_urdf`]'s chain.
pub const SERIAL_CHAIN_TIP: &str = "tip";

/// The URDF text of a chain of `n` revolute joints from link `base` to
/// link [`SERIAL_CHAIN_TIP`].
pub fn serial_chain_urdf(n: usize) -> String {
    let mut urdf = String::with_capacity(400 * (n + 1));
    urdf.push_str("<?xml version=\"1.0\"?>\n");
    // Writing into a `String` cannot fail, so the `write!` results are ignored.
    let _ = writeln!(urdf, "<robot name=\"serial_chain_{n}\">");
    urdf.push_str("  <link name=\"base\"/>\n");
    for i in 0..n {
        let (parent, child) = (link(i, n), link(i + 1, n));
        let axis = ["0 0 1", "0 1 0", "1 0 0"][i % 3];
        let z = if i == 0 { 0.0 } else { 0.1 };
        let _ = writeln!(urdf, "  <link name=\"{child}\"/>");
        let _ = writeln!(
            urdf,
            "  <joint name=\"{}\" type=\"revolute\">\n    <parent link=\"{parent}\"/>\n    \
             <child link=\"{child}\"/>\n    <origin xyz=\"0 0 {z}\"/>\n    <axis xyz=\"{axis}\"/>\n    \
             <limit lower=\"-2.8\" upper=\"2.8\" velocity=\"2\" effort=\"10\"/>\n  </joint>",
            serial_chain_joint(i)
        );
    }
    urdf.push_str("</robot>\n");
    urdf
}

/// Link `i` of a chain of `n` joints: `base`, `l1`, …, and the last one `tip`.
fn link(i: usize, n: usize) -> String {
    match i {
        0 => "base".into(),
        i if i == n => SERIAL_CHAIN_TIP.into(),
        i => format!("l{i}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::{parse_urdf, UrdfOptions};

    #[test]
    fn the_chain_has_n_variables_and_reaches_its_tip() {
        for n in [1, 2, 7] {
            let tree = parse_urdf(&serial_chain_urdf(n), "chain", &UrdfOptions::default());
            let tree = match tree {
                Ok(t) => t,
                Err(e) => panic!("chain of {n}: {e}"),
            };
            assert_eq!(tree.dof(), n);
            let tip = tree.link(SERIAL_CHAIN_TIP);
            assert!(tip.is_ok(), "no tip in a chain of {n}");
            if let Ok(tip) = tip {
                assert_eq!(tree.moving(tip), (0..n).collect::<Vec<_>>());
            }
        }
    }
}
