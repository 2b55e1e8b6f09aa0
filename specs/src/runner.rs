//! The simulated closed loop around [`Controller`]: every tick, feed it the
//! scenario's wrench and the simulated joint positions, integrate the
//! command (explicit Euler), and record what [`crate::record`] lays out for
//! the spec. A tick whose solve fails sends the stop command (zero
//! velocity) and is counted.
//!
//! `timeseries.csv` is written as the run goes, and the summary is computed
//! from running statistics, so memory stays flat however long the run; the
//! figures are drawn from the rows kept in memory (see [`Timeseries`]). A
//! stop request (Ctrl-C in the program) ends the run at the end of a tick,
//! and what was run is written, marked `"complete": false`.

use crate::controller::Controller;
use crate::load::{LoadedSpec, SpecError};
use crate::motion::{MeteredJoint, MotionError, MotionMeter};
use crate::output::RunFolder;
pub use crate::record::Timeseries;
use crate::record::{RecordedTask, Recorder, Sample};
use crate::registry::Registry;
use crate::resolve::grasp_in;
use crate::scenario::Scenario;
pub use crate::summary::*;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::DVector;
use qpstack_core::numeric::nan_max;
use qpstack_solvers::Backend;
use std::collections::BTreeMap;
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

fn output_error(what: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        what: what.display().to_string(),
        reason: e.to_string(),
    }
}

/// The CSV file written as the run goes.
struct Stream {
    writer: csv::Writer<std::fs::File>,
    path: PathBuf,
}

impl Stream {
    fn new(dir: &Path, columns: &[String]) -> Result<Self, RunError> {
        let path = dir.join("timeseries.csv");
        let mut writer = csv::Writer::from_path(&path).map_err(|e| output_error(&path, e))?;
        writer
            .write_record(columns)
            .map_err(|e| output_error(&path, e))?;
        Ok(Self { writer, path })
    }

    fn row(&mut self, row: &[f64]) -> Result<(), RunError> {
        self.writer
            .write_record(row.iter().map(|v| format!("{v}")))
            .map_err(|e| output_error(&self.path, e))
    }

    fn finish(mut self) -> Result<(), RunError> {
        self.writer.flush().map_err(|e| output_error(&self.path, e))
    }
}

