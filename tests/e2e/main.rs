//! End-to-end tests: the `qpstack` program as users run it, and the paper's claims.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

mod backends_on_specs;
mod bench_cmd;
mod controller_api;
mod custom_task;
mod dense_fixture;
mod description;
mod fuzz;
mod generic_specs;
mod kinematics_cmd;
mod motion_measures;
mod moving_bodies;
mod paper_claims;
mod programs;
mod properties;
mod reliability;
mod replay_page;
mod run_cmd;
mod smooth_motion;
mod solve_qp_cmd;
mod spec_errors;

use qpstack_specs::load::{load_spec, LoadedSpec};
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run, RunOptions, RunOutput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex, OnceLock};

/// What one run of the program produced.
pub struct Output {
    /// Whether it exited 0.
    pub success: bool,
    /// Its exit code.
    pub code: ExitCode,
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
        code,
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

/// A shipped spec's path.
pub fn spec_path(name: &str) -> PathBuf {
    PathBuf::from(format!(
        "{}/../specs/{name}.ron",
        env!("CARGO_MANIFEST_DIR")
    ))
}

/// A shipped spec with `--set` overrides.
pub fn load(name: &str, overrides: &[String]) -> LoadedSpec {
    load_spec(&spec_path(name), overrides).unwrap()
}

/// The `--set` that scales the paper's sinusoid to `amplitude` (N and N·m).
pub fn amplitude(a: f64) -> String {
    format!("scenario.wrench.0.amplitude=[{a},{a},{a},{a},{a},{a}]")
}

/// The full scenario of shipped spec `name` at `amplitude` N (or its own
/// input), run once per test binary and shared between tests.
pub fn shared_run(name: &str, amplitude_n: Option<f64>) -> Arc<RunOutput> {
    type Cell = Arc<OnceLock<Arc<RunOutput>>>;
    static RUNS: OnceLock<Mutex<HashMap<String, Cell>>> = OnceLock::new();
    let key = format!("{name}@{amplitude_n:?}");
    let cell = {
        let mut map = RUNS.get_or_init(Default::default).lock().unwrap();
        map.entry(key).or_default().clone()
    };
    cell.get_or_init(|| {
        let overrides: Vec<String> = amplitude_n.map(amplitude).into_iter().collect();
        Arc::new(
            run(
                &load(name, &overrides),
                &Registry::new(),
                &RunOptions::default(),
            )
            .unwrap(),
        )
    })
    .clone()
}

/// The test spec whose every solve is infeasible (a hard tracking equality
/// the velocity bounds cannot meet), 0.1 s of it: its path and overrides.
pub fn failing() -> (String, Vec<String>) {
    let path = format!(
        "{}/specs/track_moving_target.ron",
        env!("CARGO_MANIFEST_DIR")
    );
    let set = vec![
        "stages.arm.tasks.track.weight=None".to_string(),
        "stages.arm.velocity_limits=1e-6".to_string(),
        "scenario.duration=0.1".to_string(),
    ];
    (path, set)
}

/// Every spec in `specs/`, by name.
pub fn shipped() -> Vec<String> {
    let dir = spec_path("x").parent().unwrap().to_path_buf();
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let path = e.unwrap().path();
            (path.extension()? == "ron").then(|| path.file_stem()?.to_str().map(String::from))?
        })
        .collect();
    names.sort();
    assert!(names.len() >= 10, "{names:?}");
    names
}
