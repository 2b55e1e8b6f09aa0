//! The one simulated closed loop around [`Controller`], a tick at a time:
//! feed it the scenario's wrench and the simulated joint positions (or a
//! recorded run's measured ones), integrate the command (explicit Euler),
//! and record what [`crate::record`] lays out for the spec. A tick whose
//! solve fails sends the stop command (zero velocity) and is counted.
//!
//! [`crate::runner::run`] drives it to the scenario's end; `qpstack live`
//! drives it in real time and changes the controller's targets, weights and
//! gains between ticks. `timeseries.csv` is written as the loop goes and the
//! summary is computed from running statistics, so memory stays flat
//! however long the loop runs.

use crate::controller::{Controller, ControllerError, Tick};
use crate::load::LoadedSpec;
use crate::motion::{MeteredJoint, MotionMeter};
use crate::output::RunFolder;
use crate::output::{output_error, RunError};
use crate::record::{RecordedTask, Recorder, Sample, Timeseries};
use crate::registry::Registry;
use crate::resolve::grasp_in;
use crate::scenario::{Scenario, States};
use crate::scene::Scene;
use crate::summary::{
    Accumulator, ClosedLoopError, ConstraintEnd, MeanMax, PerArm, ProgramCourse, Summary, TickTimes,
};
use nalgebra::DVector;
use qpstack_core::numeric::nan_max;
use qpstack_core::Grasp;
use qpstack_solvers::Backend;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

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
    pub scene: crate::scene::Scene,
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

/// What the summary counts as the loop goes.
struct Tally {
    columns: Vec<Accumulator>,
    failed: usize,
    first_failure: Option<String>,
    violations: usize,
    degraded: usize,
    first_degradation: Option<String>,
    tick_times: TickTimes,
    disagreement: Accumulator,
    /// Each recorded task's last `(value, score, residual)`.
    last_reports: Vec<Option<(f64, Option<f64>, f64)>>,
    max_residual: Vec<f64>,
}

impl Tally {
    fn new(columns: usize, tasks: usize) -> Self {
        Self {
            columns: vec![Accumulator::default(); columns],
            failed: 0,
            first_failure: None,
            violations: 0,
            degraded: 0,
            first_degradation: None,
            tick_times: TickTimes::new(),
            disagreement: Accumulator::default(),
            last_reports: vec![None; tasks],
            max_residual: vec![0.0; tasks],
        }
    }

    /// Takes in a tick that reached its solve.
    fn solved(&mut self, t: f64, tick: &Tick, tasks: &[RecordedTask]) {
        self.disagreement
            .add(tick.stack.disagreement.unwrap_or(0.0));
        if let Some((stage, why)) = tick
            .stack
            .stages
            .iter()
            .find_map(|s| Some((&s.name, s.degraded.as_ref()?)))
        {
            self.degraded += 1;
            self.first_degradation
                .get_or_insert_with(|| format!("t = {t:.3} s: stage `{stage}`, {why}"));
        }
        self.tick_times.push(tick.tick_time);
        for (i, task) in tasks.iter().enumerate() {
            let r = &tick.stack.stages[task.stage].tasks[task.index];
            let value = if r.value.len() == 1 {
                r.value[0]
            } else {
                r.value.norm()
            };
            self.last_reports[i] = Some((value, r.score, r.residual));
            self.max_residual[i] = nan_max(self.max_residual[i], r.residual);
        }
    }
}

/// A spec's scenario as a closed loop, stepped a tick at a time; see the
/// module docs.
pub struct Simulation<'a> {
    loaded: &'a LoadedSpec,
    options: RunOptions<'a>,
    scenario: Scenario,
    controller: Controller,
    grasp: Option<Grasp>,
    recorder: Recorder,
    tasks: Vec<RecordedTask>,
    folder: Option<RunFolder>,
    stream: Option<Stream>,
    scene: Scene,
    /// The simulated joint positions.
    q: DVector<f64>,
    series: Timeseries,
    tally: Tally,
    /// Every variable's position `[q; χ]`, refreshed each tick.
    positions: DVector<f64>,
    motion: MotionMeter,
    /// The ticks to run; none: until the driver stops.
    ticks: Option<usize>,
    run_ticks: usize,
    /// The last tick's outcome (none when it failed).
    last: Option<Tick>,
}

