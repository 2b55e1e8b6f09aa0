//! The command line's grammar: the program's commands, their flags and the
//! parsers of their values (clap derives the parsing and the help).

use clap::{ArgGroup, Parser, Subcommand};
use qpstack_solvers::Backend;
use std::path::PathBuf;

/// Constraint-based control of robot motion: a task spec (a RON file) for
/// any robot with a URDF, solved as stacked QPs every tick.
///
/// `qpstack run SPEC` runs the spec's scenario on the simulated robot and
/// writes the time series, the summary, the figures and a replay page;
/// `check` finds a spec's mistakes without running it; `compare` runs
/// several specs (or backends) on one scenario; `bench` times the closed loop
/// with each QP backend; `kinematics` prints a robot's frames and Jacobians;
/// `solve-qp` solves one QP given as JSON; `live` runs a spec in real time
/// with a page that draws the robot and moves its targets; `ros2` (built with the `ros2`
/// feature) drives a robot as a ROS 2 node. The specs' fields are documented
/// in specs/README.md.
#[derive(Parser)]
#[command(name = "qpstack", version)]
pub(super) struct Cli {
    #[command(subcommand)]
    pub(super) command: Command,
}

#[derive(Subcommand)]
pub(super) enum Command {
    /// Print frame poses and Jacobians of a robot at a configuration, as JSON.
    #[command(group(ArgGroup::new("model").required(true).args(["robot", "urdf"])))]
    Kinematics {
        /// A shipped robot, with its own base: `pr2` (mobile), `ur5e` (fixed).
        #[arg(long)]
        robot: Option<String>,
        /// A URDF file.
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Add the planar base joints base_x, base_y, base_yaw above the URDF root
        /// (a shipped robot comes with its own base).
        #[arg(long, requires = "urdf", conflicts_with = "robot")]
        mobile_base: bool,
        /// A JSON file holding one object {"joint_name": value, ...}; joints
        /// not named are 0.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Comma-separated frames to print (default: every link).
        #[arg(long, value_delimiter = ',')]
        frames: Option<Vec<String>>,
    },
    /// Run a spec's scenario: writes timeseries.csv, summary.json, the figures and replay.html.
    Run(RunArgs),
    /// Run a spec's scenario live, in real time, and serve a page that draws
    /// the robot as it moves.
    ///
    /// Open the printed address in a browser: drag a target's ring to move
    /// it (it holds where dropped until released), set each task's weight
    /// and gain, pause, resume, reset and change the speed. Closing the page
    /// leaves the run going; Ctrl-C (or --duration) ends it and writes its
    /// outputs as `run` does, with the targets as they were set.
    Live(LiveArgs),
    /// Run several specs on the first one's scenario and compare them.
    Compare {
        /// The RON specs.
        #[arg(required = true, num_args = 1..)]
        specs: Vec<PathBuf>,
        /// Output folder (default: out/compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a value in every spec (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Time a spec's closed loop with each backend and compare their answers with the dense one's.
    Bench {
        /// The RON spec.
        spec: PathBuf,
        /// Comma-separated backends (default: every one built in).
        #[arg(long, value_delimiter = ',', value_parser = backend)]
        solvers: Option<Vec<Backend>>,
        /// Ticks per backend (1 to 10⁷).
        #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=crate::scenario::MAX_TICKS as u64))]
        ticks: u64,
        /// Also write the report as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Override a spec value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Check a spec without running it.
    Check {
        /// The RON spec.
        spec: PathBuf,
        /// Override a spec value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Run the spec's controller as a ROS 2 node driving a robot through
    /// ros2_control's forward_velocity_controller (Ctrl-C sends the stop
    /// command, then exits).
    ///
    /// Each tick, at the spec's rate, it solves the stack from the latest
    /// sensor_msgs/JointState (joints matched by name) and publishes the joint
    /// velocities as std_msgs/Float64MultiArray. The controller's time is the
    /// wall clock from the first tick (`--clock wall`), or the joint states'
    /// stamps from the first one (`--clock stamps`, for simulated time: a
    /// tick runs when a later stamp arrives). Joint states older than
    /// --stale-ticks ticks, a joint missing from them, or a failed tick give
    /// the stop command. Each Track task takes targets as
    /// geometry_msgs/PoseStamped on ~/<stage>/<task>/target (frame_id empty or
    /// the task's reference frame); a spec with an admittance task takes
    /// geometry_msgs/WrenchStamped on ~/wrench (world frame); /diagnostics
    /// carries each stage's status and each task's residual, ~/phase the
    /// program's phase. The DDS domain is ROS_DOMAIN_ID (default 0).
    #[cfg(feature = "ros2")]
    Ros2 {
        /// The RON spec.
        spec: PathBuf,
        #[command(flatten)]
        node: crate::ros2::Ros2Options,
        /// Write what the node did (ticks, stop commands, refusals, latency percentiles) here as JSON when it stops.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Override a spec value (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Solve a QP given as JSON: minimise ½xᵀPx + qᵀx subject to l ≤ Ax ≤ u.
    SolveQp {
        /// {"P": [n rows of n], "q": [n], "A": [m rows of n], "l": [m], "u": [m]}; null = infinite bound.
        problem: PathBuf,
        /// The backend.
        #[arg(long, default_value = "dense", value_parser = backend)]
        solver: Backend,
        /// Give up after this many seconds (status `time_limit_reached`).
        #[arg(long, value_name = "SECONDS", value_parser = seconds)]
        time_limit: Option<std::time::Duration>,
    },
}

/// What `run` and `live` share: the spec, where its outputs go, its backend
/// and its overrides.
#[derive(clap::Args)]
pub(super) struct SpecRun {
    /// The RON spec.
    pub(super) spec: PathBuf,
    /// Output folder (default: out/<spec name>; `live`: out/<spec name>-live).
    #[arg(long)]
    pub(super) out: Option<PathBuf>,
    /// The QP backend, overriding the spec's.
    #[arg(long, value_parser = backend)]
    pub(super) solver: Option<Backend>,
    /// Override a spec value, e.g. --set scenario.duration=5 (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub(super) set: Vec<String>,
    /// Do not write replay.html.
    #[arg(long)]
    pub(super) no_replay: bool,
}

/// `qpstack run`'s arguments.
#[derive(clap::Args)]
pub(super) struct RunArgs {
    #[command(flatten)]
    pub(super) run: SpecRun,
    /// Replay the measured states (`t`, `q/<joint>`) of another run's
    /// timeseries.csv instead of integrating the command: the same states
    /// into two builds (scripts/same-answers).
    #[arg(long, value_name = "TIMESERIES_CSV")]
    pub(super) states: Option<PathBuf>,
}

/// `qpstack live`'s arguments.
#[derive(clap::Args)]
pub(super) struct LiveArgs {
    #[command(flatten)]
    pub(super) run: SpecRun,
    /// The port to serve the page on (default: a free one).
    #[arg(long, default_value_t = 0)]
    pub(super) port: u16,
    /// The address to serve on; anything but loopback lets other machines
    /// move the robot's targets.
    #[arg(long, default_value = "127.0.0.1")]
    pub(super) host: std::net::IpAddr,
    /// Times real time, from 0.05 to 20.
    #[arg(long, default_value_t = 1.0, value_parser = speed)]
    pub(super) speed: f64,
    /// End after this many seconds of controller time (default: at Ctrl-C).
    #[arg(long, value_name = "SECONDS", value_parser = seconds)]
    pub(super) duration: Option<std::time::Duration>,
}

/// A speed within the viewer's range.
pub(super) fn speed(text: &str) -> Result<f64, String> {
    let (lo, hi) = crate::viewer::SPEEDS;
    match text.parse::<f64>() {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        _ => Err(format!(
            "a speed is a number from {lo} to {hi}, got `{text}`"
        )),
    }
}

/// A positive, finite number of seconds.
pub(super) fn seconds(text: &str) -> Result<std::time::Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("`{text}` is not a number of seconds"))?;
    if !(s.is_finite() && s > 0.0) {
        return Err(format!(
            "a time limit is a finite number of seconds > 0, got {text}"
        ));
    }
    // Durations count whole nanoseconds: a shorter limit is 1 ns, not 0.
    std::time::Duration::try_from_secs_f64(s)
        .map(|d| d.max(std::time::Duration::from_nanos(1)))
        .map_err(|_| format!("a time limit of {text} s is longer than a duration can be"))
}

/// A backend named on the command line, built into this program.
pub(super) fn backend(name: &str) -> Result<Backend, String> {
    let b: Backend = name
        .parse()
        .map_err(|e: qpstack_solvers::BackendError| e.to_string())?;
    b.solver().map(|_| b).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_time_limit_below_a_nanosecond_is_one_nanosecond_and_nonsense_is_refused() {
        assert_eq!(seconds("1e-300"), Ok(Duration::from_nanos(1)));
        assert_eq!(seconds("0.25"), Ok(Duration::from_millis(250)));
        for bad in ["0", "-1", "inf", "NaN"] {
            assert!(
                seconds(bad)
                    .unwrap_err()
                    .contains("finite number of seconds > 0"),
                "{bad}"
            );
        }
        assert!(seconds("1e300")
            .unwrap_err()
            .contains("longer than a duration can be"));
        assert!(seconds("soon").unwrap_err().contains("not a number"));
    }
}