/// Runs `loaded`'s scenario as `options` say.
pub fn run(
    loaded: &LoadedSpec,
    registry: &Registry,
    options: &RunOptions,
) -> Result<RunOutput, RunError> {
    let spec = &loaded.spec;
    let scenario = Scenario::new(loaded, "run")?;
    let mut controller = Controller::from_spec(loaded, registry)?;
    if let Some(b) = options.backend {
        controller.set_backend(b)?;
    }
    let (dt, ticks) = (scenario.dt, scenario.ticks);
    let ticks = options.states.map_or(ticks, |s| ticks.min(s.t.len()));
    let n = controller.initial_positions().len();
    if let Some(bad) = options
        .states
        .and_then(|s| s.q.iter().position(|q| q.len() != n))
    {
        return Err(RunError::States(format!(
            "state {bad} has {} joint positions, the robot {n}",
            options.states.map_or(0, |s| s.q[bad].len())
        )));
    }
    let tree = controller.world().state.tree().clone();
    let grasp = match spec.grasp {
        Some(_) => Some(grasp_in(loaded, &tree, "grasp")?),
        None => None,
    };
    let mut recorder = Recorder::new(spec, &controller, grasp, scenario.has_wrench);
    let folder = options.out.map(RunFolder::create).transpose()?;
    let mut stream = match &folder {
        Some(f) => Some(Stream::new(f.path(), &recorder.names())?),
        None => None,
    };
    let scene = crate::replay::Scene::new(loaded, &controller)?;
    let robot = controller.world().robot_columns();
    let bar = if options.progress {
        let b = ProgressBar::new(ticks as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks ({eta})")
        {
            b.set_style(style);
        }
        b.set_message(spec.name.clone());
        b
    } else {
        ProgressBar::hidden()
    };
    let mut q = controller.initial_positions();
    let mut series = Timeseries::new(recorder.names());
    let mut columns = vec![Accumulator::default(); series.columns.len()];
    let (mut failed, mut first_failure, mut violations) = (0usize, None, 0usize);
    let (mut degraded, mut run_ticks) = (0usize, 0usize);
    let mut first_degradation = None;
    let mut tick_times = TickTimes::new();
    let mut disagreement = Accumulator::default();
    let tasks = recorder.tasks().to_vec();
    let mut last_reports: Vec<Option<(f64, Option<f64>, f64)>> = vec![None; tasks.len()];
    let mut max_residual = vec![0.0f64; tasks.len()];
    let mut positions = DVector::zeros(controller.world().width());
    let mut motion = MotionMeter::new(metered_joints(&controller));
    for k in 0..ticks {
        if options.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        let t = match options.states {
            Some(s) => {
                // The measured state, not the integrated one.
                q.as_mut_slice().copy_from_slice(&s.q[k]);
                s.t[k]
            }
            None => k as f64 * dt,
        };
        let h = scenario.wrench.at(t);
        let result = controller.step(q.as_slice(), t, Some(&h));
        let world = controller.world();
        let (v, tick) = match result {
            Ok(tick) => (tick.stack.velocities.clone(), Some(tick)),
            Err(e) => {
                failed += 1;
                first_failure.get_or_insert_with(|| format!("t = {t:.3} s: {e}"));
                if let (Some(f), true) = (&folder, failed <= 5) {
                    dump_failure(f.path(), k, &e)?;
                }
                (DVector::zeros(world.width()), None)
            }
        };
        world.positions_into(&mut positions);
        let phase = controller.program().map(|p| p.phase());
        let arms = recorder.arms(world, &v, phase);
        let sample = Sample {
            t,
            wrench: &h,
            world,
            positions: &positions,
            velocities: &v,
            tick: tick.as_ref(),
            phase,
            arms: arms.as_ref(),
        };
        let row = recorder.row(&sample);
        for (acc, x) in columns.iter_mut().zip(&row) {
            acc.add(*x);
        }
        if let Some(s) = &mut stream {
            s.row(&row)?;
        }
        series.push(row);
        for &(i, lo, hi) in recorder.limited() {
            let x = world.state.q()[i];
            if x < lo - 1e-9 || x > hi + 1e-9 {
                violations += 1;
            }
        }
        if let Some(tick) = &tick {
            disagreement.add(tick.stack.disagreement.unwrap_or(0.0));
            if let Some((stage, why)) = tick
                .stack
                .stages
                .iter()
                .find_map(|s| Some((&s.name, s.degraded.as_ref()?)))
            {
                degraded += 1;
                first_degradation
                    .get_or_insert_with(|| format!("t = {t:.3} s: stage `{stage}`, {why}"));
            }
            tick_times.push(tick.tick_time);
            for (i, task) in tasks.iter().enumerate() {
                let r = &tick.stack.stages[task.stage].tasks[task.index];
                let value = if r.value.len() == 1 {
                    r.value[0]
                } else {
                    r.value.norm()
                };
                last_reports[i] = Some((value, r.score, r.residual));
                max_residual[i] = nan_max(max_residual[i], r.residual);
            }
        }
        let command = v.rows(robot.start, robot.len());
        motion.push(&v.as_slice()[robot.clone()], dt)?;
        // Integrate the command (the robot's joints; the controller keeps χ).
        q += command * dt;
        run_ticks += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(s) = stream {
        s.finish()?;
    }
    let stats = |n: &str| {
        series
            .columns
            .iter()
            .position(|c| c == n)
            .and_then(|i| columns[i].stats())
    };
    let mut constraints = BTreeMap::new();
    let stages = controller.stack().stages();
    for (i, task) in tasks.iter().enumerate() {
        let shared = tasks.iter().filter(|t| t.name == task.name).count() > 1;
        let key = if shared {
            task.column.clone()
        } else {
            task.name.clone()
        };
        let desired = &stages[task.stage].constraints()[task.index].desired;
        let desired = if desired.len() == 1 {
            desired[0]
        } else {
            desired.norm()
        };
        let (value, score, residual) = last_reports[i].unwrap_or((f64::NAN, None, f64::NAN));
        constraints.insert(
            key,
            ConstraintEnd {
                final_value: value,
                desired,
                final_score: score,
                final_residual: residual,
                max_residual: max_residual[i],
                satisfied_at_end: residual <= 1e-3,
            },
        );
    }
    let paper = grasp.is_some();
    let shared = series.column("base_disagreement").is_some();
    let manipulability = match (stats("manipulability_left"), stats("manipulability_right")) {
        (Some(left), Some(right)) => Some(PerArm { left, right }),
        _ => None,
    };
    let closed_loop_error = match (
        stats("closed_loop_translation_error"),
        stats("closed_loop_rotation_error"),
    ) {
        (Some(t), Some(r)) => Some(ClosedLoopError {
            translation_max: t.max,
            rotation_max: r.max,
        }),
        _ => None,
    };
    let summary = Summary {
        spec: spec.name.clone(),
        solver: controller.backend_name().to_string(),
        ticks: run_ticks,
        dt,
        dual_arm_manipulability: stats("dual_arm_manipulability"),
        dual_arm_manipulability_translational: stats("dual_arm_manipulability_translational"),
        manipulability,
        closed_loop_error,
        constraints,
        base_command_disagreement: if shared {
            disagreement.stats().map(|s| MeanMax {
                mean: s.mean,
                max: s.max,
            })
        } else {
            None
        },
        max_command_change: motion.largest_change(),
        motion: motion.finish(),
        joint_limit_violations: violations,
        failed_ticks: failed,
        first_failure,
        degraded_ticks: degraded,
        first_degradation,
        tick_time_us: tick_times.percentiles(),
        complete: run_ticks == ticks,
        overrides: options.overrides.clone(),
        program: controller.program().map(|p| ProgramCourse {
            phases: p.phases().map(String::from).collect(),
            transitions: p.transitions().to_vec(),
            final_phase: p.phase_name().to_string(),
            finished: p.finished(),
            failure: p.failure().map(|e| e.to_string()),
        }),
    };
    let world = controller.world();
    let limits = world
        .robot_columns()
        .map(|i| {
            let (lo, hi) = recorder
                .limited()
                .iter()
                .find(|l| l.0 == i)
                .map_or((f64::NEG_INFINITY, f64::INFINITY), |&(_, lo, hi)| (lo, hi));
            (world.column_name(i), lo, hi, world.limits(i).velocity)
        })
        .collect();
    let mut output = RunOutput {
        summary,
        series,
        tasks,
        limits,
        grasp: paper,
        figures: Vec::new(),
        folder: None,
        scene,
    };
    if let Some(f) = folder {
        output.figures = write_outputs(f.path(), &output, !options.no_replay)?;
        output.folder = Some(f.commit()?);
    }
    Ok(output)
}

/// The robot's joints as the motion measures see them, each with the hard
/// velocity bound in force: the bound of the stage that solves it (its
/// `velocity_limits` fraction of the URDF's limit), the mean of the bounds
/// where several stages do (the command is the mean of theirs), none
/// (infinite) where a stage leaves it unbounded or none solves it.
fn metered_joints(controller: &Controller) -> Vec<MeteredJoint> {
    let world = controller.world();
    let stages = controller.stack().stages();
    world
        .robot_columns()
        .map(|c| {
            let (sum, n) = stages
                .iter()
                .filter_map(|s| {
                    let k = s.columns().iter().position(|&x| x == c)?;
                    s.bounds().get(k).map(|b| b.1)
                })
                .fold((0.0, 0usize), |(sum, n), b| (sum + b, n + 1));
            let bound = if n == 0 {
                f64::INFINITY
            } else {
                sum / n as f64
            };
            MeteredJoint {
                name: world.column_name(c),
                bound,
                linear: world.state.tree().variable_joint(c).spec.kind
                    == qpstack_core::JointKind::Prismatic,
            }
        })
        .collect()
}

/// Writes the QP of a failed solve as `failures/tick_K.json` (replay it
/// with `qpstack solve-qp`).
fn dump_failure(
    dir: &Path,
    tick: usize,
    e: &crate::controller::ControllerError,
) -> Result<(), RunError> {
    use qpstack_core::stage::StageError;
    if let crate::controller::ControllerError::Stage(StageError::Solve { source, .. }) = e {
        let folder = dir.join("failures");
        std::fs::create_dir_all(&folder).map_err(|e| output_error(&folder, e))?;
        let path = folder.join(format!("tick_{tick}.json"));
        std::fs::write(
            &path,
            crate::problem_file::problem_to_json(source.problem()),
        )
        .map_err(|e| output_error(&path, e))?;
    }
    Ok(())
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