impl<'a> Simulation<'a> {
    /// `loaded`'s scenario, as `options` say, ready for its first tick.
    pub fn new(
        loaded: &'a LoadedSpec,
        registry: &Registry,
        options: &RunOptions<'a>,
    ) -> Result<Self, RunError> {
        let spec = &loaded.spec;
        let scenario = Scenario::new(loaded, "run")?;
        let mut controller = Controller::from_spec(loaded, registry)?;
        if let Some(b) = options.backend {
            controller.set_backend(b)?;
        }
        let ticks = options
            .states
            .map_or(scenario.ticks, |s| scenario.ticks.min(s.t.len()));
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
        let recorder = Recorder::new(spec, &controller, grasp, scenario.has_wrench);
        let folder = options.out.map(RunFolder::create).transpose()?;
        let stream = match &folder {
            Some(f) => Some(Stream::new(f.path(), &recorder.names())?),
            None => None,
        };
        let scene = Scene::new(loaded, &controller)?;
        let series = Timeseries::new(recorder.names());
        let tasks = recorder.tasks().to_vec();
        Ok(Self {
            loaded,
            options: options.clone(),
            q: controller.initial_positions(),
            tally: Tally::new(series.columns.len(), tasks.len()),
            positions: DVector::zeros(controller.world().width()),
            motion: MotionMeter::new(metered_joints(&controller)),
            scenario,
            controller,
            grasp,
            recorder,
            tasks,
            folder,
            stream,
            scene,
            series,
            ticks: Some(ticks),
            run_ticks: 0,
            last: None,
        })
    }

    /// Runs until the driver stops instead of to the scenario's end (the
    /// summary then calls the run complete whenever it ends).
    pub fn until_stopped(mut self) -> Self {
        if self.options.states.is_none() {
            self.ticks = None;
        }
        self
    }

    /// The ticks the scenario asks for; none: until stopped.
    pub fn ticks(&self) -> Option<usize> {
        self.ticks
    }

    /// Whether every tick asked for has run.
    pub fn done(&self) -> bool {
        self.ticks.is_some_and(|n| self.run_ticks >= n)
    }

    /// The tick period (s).
    pub fn dt(&self) -> f64 {
        self.scenario.dt
    }

    /// The next tick's time (s).
    pub fn time(&self) -> f64 {
        match self.options.states {
            Some(s) => s.t.get(self.run_ticks).copied().unwrap_or(f64::NAN),
            None => self.run_ticks as f64 * self.scenario.dt,
        }
    }

    /// The controller, to read between ticks.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, to change its targets, weights and gains between
    /// ticks.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The last tick's outcome; none before the first and after a failed one.
    pub fn last_tick(&self) -> Option<&Tick> {
        self.last.as_ref()
    }

    /// What the replay draws.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// One tick: solve, record, integrate. A failed solve is counted and
    /// stops the robot for the tick; only an output that cannot be written
    /// or a command the motion measures refuse is an error.
    pub fn step(&mut self) -> Result<(), RunError> {
        let k = self.run_ticks;
        let dt = self.scenario.dt;
        let t = match self.options.states {
            Some(s) => {
                // The measured state, not the integrated one.
                self.q.as_mut_slice().copy_from_slice(&s.q[k]);
                s.t[k]
            }
            None => k as f64 * dt,
        };
        let h = self.scenario.wrench.at(t);
        let result = self.controller.step(self.q.as_slice(), t, Some(&h));
        let world = self.controller.world();
        let (v, tick) = match result {
            Ok(tick) => (tick.stack.velocities.clone(), Some(tick)),
            Err(e) => {
                self.tally.failed += 1;
                self.tally
                    .first_failure
                    .get_or_insert_with(|| format!("t = {t:.3} s: {e}"));
                if let (Some(f), true) = (&self.folder, self.tally.failed <= 5) {
                    dump_failure(f.path(), k, &e)?;
                }
                (DVector::zeros(world.width()), None)
            }
        };
        world.positions_into(&mut self.positions);
        let phase = self.controller.program().map(|p| p.phase());
        let arms = self.recorder.arms(world, &v, phase);
        let sample = Sample {
            t,
            wrench: &h,
            world,
            positions: &self.positions,
            velocities: &v,
            tick: tick.as_ref(),
            phase,
            arms: arms.as_ref(),
        };
        let row = self.recorder.row(&sample);
        for (acc, x) in self.tally.columns.iter_mut().zip(&row) {
            acc.add(*x);
        }
        if let Some(s) = &mut self.stream {
            s.row(&row)?;
        }
        self.series.push(row);
        for &(i, lo, hi) in self.recorder.limited() {
            let x = world.state.q()[i];
            if x < lo - 1e-9 || x > hi + 1e-9 {
                self.tally.violations += 1;
            }
        }
        if let Some(tick) = &tick {
            self.tally.solved(t, tick, &self.tasks);
        }
        let robot = world.robot_columns();
        let command = v.rows(robot.start, robot.len());
        self.motion.push(&v.as_slice()[robot.clone()], dt)?;
        // Integrate the command (the robot's joints; the controller keeps χ).
        self.q += command * dt;
        self.run_ticks += 1;
        self.last = tick;
        Ok(())
    }

