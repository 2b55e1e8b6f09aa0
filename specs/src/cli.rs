//! The `qpstack` command line: argument parsing and dispatch, writing to
//! the given output streams so tests drive exactly what the binary runs.

use crate::kinematics_report::report;
use crate::problem_file::parse_problem;
use clap::{ArgGroup, Parser, Subcommand};
use qpstack_robots::{load_urdf, UrdfOptions};
use qpstack_solvers::Backend;
use std::collections::HashMap;
use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Constraint-based programming of robot motion: stacked QPs over kinematic
/// trees and virtual kinematic chains.
#[derive(Parser)]
#[command(name = "qpstack", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print frame poses and Jacobians of a robot at a configuration, as JSON.
    #[command(group(ArgGroup::new("model").required(true).args(["robot", "urdf"])))]
    Kinematics {
        /// A shipped robot (with its mobile base): `pr2`.
        #[arg(long)]
        robot: Option<String>,
        /// A URDF file.
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Add the planar base joints base_x, base_y, base_yaw above the URDF root.
        #[arg(long, requires = "urdf")]
        mobile_base: bool,
        /// A JSON object {"joint_name": value, ...}; joints not named are 0.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Comma-separated frames to print (default: every link).
        #[arg(long, value_delimiter = ',')]
        frames: Option<Vec<String>>,
    },
    /// Solve a QP given as JSON: minimise ½xᵀPx + qᵀx subject to l ≤ Ax ≤ u.
    SolveQp {
        /// {"P": [n rows of n], "q": [n], "A": [m rows of n], "l": [m], "u": [m]}; null = infinite bound.
        problem: PathBuf,
        /// The backend.
        #[arg(long, default_value = "clarabel")]
        solver: String,
    },
}

#[derive(serde::Serialize)]
struct SolveQpOutput {
    x: Vec<f64>,
    status: &'static str,
    objective: f64,
    iterations: u32,
    solve_time_us: f64,
}

/// Runs the program on `args` (the first is the program name), writing
/// results to `out` and messages to `err`; returns the exit code.
pub fn run(
    args: impl IntoIterator<Item = OsString>,
    out: &mut dyn Write,
    err: &mut dyn Write,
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
    match dispatch(cli.command, out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            let _ = writeln!(err, "error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command, out: &mut dyn Write) -> Result<(), String> {
    match command {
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
            writeln!(out, "{json}").map_err(|e| e.to_string())
        }
        Command::SolveQp { problem, solver } => solve_qp(&problem, &solver, out),
    }
}

fn solve_qp(path: &PathBuf, solver: &str, out: &mut dyn Write) -> Result<(), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let qp = parse_problem(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
    let mut backend = Backend::from_name(solver)
        .and_then(Backend::solver)
        .map_err(|e| e.to_string())?;
    let s = backend.solve(&qp).map_err(|e| e.to_string())?;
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
    serde_json::from_str(&text).map_err(|e| {
        format!(
            "{}:{}:{}: expected a JSON object {{\"joint_name\": number, ...}}: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })
}
