//! The simulated closed loop around [`Controller`]: every tick, feed it the
//! scenario's wrench and the simulated joint positions, integrate the
//! command (explicit Euler), and record what the paper plots. A tick whose
//! solve fails sends the stop command (zero velocity) and is counted.

use crate::controller::Controller;
use crate::load::{LoadedSpec, SpecError};
use crate::metrics::DualArm;
use crate::plots::{figure, Panel};
use crate::registry::Registry;
use crate::scenario::WrenchInput;
use crate::spec::TaskKind;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::DVector;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Why a run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The spec is wrong.
    #[error("{0}")]
    Spec(#[from] SpecError),
    /// An output could not be written.
    #[error("cannot write {what}: {reason}")]
    Output {
        /// Which output.
        what: String,
        /// Why.
        reason: String,
    },
}

/// One column per recorded quantity, one row per tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Timeseries {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, each as long as `columns`.
    pub rows: Vec<Vec<f64>>,
}

impl Timeseries {
    /// The values of column `name`.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }

    /// Columns whose names end with `suffix`.
    pub fn ending_with(&self, suffix: &str) -> Vec<(String, Vec<f64>)> {
        self.columns
            .iter()
            .filter(|c| c.ends_with(suffix))
            .filter_map(|c| Some((c.trim_end_matches(suffix).to_string(), self.column(c)?)))
            .collect()
    }
}

/// `{mean, std, min, max}` of a series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Stats {
    /// The statistics of `v` (zeros for an empty series).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self {
                mean: 0.0,
                std: 0.0,
                min: 0.0,
                max: 0.0,
            };
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Self {
            mean,
            std: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// `{p50, p99, max}` in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// The nearest-rank percentiles `ps` (fractions) of `v`; 0 for an empty `v`.
pub fn percentiles<const N: usize>(v: &[f64], ps: [f64; N]) -> [f64; N] {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    ps.map(|p| {
        s.get(((s.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(0.0)
    })
}

impl Percentiles {
    /// Percentiles of `v` (nearest rank).
    pub fn of(v: &[f64]) -> Self {
        let [p50, p99, max] = percentiles(v, [0.5, 0.99, 1.0]);
        Self { p50, p99, max }
    }
}

/// Per-arm manipulability statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PerArm {
    /// Arm 1 (the grasp's `left`).
    pub left: Stats,
    /// Arm 2.
    pub right: Stats,
}

/// The closed-loop error's maxima.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClosedLoopError {
    /// m.
    pub translation_max: f64,
    /// rad.
    pub rotation_max: f64,
}

/// A constraint at the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ConstraintEnd {
    /// `γ` (a scalar task's value, else the norm).
    pub final_value: f64,
    /// `‖w ν‖`.
    pub final_score: f64,
    /// Whether `γ ⋈ γ_d` holds to 1e-3.
    pub satisfied_at_end: bool,
}

/// `{mean, max}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanMax {
    /// Mean.
    pub mean: f64,
    /// Maximum.
    pub max: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The spec's name.
    pub spec: String,
    /// The backend.
    pub solver: String,
    /// Ticks run.
    pub ticks: usize,
    /// Tick period (s).
    pub dt: f64,
    /// (12), 6-D.
    pub dual_arm_manipulability: Stats,
    /// (12), translational.
    pub dual_arm_manipulability_translational: Stats,
    /// (9) per arm.
    pub manipulability: PerArm,
    /// Closed-loop error.
    pub closed_loop_error: ClosedLoopError,
    /// Per task name (`stage/task` where two stages share a name).
    pub constraints: BTreeMap<String, ConstraintEnd>,
    /// Difference between base commands (0 with one base command).
    pub base_command_disagreement: MeanMax,
    /// Ticks × joints outside their soft limits.
    pub joint_limit_violations: usize,
    /// Ticks whose solve failed (the robot was stopped).
    pub failed_ticks: usize,
    /// The first failure, if any.
    pub first_failure: Option<String>,
    /// Ticks where a lower priority level failed and the higher levels' solution was sent.
    pub degraded_ticks: usize,
    /// Whole-tick time.
    pub tick_time_us: Percentiles,
}

/// What a run produced.
pub struct RunOutput {
    /// The summary (also in `summary.json`).
    pub summary: Summary,
    /// The time series (also in `timeseries.csv`).
    pub series: Timeseries,
}