    /// Ends the loop: what it produced, and the folder its outputs go to
    /// when asked for ([`crate::runner::conclude`] writes them there).
    pub fn finish(mut self) -> Result<(RunOutput, Option<RunFolder>), RunError> {
        if let Some(s) = self.stream.take() {
            s.finish()?;
        }
        let summary = self.summary();
        let world = self.controller.world();
        let limits = world
            .robot_columns()
            .map(|i| {
                let (lo, hi) = self
                    .recorder
                    .limited()
                    .iter()
                    .find(|l| l.0 == i)
                    .map_or((f64::NEG_INFINITY, f64::INFINITY), |&(_, lo, hi)| (lo, hi));
                (world.column_name(i), lo, hi, world.limits(i).velocity)
            })
            .collect();
        let output = RunOutput {
            summary,
            series: self.series,
            tasks: self.tasks,
            limits,
            grasp: self.grasp.is_some(),
            figures: Vec::new(),
            folder: None,
            scene: self.scene,
        };
        Ok((output, self.folder.take()))
    }

    /// Whether the outputs include `replay.html`.
    pub fn replay(&self) -> bool {
        !self.options.no_replay
    }

    /// `summary.json` of the ticks run so far.
    fn summary(&mut self) -> Summary {
        let series = &self.series;
        let tally = &self.tally;
        let stats = |n: &str| {
            series
                .columns
                .iter()
                .position(|c| c == n)
                .and_then(|i| tally.columns[i].stats())
        };
        let tasks = &self.tasks;
        let mut constraints = BTreeMap::new();
        let stages = self.controller.stack().stages();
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
            let (value, score, residual) =
                tally.last_reports[i].unwrap_or((f64::NAN, None, f64::NAN));
            constraints.insert(
                key,
                ConstraintEnd {
                    final_value: value,
                    desired,
                    final_score: score,
                    final_residual: residual,
                    max_residual: tally.max_residual[i],
                    satisfied_at_end: residual <= 1e-3,
                },
            );
        }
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
        Summary {
            spec: self.loaded.spec.name.clone(),
            solver: self.controller.backend_name().to_string(),
            ticks: self.run_ticks,
            dt: self.scenario.dt,
            dual_arm_manipulability: stats("dual_arm_manipulability"),
            dual_arm_manipulability_translational: stats("dual_arm_manipulability_translational"),
            manipulability,
            closed_loop_error,
            constraints,
            base_command_disagreement: if shared {
                tally.disagreement.stats().map(|s| MeanMax {
                    mean: s.mean,
                    max: s.max,
                })
            } else {
                None
            },
            max_command_change: self.motion.largest_change(),
            motion: self.motion.finish(),
            joint_limit_violations: tally.violations,
            failed_ticks: tally.failed,
            first_failure: tally.first_failure.clone(),
            degraded_ticks: tally.degraded,
            first_degradation: tally.first_degradation.clone(),
            tick_time_us: tally.tick_times.percentiles(),
            complete: self.ticks.is_none_or(|n| self.run_ticks == n),
            overrides: self.options.overrides.clone(),
            program: self.controller.program().map(|p| ProgramCourse {
                phases: p.phases().map(String::from).collect(),
                transitions: p.transitions().to_vec(),
                final_phase: p.phase_name().to_string(),
                finished: p.finished(),
                failure: p.failure().map(|e| e.to_string()),
            }),
        }
    }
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
fn dump_failure(dir: &Path, tick: usize, e: &ControllerError) -> Result<(), RunError> {
    use qpstack_core::stage::StageError;
    if let ControllerError::Stage(StageError::Solve { source, .. }) = e {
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
