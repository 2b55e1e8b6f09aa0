//! The `qpstack` command line: argument parsing and dispatch, writing to
//! the given output streams so tests drive exactly what the binary runs.
//!
//! Exit codes: 0 — done, every tick solved; 3 — `run`, `compare` or `bench`
//! completed but some ticks failed, or the spec's program did not reach a
//! final phase (the outputs are written and say which), or `live` ended
//! after a failed tick or a failed program (Ctrl-C is how `live` ends);
//! 130 — stopped by Ctrl-C at the end of a tick (what ran is written,
//! `"complete": false`); 1 — an error (a bad spec, an unwritable folder, a
//! failed `solve-qp`); 2 — bad usage.

mod args;
mod print;

use crate::controller::Controller;
use crate::kinematics_report::report;
use crate::load::load_spec;
use crate::output::default_folder;
use crate::problem_file::parse_problem;
use crate::registry::Registry;
use crate::runner::{self, RunOptions};
use args::{Cli, Command, LiveArgs, RunArgs, SpecRun};
use clap::Parser;
use print::print_summary;
use qpstack_robots::{load_urdf, UrdfOptions};
use qpstack_solvers::Backend;
use std::collections::HashMap;
use std::ffi::OsString;
use std::io::IsTerminal;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// Set by Ctrl-C: a running simulation stops at the end of its tick.
static STOP: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler once per process.
fn stop_on_ctrl_c() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        // Without a handler (another one is installed) Ctrl-C just ends the process.
        let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
    });
}

/// How a command that ran ended.
enum Outcome {
    /// Every tick solved.
    Done,
    /// The simulation ran to its end, but some ticks failed.
    TicksFailed,
    /// Stopped by Ctrl-C.
    Interrupted,
}

impl Outcome {
    fn of(summaries: &[&runner::Summary]) -> Self {
        if summaries.iter().any(|s| !s.complete) {
            Outcome::Interrupted
        } else if summaries
            .iter()
            .any(|s| s.failed_ticks > 0 || s.program.as_ref().is_some_and(|p| !p.finished))
        {
            Outcome::TicksFailed
        } else {
            Outcome::Done
        }
    }

    /// How a live run ended: the user ends it, so an unfinished program
    /// is not a failure, a failed tick or a failed program is.
    fn of_live(summary: &runner::Summary) -> Self {
        let program_failed = summary
            .program
            .as_ref()
            .is_some_and(|p| p.failure.is_some());
        if summary.failed_ticks > 0 || program_failed {
            Outcome::TicksFailed
        } else {
            Outcome::Done
        }
    }
}