/// Runs `loaded`'s scenario; writes its outputs into `out` if given.
pub fn run(
    loaded: &LoadedSpec,
    registry: &Registry,
    out: Option<&Path>,
    progress: bool,
) -> Result<RunOutput, RunError> {
    let spec = &loaded.spec;
    let mut controller = Controller::new(loaded, registry)?;
    let wrench = WrenchInput::new(loaded)?;
    let rate = spec.scenario.rate;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(rate) || !positive(spec.scenario.duration) {
        return Err(loaded
            .error(
                "scenario",
                "`rate` and `duration` must be finite numbers > 0".into(),
                None,
            )
            .into());
    }
    let dt = 1.0 / rate;
    let ticks = (spec.scenario.duration * rate).round() as usize;
    let world0 = controller.world().clone();
    let tree = world0.state.tree().clone();
    let dof = tree.dof();
    let dual = controller.grasp().map(|g| DualArm::new(&world0, g));
    let limited: Vec<(usize, f64, f64)> = (0..dof)
        .filter_map(|i| {
            let l = tree.variable_joint(i).spec.limits;
            (l.soft_lower.is_finite() && l.soft_upper.is_finite()).then_some((
                i,
                l.soft_lower,
                l.soft_upper,
            ))
        })
        .collect();
    // Task columns, and which tasks are obstacles (their distance is recorded too).
    let mut task_names = Vec::new();
    for st in &spec.stages {
        for t in &st.tasks {
            let obstacle = matches!(t.kind, TaskKind::Obstacle { .. });
            task_names.push((format!("{}/{}", st.name, t.name), obstacle));
        }
    }
    let mut columns: Vec<String> = [
        "t",
        "h_fx",
        "h_fy",
        "h_fz",
        "h_tx",
        "h_ty",
        "h_tz",
        "manipulability_left",
        "manipulability_right",
        "dual_arm_manipulability",
        "dual_arm_manipulability_translational",
        "j1_qdot1_spatial",
        "j2_qdot2_spatial",
        "j1_qdot1_origin",
        "j2_qdot2_origin",
        "closed_loop_translation_error",
        "closed_loop_rotation_error",
        "height_left",
        "height_right",
        "base_speed",
        "chi_dot_norm",
        "base_disagreement",
        "joint_limit_margin",
        "failed",
        "degraded",
        "kinematics_us",
        "tick_us",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for (name, obstacle) in &task_names {
        columns.push(format!("{name}/value"));
        columns.push(format!("{name}/score"));
        columns.push(format!("{name}/residual"));
        if *obstacle {
            columns.push(format!("{name}/distance"));
        }
    }
    for st in &spec.stages {
        columns.push(format!("{}/solve_us", st.name));
    }
    let bar = if progress {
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
    let mut series = Timeseries {
        columns,
        rows: Vec::with_capacity(ticks),
    };
    let (mut failed, mut first_failure, mut violations) = (0usize, None, 0usize);
    let mut degraded = 0usize;
    let mut tick_us = Vec::with_capacity(ticks);
    let mut disagreement = Vec::with_capacity(ticks);
    let mut last_reports: Vec<Option<(f64, f64, f64)>> = vec![None; task_names.len()];
    let grasp = controller.grasp();
    for k in 0..ticks {
        let t = k as f64 * dt;
        let h = wrench.at(t);
        let result = controller.step(q.as_slice(), &h, t);
        let world = controller.world();
        let width = world.width();
        let mut row = vec![t];
        row.extend(h.iter());
        let (v, tick) = match result {
            Ok(tick) => (tick.stack.velocities.clone(), Some(tick)),
            Err(e) => {
                failed += 1;
                first_failure.get_or_insert_with(|| format!("t = {t:.3} s: {e}"));
                if let (Some(dir), true) = (out, failed <= 5) {
                    dump_failure(dir, k, &e)?;
                }
                (DVector::zeros(width), None)
            }
        };
        let m = dual.as_ref().map(|d| d.measure(world, &v));
        let get = |f: fn(&crate::metrics::ArmMeasures) -> f64| m.as_ref().map_or(f64::NAN, f);
        row.extend([
            get(|m| m.left),
            get(|m| m.right),
            get(|m| m.dual),
            get(|m| m.dual_translational),
            get(|m| m.left_speed_spatial),
            get(|m| m.right_speed_spatial),
            get(|m| m.left_speed_origin),
            get(|m| m.right_speed_origin),
            get(|m| m.closed_loop_translation),
            get(|m| m.closed_loop_rotation),
        ]);
        let root = tree.root();
        let height = |e| world.state.relative_pose(root, e).translation.z;
        row.push(grasp.map_or(f64::NAN, |g| height(g.e1)));
        row.push(grasp.map_or(f64::NAN, |g| height(g.e2)));
        row.push((v[0].powi(2) + v[1].powi(2)).sqrt());
        row.push(v.rows(dof, width - dof).norm());
        let d = tick.as_ref().map_or(0.0, |t| t.stack.disagreement);
        disagreement.push(d);
        row.push(d);
        let mut margin = f64::INFINITY;
        for &(i, lo, hi) in &limited {
            let x = world.state.q()[i];
            margin = margin.min(x - lo).min(hi - x);
            if x < lo - 1e-9 || x > hi + 1e-9 {
                violations += 1;
            }
        }
        row.push(margin);
        row.push(if tick.is_some() { 0.0 } else { 1.0 });
        let is_degraded = tick
            .as_ref()
            .is_some_and(|t| t.stack.stages.iter().any(|s| s.degraded.is_some()));
        degraded += usize::from(is_degraded);
        row.push(if is_degraded { 1.0 } else { 0.0 });
        row.push(
            tick.as_ref()
                .map_or(f64::NAN, |t| t.kinematics_time.as_secs_f64() * 1e6),
        );
        let us = tick
            .as_ref()
            .map_or(f64::NAN, |t| t.tick_time.as_secs_f64() * 1e6);
        if us.is_finite() {
            tick_us.push(us);
        }
        row.push(us);
        let mut index = 0;
        for (s, st) in spec.stages.iter().enumerate() {
            for task in &st.tasks {
                let report = tick
                    .as_ref()
                    .and_then(|tk| tk.stack.stages[s].task(&task.name));
                let obstacle = task_names[index].1;
                match report {
                    Some(r) => {
                        let value = if r.value.len() == 1 {
                            r.value[0]
                        } else {
                            r.value.norm()
                        };
                        row.extend([value, r.score, r.residual]);
                        if obstacle {
                            row.push(value.max(0.0).sqrt());
                        }
                        last_reports[index] = Some((value, r.score, r.residual));
                    }
                    None => {
                        row.extend([f64::NAN; 3]);
                        if obstacle {
                            row.push(f64::NAN);
                        }
                    }
                }
                index += 1;
            }
        }
        for (s, _) in spec.stages.iter().enumerate() {
            row.push(tick.as_ref().map_or(f64::NAN, |t| {
                t.stack.stages[s].solve_time().as_secs_f64() * 1e6
            }));
        }
        series.rows.push(row);
        // Integrate the command (the robot's joints; the controller keeps χ).
        let qd = v.rows(0, dof);
        q += qd * dt;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let col = |n: &str| series.column(n).unwrap_or_default();
    let finite = |v: Vec<f64>| -> Vec<f64> { v.into_iter().filter(|x| x.is_finite()).collect() };
    let mut constraints = BTreeMap::new();
    for (i, (name, _)) in task_names.iter().enumerate() {
        let task = name.split_once('/').map_or(name.as_str(), |(_, t)| t);
        let shared = task_names
            .iter()
            .filter(|(n, _)| n.split_once('/').map(|x| x.1) == Some(task))
            .count()
            > 1;
        let key = if shared {
            name.clone()
        } else {
            task.to_string()
        };
        let (value, score, residual) = last_reports[i].unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        constraints.insert(
            key,
            ConstraintEnd {
                final_value: value,
                final_score: score,
                satisfied_at_end: residual <= 1e-3,
            },
        );
    }
    let summary = Summary {
        spec: spec.name.clone(),
        solver: controller.backend_name().to_string(),
        ticks,
        dt,
        dual_arm_manipulability: Stats::of(&finite(col("dual_arm_manipulability"))),
        dual_arm_manipulability_translational: Stats::of(&finite(col(
            "dual_arm_manipulability_translational",
        ))),
        manipulability: PerArm {
            left: Stats::of(&finite(col("manipulability_left"))),
            right: Stats::of(&finite(col("manipulability_right"))),
        },
        closed_loop_error: ClosedLoopError {
            translation_max: Stats::of(&finite(col("closed_loop_translation_error"))).max,
            rotation_max: Stats::of(&finite(col("closed_loop_rotation_error"))).max,
        },
        constraints,
        base_command_disagreement: MeanMax {
            mean: Stats::of(&disagreement).mean,
            max: Stats::of(&disagreement).max,
        },
        joint_limit_violations: violations,
        failed_ticks: failed,
        first_failure,
        degraded_ticks: degraded,
        tick_time_us: Percentiles::of(&tick_us),
    };
    let output = RunOutput { summary, series };
    if let Some(dir) = out {
        write_outputs(dir, &output)?;
    }
    Ok(output)
}

/// Writes the QP of a failed solve as `failures/tick_K.json` (replay it
/// with `qpstack solve-qp`).
fn dump_failure(
    dir: &Path,
    tick: usize,
    e: &crate::controller::ControllerError,
) -> Result<(), RunError> {
    use qpstack_core::stage::StageError;
    use qpstack_core::SolveError;
    if let crate::controller::ControllerError::Stage(StageError::Solve { source, .. }) = e {
        let (SolveError::Infeasible { problem, .. }
        | SolveError::Unbounded { problem, .. }
        | SolveError::Failed { problem, .. }) = source;
        let folder = dir.join("failures");
        std::fs::create_dir_all(&folder).map_err(|e| output_error(&folder, e))?;
        let path = folder.join(format!("tick_{tick}.json"));
        std::fs::write(&path, crate::problem_file::problem_to_json(problem))
            .map_err(|e| output_error(&path, e))?;
    }
    Ok(())
}

fn output_error(what: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        what: what.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes `timeseries.csv`, `summary.json` (via a temporary file and a
/// rename, so it is never half-written) and the figures into `dir`.
pub fn write_outputs(dir: &Path, output: &RunOutput) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(|e| output_error(dir, e))?;
    let csv_path = dir.join("timeseries.csv");
    let mut w = csv::Writer::from_path(&csv_path).map_err(|e| output_error(&csv_path, e))?;
    w.write_record(&output.series.columns)
        .map_err(|e| output_error(&csv_path, e))?;
    for r in &output.series.rows {
        w.write_record(r.iter().map(|v| format!("{v}")))
            .map_err(|e| output_error(&csv_path, e))?;
    }
    w.flush().map_err(|e| output_error(&csv_path, e))?;
    plot_run(dir, &output.series, &output.summary.spec).map_err(|e| output_error(dir, e))?;
    let summary = dir.join("summary.json");
    write_atomically(
        &summary,
        &serde_json::to_string_pretty(&output.summary).map_err(|e| output_error(&summary, e))?,
    )
}

/// Writes `text` to `path` through a temporary file in the same folder.
pub fn write_atomically(path: &Path, text: &str) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| output_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| output_error(path, e))
}

/// The paper's figures for one run: Fig. 3 (`‖J_i q̇_i‖`), Fig. 4 ((9) and
/// (12)), Fig. 5 (constraint scores and values).
pub fn plot_run(dir: &Path, s: &Timeseries, name: &str) -> Result<(), String> {
    let t = s.column("t").unwrap_or_default();
    let c = |n: &str| s.column(n).unwrap_or_default();
    let series = |pairs: &[(&str, &str)]| {
        pairs
            .iter()
            .map(|(label, col)| (label.to_string(), c(col)))
            .collect()
    };
    figure(
        &dir.join("fig3_velocity_norms"),
        &format!("{name}: ‖J₁q̇₁‖ and ‖J₂q̇₂‖ (Fig. 3)"),
        &t,
        &[
            Panel {
                title: "spatial twists in the torso frame (rigid-body consistent)".into(),
                y_label: "‖J q̇‖".into(),
                series: series(&[
                    ("‖J₁q̇₁‖", "j1_qdot1_spatial"),
                    ("‖J₂q̇₂‖", "j2_qdot2_spatial"),
                ]),
            },
            Panel {
                title: "each gripper origin's own velocity".into(),
                y_label: "‖J q̇‖".into(),
                series: series(&[("‖J₁q̇₁‖", "j1_qdot1_origin"), ("‖J₂q̇₂‖", "j2_qdot2_origin")]),
            },
        ],
    )?;
    figure(
        &dir.join("fig4_manipulability"),
        &format!("{name}: manipulability (Fig. 4)"),
        &t,
        &[
            Panel {
                title: "per arm, (9) in the torso frame".into(),
                y_label: "γ_m".into(),
                series: series(&[
                    ("left", "manipulability_left"),
                    ("right", "manipulability_right"),
                ]),
            },
            Panel {
                title: "dual-arm (12), 6-D".into(),
                y_label: "vol(E₁∩E₂)".into(),
                series: series(&[("6-D", "dual_arm_manipulability")]),
            },
            Panel {
                title: "dual-arm (12), translational".into(),
                y_label: "vol(E₁∩E₂)".into(),
                series: series(&[("3-D", "dual_arm_manipulability_translational")]),
            },
        ],
    )?;
    let mut values = s.ending_with("/distance");
    values.extend(series(&[
        ("height left", "height_left"),
        ("height right", "height_right"),
    ]));
    figure(
        &dir.join("fig5_constraints"),
        &format!("{name}: constraints (Fig. 5)"),
        &t,
        &[
            Panel {
                title: "virtual joint and base velocities".into(),
                y_label: "norm".into(),
                series: series(&[("‖χ̇‖", "chi_dot_norm"), ("base speed", "base_speed")]),
            },
            Panel {
                title: "constraint scores ‖w ν‖".into(),
                y_label: "score".into(),
                series: s.ending_with("/score"),
            },
            Panel {
                title: "obstacle distance and gripper heights (world)".into(),
                y_label: "m".into(),
                series: values,
            },
        ],
    )?;
    Ok(())
}
