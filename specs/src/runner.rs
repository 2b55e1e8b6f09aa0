//! A spec's scenario run to its end ([`run`], a [`Simulation`] stepped
//! tick by tick), what a run produced ([`RunOutput`]) and its outputs:
//! `timeseries.csv` (written as the run goes), `summary.json`, the figures
//! and `replay.html`. A stop request (Ctrl-C in the program) ends the run
//! at the end of a tick, and what was run is written, marked
//! `"complete": false`.

use crate::load::{LoadedSpec, SpecError};
use crate::motion::MotionError;
use crate::record::RecordedTask;
pub use crate::record::Timeseries;
use crate::registry::Registry;
use crate::simulation::Simulation;
pub use crate::summary::*;
use indicatif::{ProgressBar, ProgressStyle};
use qpstack_solvers::Backend;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why a run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The spec is wrong.
    #[error("{0}")]
    Spec(#[from] SpecError),
    /// The backend asked for is not built in.
    #[error("{0}")]
    Backend(#[from] crate::controller::ControllerError),
    /// The motion measures could not take the command in.
    #[error("{0}")]
    Motion(#[from] MotionError),
    /// The measured states to replay could not be read.
    #[error("{0}")]
    States(String),
    /// An output could not be written.
    #[error("cannot write {what}: {reason}")]
    Output {
        /// Which output.
        what: String,
        /// Why.
        reason: String,
    },
}

/// How to run a spec; `RunOptions::default()` runs it as written, in memory only.
#[derive(Debug, Clone, Default)]
pub struct RunOptions<'a> {
    /// A backend instead of the spec's.
    pub backend: Option<Backend>,
    /// Write the outputs into this folder (made fresh, moved into place at the end).
    pub out: Option<&'a Path>,
    /// Show a progress bar.
    pub progress: bool,
    /// When this turns true the run stops at the end of the tick.
    pub stop: Option<&'a AtomicBool>,
    /// The overrides the spec was loaded with, recorded in the summary.
    pub overrides: Vec<String>,
    /// Leave out `replay.html` (`run --no-replay`).
    pub no_replay: bool,
    /// Feed the controller these measured states instead of integrating
    /// its command (`run --states`): each tick's time and joint positions.
    pub states: Option<&'a States>,
}

/// Measured states to replay: per tick, the time and the robot's joint
/// positions, read from the `t` and `q/<joint>` columns of a run's
/// `timeseries.csv` ([`States::read`]).
#[derive(Debug, Clone, PartialEq)]
pub struct States {
    /// Each tick's time (s).
    pub t: Vec<f64>,
    /// Each tick's joint positions, in the controller's `q` order.
    pub q: Vec<Vec<f64>>,
}

impl States {
    /// The states in `path` for the joints `joints` (in `q` order).
    pub fn read(path: &Path, joints: &[String]) -> Result<Self, RunError> {
        let bad = |e: String| RunError::States(format!("{}: {e}", path.display()));
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let head = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        let column = |name: &str| {
            head.iter().position(|h| h == name).ok_or_else(|| {
                bad(format!(
                    "no column `{name}` (a run's timeseries.csv has one)"
                ))
            })
        };
        let t_at = column("t")?;
        let q_at: Vec<usize> = joints
            .iter()
            .map(|j| column(&format!("q/{j}")))
            .collect::<Result<_, _>>()?;
        let mut states = Self {
            t: Vec::new(),
            q: Vec::new(),
        };
        for (row, record) in reader.records().enumerate() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            let number = |i: usize| {
                record
                    .get(i)
                    .and_then(|v| v.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "line {}: `{}` is not a finite number",
                            row + 2,
                            &head[i]
                        ))
                    })
            };
            states.t.push(number(t_at)?);
            states
                .q
                .push(q_at.iter().map(|&i| number(i)).collect::<Result<_, _>>()?);
        }
        if states.t.is_empty() {
            return Err(bad("no ticks".into()));
        }
        Ok(states)
    }
}

/// What a run produced.
pub struct RunOutput {
    /// The summary (also in `summary.json`).
    pub summary: Summary,
    /// The time series kept in memory (every tick in `timeseries.csv`).
    pub series: Timeseries,
    /// The tasks recorded, in column order.
    pub tasks: Vec<RecordedTask>,
    /// Every robot variable `(name, soft lower, soft upper, velocity
    /// limit)`, for the joint plots; a limit it does not have is infinite.
    pub limits: Vec<(String, f64, f64, f64)>,
    /// Whether the spec has a grasp (the paper's figures apply).
    pub grasp: bool,
    /// The figures written (their file stems), once the outputs are.
    pub figures: Vec<&'static str>,
    /// Where the outputs are, once written.
    pub folder: Option<PathBuf>,
    /// What the replay draws: the robot's tree and the spec's geometry.
    pub scene: crate::replay::Scene,
}

/// An output that could not be written, and why.
pub(crate) fn output_error(what: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        what: what.display().to_string(),
        reason: e.to_string(),
    }
}

/// Runs `loaded`'s scenario as `options` say: a [`Simulation`] stepped to
/// its end, or until `options.stop` turns true.
pub fn run(
    loaded: &LoadedSpec,
    registry: &Registry,
    options: &RunOptions,
) -> Result<RunOutput, RunError> {
    let mut simulation = Simulation::new(loaded, registry, options)?;
    let bar = if options.progress {
        let b = ProgressBar::new(simulation.ticks().unwrap_or(0) as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks ({eta})")
        {
            b.set_style(style);
        }
        b.set_message(loaded.spec.name.clone());
        b
    } else {
        ProgressBar::hidden()
    };
    while !simulation.done() {
        if options.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        simulation.step()?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    simulation.finish()
}

/// Writes `summary.json` (via a temporary file and a rename, so it is never
/// half-written), the figures and, if `replay`, `replay.html` into `dir`;
/// returns the figures' stems. `timeseries.csv` is already there, written
/// as the run went.
pub fn write_outputs(
    dir: &Path,
    output: &RunOutput,
    replay: bool,
) -> Result<Vec<&'static str>, RunError> {
    let figures = crate::plots::plot_run(
        dir,
        &output.summary.spec,
        &output.series,
        &output.tasks,
        &output.limits,
        output.grasp,
        &output
            .summary
            .program
            .iter()
            .flat_map(|p| &p.transitions)
            .map(|t| (t.time, t.to.clone()))
            .collect::<Vec<_>>(),
    )
    .map_err(|e| output_error(dir, e))?;
    if replay {
        crate::replay::write(dir, output)?;
    }
    let summary = dir.join("summary.json");
    write_atomically(
        &summary,
        &serde_json::to_string_pretty(&output.summary).map_err(|e| output_error(&summary, e))?,
    )?;
    Ok(figures)
}

/// Writes `text` to `path` through a temporary file in the same folder.
pub fn write_atomically(path: &Path, text: &str) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| output_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| output_error(path, e))
}
