//! End-to-end tests: the `qpstack` program as users run it, and the paper's claims.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod kinematics_cmd;
mod solve_qp_cmd;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::process::ExitCode;

/// What one run of the program produced.
pub struct Output {
    /// Whether it exited 0.
    pub success: bool,
    /// Standard output.
    pub stdout: Vec<u8>,
    /// Standard error.
    pub stderr: Vec<u8>,
}

/// Runs `qpstack ARGS...` through the same entry point as the binary.
pub fn qpstack(args: &[&str]) -> Output {
    let (mut stdout, mut stderr) = (Vec::new(), Vec::new());
    let argv = std::iter::once("qpstack")
        .chain(args.iter().copied())
        .map(Into::into);
    let code = qpstack_specs::cli::run(argv, &mut stdout, &mut stderr);
    Output {
        success: code == ExitCode::SUCCESS,
        stdout,
        stderr,
    }
}

/// A fresh scratch folder for one test's files.
pub fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("qpstack-e2e-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A seeded generator, so every random test is reproducible.
pub fn seeded(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