/// Runs the program on `args` (the first is the program name), writing
/// results to `out` and messages to `err`; returns the exit code.
pub fn run(
    args: impl IntoIterator<Item = OsString>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> ExitCode {
    run_with_registry(args, out, err, &Registry::new())
}

/// [`run`] with custom tasks: a program of your own can register its task
/// types and hand the registry here, and its specs can then use them.
pub fn run_with_registry(
    args: impl IntoIterator<Item = OsString>,
    out: &mut dyn Write,
    err: &mut dyn Write,
    registry: &Registry,
) -> ExitCode {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version requests are successes printed to stdout.
            let target: &mut dyn Write = if e.use_stderr() { err } else { out };
            let _ = write!(target, "{}", e.render());
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match dispatch(cli.command, out, registry) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::TicksFailed) => ExitCode::from(3),
        Ok(Outcome::Interrupted) => ExitCode::from(130),
        Err(message) => {
            let _ = writeln!(err, "error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command, out: &mut dyn Write, registry: &Registry) -> Result<Outcome, String> {
    let io = |e: std::io::Error| e.to_string();
    match command {
        Command::Run(args) => run_spec(args, out, registry),
        Command::Live(args) => live(args, out, registry),
        Command::Compare {
            specs,
            out: dir,
            set,
        } => {
            let dir = dir.unwrap_or_else(|| PathBuf::from("out").join("compare"));
            let progress = std::io::stderr().is_terminal();
            stop_on_ctrl_c();
            let (table, summaries) =
                crate::compare::compare(&specs, &set, registry, &dir, progress, &STOP)?;
            writeln!(out, "{table}\nwrote {}", dir.display()).map_err(io)?;
            Ok(Outcome::of(&summaries.iter().collect::<Vec<_>>()))
        }
        Command::Bench {
            spec,
            solvers,
            ticks,
            json,
            set,
        } => {
            let loaded = load_spec(&spec, &set).map_err(|e| e.to_string())?;
            let backends = solvers.unwrap_or_else(|| Backend::built().collect());
            // At most MAX_TICKS (the parser's range), which fits a usize.
            let report = crate::bench::bench(&loaded, &backends, ticks as usize, registry)?;
            if let Some(path) = json {
                let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
                runner::write_atomically(&path, &text).map_err(|e| e.to_string())?;
            }
            write!(out, "{}", crate::bench::table(&report)).map_err(io)?;
            let failed = report.backends.values().any(|b| b.failed_ticks > 0);
            Ok(if failed {
                Outcome::TicksFailed
            } else {
                Outcome::Done
            })
        }
        #[cfg(feature = "ros2")]
        Command::Ros2 {
            spec,
            node,
            report,
            set,
        } => ros2(spec, node, report, set, registry),
        Command::Check { spec, set } => check(spec, set, out, registry),
        Command::Kinematics {
            robot,
            urdf,
            mobile_base,
            config,
            frames,
        } => {
            let tree = match (robot, urdf) {
                (Some(name), _) => qpstack_robots::by_name(&name),
                (None, Some(path)) => load_urdf(
                    &path,
                    &UrdfOptions {
                        mobile_base,
                        locked: Vec::new(),
                    },
                ),
                (None, None) => return Err("give --robot NAME or --urdf PATH".into()),
            }
            .map_err(|e| e.to_string())?;
            let config = match config {
                Some(path) => read_config(&path)?,
                None => HashMap::new(),
            };
            let report = report(tree, &config, frames.as_deref()).map_err(|e| e.to_string())?;
            let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
            writeln!(out, "{json}").map_err(io)?;
            Ok(Outcome::Done)
        }
        Command::SolveQp {
            problem,
            solver,
            time_limit,
        } => {
            solve_qp(&problem, solver, time_limit, out)?;
            Ok(Outcome::Done)
        }
    }
}

/// What `solve-qp` prints, as JSON.
#[derive(serde::Serialize)]
struct SolveQpOutput {
    x: Vec<f64>,
    status: &'static str,
    objective: f64,
    iterations: u32,
    solve_time_us: f64,
}

fn solve_qp(
    path: &PathBuf,
    solver: Backend,
    time_limit: Option<std::time::Duration>,
    out: &mut dyn Write,
) -> Result<(), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let qp = parse_problem(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
    let limits = qpstack_solvers::Limits { time_limit };
    let mut backend = solver.solver_with(limits).map_err(|e| e.to_string())?;
    let s = backend
        .solve(&qp)
        .map_err(|e| format!("{e} (status {})", e.status()))?;
    let output = SolveQpOutput {
        x: s.x.iter().copied().collect(),
        status: s.status.as_str(),
        objective: s.objective,
        iterations: s.iterations,
        solve_time_us: s.solve_time.as_secs_f64() * 1e6,
    };
    let json = serde_json::to_string(&output).map_err(|e| e.to_string())?;
    writeln!(out, "{json}").map_err(|e| e.to_string())
}

fn read_config(path: &PathBuf) -> Result<HashMap<String, f64>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut de = serde_json::Deserializer::from_str(&text);
    let config = crate::spec::unique::map::<_, f64>(&mut de)
        .and_then(|c| de.end().map(|()| c))
        .map_err(|e| {
            format!(
                "{}:{}:{}: expected a JSON object {{\"joint_name\": number, ...}}: {e}",
                path.display(),
                e.line(),
                e.column()
            )
        })?;
    Ok(config.into_iter().collect())
}

/// `qpstack run`: the scenario, its outputs, and the summary printed.
fn run_spec(args: RunArgs, out: &mut dyn Write, registry: &Registry) -> Result<Outcome, String> {
    let io = |e: std::io::Error| e.to_string();
    let RunArgs {
        run:
            SpecRun {
                spec,
                out: dir,
                solver,
                set,
                no_replay,
            },
        states,
    } = args;
    let loaded = load_spec(&spec, &set).map_err(|e| e.to_string())?;
    let replayed = states.as_ref().map(|p| format!("--states {}", p.display()));
    let states = match states {
        Some(path) => {
            let c = Controller::from_spec(&loaded, registry).map_err(|e| e.to_string())?;
            let w = c.world();
            let joints: Vec<String> = w.robot_columns().map(|i| w.column_name(i)).collect();
            Some(runner::States::read(&path, &joints).map_err(|e| e.to_string())?)
        }
        None => None,
    };
    let mut overrides = set.clone();
    overrides.extend(solver.map(|b| format!("--solver {b}")));
    overrides.extend(replayed);
    let dir = dir.unwrap_or_else(|| default_folder(&loaded.spec.name, &overrides));
    stop_on_ctrl_c();
    let options = RunOptions {
        backend: solver,
        out: Some(&dir),
        progress: std::io::stderr().is_terminal(),
        stop: Some(&STOP),
        overrides,
        no_replay,
        states: states.as_ref(),
    };
    let output = runner::run(&loaded, registry, &options).map_err(|e| e.to_string())?;
    print_summary(out, &output, &dir).map_err(io)?;
    if !no_replay {
        let page = dir.join("replay.html");
        writeln!(out, "watch it: open {} in a browser", page.display()).map_err(io)?;
    }
    Ok(Outcome::of(&[&output.summary]))
}

/// `qpstack live`: the page's address, the run until Ctrl-C or its
/// duration, then its summary.
fn live(args: LiveArgs, out: &mut dyn Write, registry: &Registry) -> Result<Outcome, String> {
    let io = |e: std::io::Error| e.to_string();
    let SpecRun {
        spec,
        out: dir,
        solver,
        set,
        no_replay,
    } = args.run;
    let loaded = load_spec(&spec, &set).map_err(|e| e.to_string())?;
    let mut overrides = set.clone();
    overrides.extend(solver.map(|b| format!("--solver {b}")));
    overrides.push("live".into());
    let dir = dir.unwrap_or_else(|| default_folder(&format!("{}-live", loaded.spec.name), &set));
    stop_on_ctrl_c();
    let options = crate::live::LiveOptions {
        run: RunOptions {
            backend: solver,
            out: Some(&dir),
            overrides,
            no_replay,
            ..RunOptions::default()
        },
        viewer: crate::viewer::ViewerOptions {
            host: args.host,
            port: args.port,
            ..Default::default()
        },
        speed: args.speed,
        duration: args.duration.map(|d| d.as_secs_f64()),
        stop: &STOP,
    };
    let mut announced = Ok(());
    let output = crate::live::run(
        &loaded,
        registry,
        options,
        |viewer| {
            if let Some(w) = viewer.warning() {
                eprintln!("warning: {w}");
            }
            announced = writeln!(
                out,
                "live: open {} (Ctrl-C ends the run and writes its outputs)",
                viewer.url()
            )
            .and_then(|()| out.flush());
        },
        &mut std::io::stderr(),
    )
    .map_err(|e| e.to_string())?;
    announced.map_err(io)?;
    print_summary(out, &output, &dir).map_err(io)?;
    Ok(Outcome::of_live(&output.summary))
}

/// `qpstack ros2`: the node until Ctrl-C, then its report.
#[cfg(feature = "ros2")]
fn ros2(
    spec: PathBuf,
    mut node: crate::ros2::Ros2Options,
    report: Option<PathBuf>,
    set: Vec<String>,
    registry: &Registry,
) -> Result<Outcome, String> {
    let loaded = load_spec(&spec, &set).map_err(|e| e.to_string())?;
    let controller = Controller::from_spec(&loaded, registry).map_err(|e| e.to_string())?;
    node.domain_id = match std::env::var("ROS_DOMAIN_ID") {
        Ok(d) if !d.is_empty() => d
            .parse()
            .map_err(|_| format!("ROS_DOMAIN_ID is a number from 0 to 232, not `{d}`"))?,
        _ => 0,
    };
    stop_on_ctrl_c();
    let done = crate::ros2::run(&loaded, controller, &node, &STOP, &mut std::io::stderr())
        .map_err(|e| e.to_string())?;
    if let Some(path) = report {
        let text = serde_json::to_string_pretty(&done).map_err(|e| e.to_string())?;
        std::fs::write(&path, text + "\n")
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(Outcome::Done)
}

/// `qpstack check`: builds the controller (and the scenario, if any) and says what it found.
fn check(
    spec: PathBuf,
    set: Vec<String>,
    out: &mut dyn Write,
    registry: &Registry,
) -> Result<Outcome, String> {
    let io = |e: std::io::Error| e.to_string();
    let loaded = load_spec(&spec, &set).map_err(|e| e.to_string())?;
    let controller = Controller::from_spec(&loaded, registry).map_err(|e| e.to_string())?;
    if loaded.spec.scenario.is_some() {
        crate::scenario::Scenario::new(&loaded, "check").map_err(|e| e.to_string())?;
    }
    let stages = controller.stack().stages();
    let tasks: usize = stages.iter().map(|s| s.constraints().len()).sum();
    writeln!(
        out,
        "{}: ok ({} stages, {} tasks, {} velocities, backend {})",
        spec.display(),
        stages.len(),
        tasks,
        controller.world().width(),
        controller.backend_name()
    )
    .map_err(io)?;
    if let (true, Some(urdf)) = (
        loaded.spec.collision.from_urdf,
        loaded.spec.robot.urdf.as_deref(),
    ) {
        let tree = controller.world().state.tree();
        let read = qpstack_robots::load_urdf_collision(&loaded.resolve(urdf), tree)
            .map_err(|e| e.to_string())?;
        for skipped in &read.skipped {
            writeln!(out, "  collision: skipped {skipped} (not a primitive)").map_err(io)?;
        }
    }
    Ok(Outcome::Done)
}
