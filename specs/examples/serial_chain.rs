//! Writes a synthetic serial chain of `N` revolute joints and its spec:
//! `DIR/serial_chain_N.urdf` and `DIR/serial_chain_N.ron` (the tip's
//! position tracks a moving target under hard joint limits).
//!
//! ```sh
//! cargo run --release -p qpstack-specs --example serial_chain -- 28 /tmp/chains
//! qpstack bench /tmp/chains/serial_chain_28.ron --solvers dense --ticks 2000
//! ```

use qpstack_robots::synthetic::serial_chain_urdf;
use qpstack_specs::synthetic::serial_chain_spec;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(n), Some(dir), 2) = (
        args.first().and_then(|a| a.parse::<usize>().ok()),
        args.get(1),
        args.len(),
    ) else {
        eprintln!("usage: serial_chain N DIR   (N ≥ 1 joints)");
        return ExitCode::from(2);
    };
    if n == 0 {
        eprintln!("serial_chain: N must be at least 1");
        return ExitCode::from(2);
    }
    let dir = PathBuf::from(dir);
    let urdf = format!("serial_chain_{n}.urdf");
    let written = std::fs::create_dir_all(&dir)
        .and_then(|()| std::fs::write(dir.join(&urdf), serial_chain_urdf(n)))
        .and_then(|()| {
            std::fs::write(
                dir.join(format!("serial_chain_{n}.ron")),
                serial_chain_spec(n, &urdf),
            )
        });
    match written {
        Ok(()) => {
            println!("{}", dir.join(format!("serial_chain_{n}.ron")).display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("serial_chain: {}: {e}", dir.display());
            ExitCode::FAILURE
        }
    }
}
