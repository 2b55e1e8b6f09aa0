//! What a run records per tick: one table of `(column, extractor)` entries,
//! laid out once from the spec's structure, so the CSV header and every row
//! come from the same list.
//!
//! Every run records `t` (and, running a program, its `phase`); each variable's position and velocity by name
//! (`q/<joint>`, `qd/<joint>`, virtual joints as `q/<chain>/<joint>`); each
//! task's value, desired value, score and residual; each stage's status
//! and solve time; the tick's times and whether it failed or degraded. The
//! paper's measures switch on from the spec's structure, where they apply:
//! - a `grasp`: the manipulability (9) of each arm and (12) of both, Fig. 3's
//!   velocity norms, the closed-loop error and the grippers' heights;
//! - a scenario wrench: `h_fx` … `h_tz`;
//! - a mobile base (`base_x`, `base_y`): the base speed;
//! - virtual chains: `‖χ̇‖`;
//! - a variable solved by two stages (the naive formulation): their disagreement;
//! - robot joints with finite soft limits: the smallest margin to them;
//! - an `Obstacle` task: its distance.

use crate::controller::{Controller, Tick};
use crate::metrics::{ArmMeasures, DualArm};
use crate::spec::{FrameSpec, PartSpec, Spec, TaskKind};
use nalgebra::DVector;
use qpstack_core::spatial::Wrench;
use qpstack_core::Grasp;
use qpstack_core::World;

/// What the columns read at one tick.
pub struct Sample<'a> {
    /// Time (s).
    pub t: f64,
    /// The scenario's wrench.
    pub wrench: &'a Wrench,
    /// The world the tick was solved at.
    pub world: &'a World,
    /// Its positions `[q; χ]`.
    pub positions: &'a DVector<f64>,
    /// The command `[q̇; χ̇]` (zero after a failed tick).
    pub velocities: &'a DVector<f64>,
    /// The tick, unless it failed.
    pub tick: Option<&'a Tick>,
    /// The program's phase the tick ran in (none without a program).
    pub phase: Option<usize>,
    /// The paper's dual-arm measures, where the spec has a grasp.
    pub arms: Option<&'a ArmMeasures>,
}

type Extract = Box<dyn Fn(&Sample) -> f64>;

/// A stage's status column: 0 solved, 1 degraded (a lower priority level
/// failed and the higher levels' answer was sent, or a backend only almost
/// solved a level), 2 failed.
pub fn status(tick: Option<&Tick>, stage: usize) -> f64 {
    match tick.map(|t| &t.stack.stages[stage]) {
        None => 2.0,
        Some(s) if s.degraded.is_some() => 1.0,
        Some(_) => 0.0,
    }
}

/// A task the run records, with where its report stands in a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTask {
    /// `stage/task`.
    pub column: String,
    /// The task's own name.
    pub name: String,
    /// Its stage's index.
    pub stage: usize,
    /// Its index in the stage.
    pub index: usize,
    /// Whether it is an obstacle keep-out (its distance is recorded too).
    pub obstacle: bool,
    /// Whether it keeps collision bodies apart (its smallest distance,
    /// clipped at the influence distance, is recorded too).
    pub collision: bool,
    /// The limit its plotted quantity is held to, where it has one: an
    /// obstacle's keep-out radius (against its distance), a `Height` task's
    /// `max` (against the grippers' heights).
    pub limit: Option<f64>,
    /// Whether its value is worth plotting against its desired value: one
    /// row, or an equality (the norm of several inequality rows is not).
    pub comparable: bool,
}

/// The columns of a run; see the module docs.
pub struct Recorder {
    columns: Vec<(String, Extract)>,
    dual: Option<DualArm>,
    /// Per program phase: whether the grasp's closed loops are on in it.
    closed_in: Vec<bool>,
    tasks: Vec<RecordedTask>,
    limited: Vec<(usize, f64, f64)>,
}

/// The link a `Track` task follows whose first three error rows are the
/// position error in the world (`part: Pose` or `Position`, no reference).
fn tracked_link(
    spec: &Spec,
    tree: &qpstack_core::KinematicTree,
    task: &RecordedTask,
) -> Option<qpstack_core::LinkId> {
    let kind = &spec.stages[task.stage]
        .tasks
        .iter()
        .find(|t| t.name == task.name)?
        .kind;
    let TaskKind::Track {
        frame: FrameSpec::Link(name),
        part: PartSpec::Pose | PartSpec::Position,
        reference: None,
        ..
    } = kind
    else {
        return None;
    };
    let link = spec.frames.get(name).map_or(name.as_str(), String::as_str);
    tree.link(link).ok()
}

/// A task's value, desired value: the number itself for one row, else the norm.
fn scalar(v: &DVector<f64>) -> f64 {
    if v.len() == 1 {
        v[0]
    } else {
        v.norm()
    }
}

impl Recorder {
    /// The columns for `spec`'s controller `controller`; `wrench`: whether
    /// the scenario has a wrench input.
    pub fn new(spec: &Spec, controller: &Controller, grasp: Option<Grasp>, wrench: bool) -> Self {
        let world = controller.world();
        let tree = world.state.tree().clone();
        let width = world.width();
        let mut columns: Vec<(String, Extract)> = vec![("t".into(), Box::new(|s| s.t))];
        if controller.program().is_some() {
            // The index into `summary.json`'s `program.phases`.
            columns.push((
                "phase".into(),
                Box::new(|s| s.phase.map_or(f64::NAN, |p| p as f64)),
            ));
        }
        if wrench {
            for (i, n) in ["h_fx", "h_fy", "h_fz", "h_tx", "h_ty", "h_tz"]
                .iter()
                .enumerate()
            {
                columns.push((n.to_string(), Box::new(move |s| s.wrench[i])));
            }
        }
        for c in 0..width {
            let name = world.column_name(c);
            columns.push((format!("q/{name}"), Box::new(move |s| s.positions[c])));
            columns.push((format!("qd/{name}"), Box::new(move |s| s.velocities[c])));
        }
        if let Some(g) = grasp {
            type Measure = fn(&ArmMeasures) -> f64;
            let measures: [(&str, Measure); 10] = [
                ("manipulability_left", |m| m.left),
                ("manipulability_right", |m| m.right),
                ("dual_arm_manipulability", |m| m.dual),
                ("dual_arm_manipulability_translational", |m| {
                    m.dual_translational
                }),
                ("j1_qdot1_spatial", |m| m.left_speed_spatial),
                ("j2_qdot2_spatial", |m| m.right_speed_spatial),
                ("j1_qdot1_origin", |m| m.left_speed_origin),
                ("j2_qdot2_origin", |m| m.right_speed_origin),
                ("closed_loop_translation_error", |m| {
                    m.closed_loop_translation
                }),
                ("closed_loop_rotation_error", |m| m.closed_loop_rotation),
            ];
            for (name, f) in measures {
                columns.push((name.into(), Box::new(move |s| s.arms.map_or(f64::NAN, f))));
            }
            let root = tree.root();
            for (name, e) in [("height_left", g.e1), ("height_right", g.e2)] {
                columns.push((
                    name.into(),
                    Box::new(move |s| s.world.state.relative_pose(root, e).translation.z),
                ));
            }
        }
        if let (Ok(x), Ok(y)) = (tree.variable("base_x"), tree.variable("base_y")) {
            columns.push((
                "base_speed".into(),
                Box::new(move |s| s.velocities[x].hypot(s.velocities[y])),
            ));
        }
        let chains = world.virtual_columns();
        if !chains.is_empty() {
            columns.push((
                "chi_dot_norm".into(),
                Box::new(move |s| s.velocities.rows(chains.start, chains.len()).norm()),
            ));
        }
        let stages = controller.stack().stages();
        let shared = stages.iter().enumerate().any(|(i, a)| {
            stages[i + 1..]
                .iter()
                .any(|b| a.columns().iter().any(|c| b.columns().contains(c)))
        });
        if shared {
            columns.push((
                "base_disagreement".into(),
                Box::new(|s| {
                    s.tick
                        .and_then(|t| t.stack.disagreement)
                        .unwrap_or(f64::NAN)
                }),
            ));
        }
        let limited: Vec<(usize, f64, f64)> = world
            .robot_columns()
            .filter_map(|i| {
                let l = tree.variable_joint(i).spec.limits;
                (l.soft_lower.is_finite() && l.soft_upper.is_finite()).then_some((
                    i,
                    l.soft_lower,
                    l.soft_upper,
                ))
            })
            .collect();
        if !limited.is_empty() {
            let limits = limited.clone();
            columns.push((
                "joint_limit_margin".into(),
                Box::new(move |s| {
                    let q = s.world.state.q();
                    limits
                        .iter()
                        .map(|&(i, lo, hi)| (q[i] - lo).min(hi - q[i]))
                        .fold(f64::INFINITY, f64::min)
                }),
            ));
        }
        columns.push((
            "failed".into(),
            Box::new(|s| if s.tick.is_none() { 1.0 } else { 0.0 }),
        ));
        columns.push((
            "degraded".into(),
            Box::new(|s| {
                let d = s
                    .tick
                    .is_some_and(|t| t.stack.stages.iter().any(|st| st.degraded.is_some()));
                if d {
                    1.0
                } else {
                    0.0
                }
            }),
        ));
        columns.push((
            "kinematics_us".into(),
            Box::new(|s| {
                s.tick
                    .map_or(f64::NAN, |t| t.kinematics_time.as_secs_f64() * 1e6)
            }),
        ));
        columns.push((
            "tick_us".into(),
            Box::new(|s| s.tick.map_or(f64::NAN, |t| t.tick_time.as_secs_f64() * 1e6)),
        ));
        let mut tasks = Vec::new();
        for (si, (stage, st)) in stages.iter().zip(&spec.stages).enumerate() {
            for (ti, c) in stage.constraints().iter().enumerate() {
                let kind = st.tasks.iter().find(|t| t.name == c.name).map(|t| &t.kind);
                let obstacle = matches!(kind, Some(TaskKind::Obstacle { .. }));
                let collision = matches!(
                    kind,
                    Some(TaskKind::SelfCollision { .. } | TaskKind::Collision { .. })
                );
                let limit = match kind {
                    Some(TaskKind::Obstacle { radius, .. }) => Some(*radius),
                    Some(TaskKind::Height { max, .. }) => Some(*max),
                    _ => None,
                };
                tasks.push(RecordedTask {
                    column: format!("{}/{}", stage.name(), c.name),
                    name: c.name.clone(),
                    stage: si,
                    index: ti,
                    obstacle,
                    collision,
                    limit,
                    comparable: c.task.dim() == 1
                        || c.rule.relation() == qpstack_core::Relation::Equal,
                });
            }
        }
        for task in &tasks {
            let (s, i) = (task.stage, task.index);
            let report = move |sample: &Sample, f: fn(&qpstack_core::TaskReport) -> f64| {
                sample
                    .tick
                    .map_or(f64::NAN, |t| f(&t.stack.stages[s].tasks[i]))
            };
            let name = &task.column;
            columns.push((
                format!("{name}/value"),
                Box::new(move |x| report(x, |r| scalar(&r.value))),
            ));
            let desired = scalar(&stages[s].constraints()[i].desired);
            columns.push((format!("{name}/desired"), Box::new(move |_| desired)));
            // A hard constraint has no score: no column, rather than zeros.
            if stages[s].constraints()[i].rule.slack_weight().is_some() {
                columns.push((
                    format!("{name}/score"),
                    Box::new(move |x| report(x, |r| r.score.unwrap_or(f64::NAN))),
                ));
            }
            columns.push((
                format!("{name}/residual"),
                Box::new(move |x| report(x, |r| r.residual)),
            ));
            if let Some(frame) = tracked_link(spec, &tree, task) {
                // The target's world position: the frame's, less the error rows.
                let root = tree.root();
                for (axis, a) in ["x", "y", "z"].iter().enumerate() {
                    columns.push((
                        format!("{name}/target_{a}"),
                        Box::new(move |x: &Sample| {
                            let p = x.world.state.relative_pose(root, frame).translation;
                            x.tick.map_or(f64::NAN, |t| {
                                p[axis] - t.stack.stages[s].tasks[i].value[axis]
                            })
                        }),
                    ));
                }
            }
            if task.collision {
                columns.push((
                    format!("{name}/min_distance"),
                    Box::new(move |x| report(x, |r| r.value.min())),
                ));
            }
            if task.obstacle {
                columns.push((
                    format!("{name}/distance"),
                    Box::new(move |x| report(x, |r| scalar(&r.value).max(0.0).sqrt())),
                ));
            }
        }
        for (si, stage) in stages.iter().enumerate() {
            columns.push((
                format!("{}/status", stage.name()),
                Box::new(move |s| status(s.tick, si)),
            ));
            columns.push((
                format!("{}/solve_us", stage.name()),
                Box::new(move |s| {
                    s.tick.map_or(f64::NAN, |t| {
                        t.stack.stages[si].solve_time().as_secs_f64() * 1e6
                    })
                }),
            ));
        }
        Self {
            columns,
            dual: grasp.map(|g| DualArm::new(world, g)),
            closed_in: closed_in(spec),
            tasks,
            limited,
        }
    }

    /// The column names, in order.
    pub fn names(&self) -> Vec<String> {
        self.columns.iter().map(|(n, _)| n.clone()).collect()
    }

    /// The tasks recorded, in column order.
    pub fn tasks(&self) -> &[RecordedTask] {
        &self.tasks
    }

    /// The robot variables with finite soft limits: `(index, lower, upper)`.
    pub fn limited(&self) -> &[(usize, f64, f64)] {
        &self.limited
    }

    /// The paper's dual-arm measures at `world` with velocities `v`, where
    /// the spec has a grasp. Running a program, in `phase`: the grasp
    /// closes (its closed-loop error counts from there) when a phase with
    /// its closed loops on begins, and is open in a phase without.
    pub fn arms(
        &mut self,
        world: &World,
        v: &DVector<f64>,
        phase: Option<usize>,
    ) -> Option<ArmMeasures> {
        let dual = self.dual.as_mut()?;
        if let Some(&closed) = phase.and_then(|p| self.closed_in.get(p)) {
            match (closed, dual.is_closed()) {
                (true, false) => dual.close(world),
                (false, true) => dual.open(),
                _ => {}
            }
        }
        Some(dual.measure(world, v))
    }

    /// One row.
    pub fn row(&self, sample: &Sample) -> Vec<f64> {
        self.columns.iter().map(|(_, f)| f(sample)).collect()
    }
}

/// One column per recorded quantity, one row per kept tick: every tick up
/// to [`Timeseries::KEEP`] rows, then every 2nd, 4th, … tick, so a long run's
/// memory stays flat (`timeseries.csv` has every tick).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Timeseries {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, each as long as `columns`.
    pub rows: Vec<Vec<f64>>,
    /// The rows are every `stride`-th tick (1 until the run outgrows `KEEP`).
    pub stride: usize,
    /// Ticks offered to [`push`](Self::push) so far.
    seen: usize,
}

impl Timeseries {
    /// The most rows kept in memory.
    pub const KEEP: usize = 20_000;

    /// An empty series with these columns.
    pub fn new(columns: Vec<String>) -> Self {
        Self {
            columns,
            rows: Vec::new(),
            stride: 1,
            seen: 0,
        }
    }

    /// Offers one tick's row: kept if it falls on the stride; when the rows
    /// reach `KEEP`, every other one is dropped and the stride doubles.
    pub fn push(&mut self, row: Vec<f64>) {
        if self.seen.is_multiple_of(self.stride) {
            if self.rows.len() == Self::KEEP {
                let mut k = 0;
                self.rows.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.rows.push(row);
            }
        }
        self.seen += 1;
    }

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

/// Per phase of `spec`'s program: whether every closed-loop task is on in
/// it (listed in its `tasks`, or in no phase's).
fn closed_in(spec: &Spec) -> Vec<bool> {
    let names = |stage: &str, task: &str| [task.to_string(), format!("{stage}/{task}")];
    let loops: Vec<[String; 2]> = spec
        .stages
        .iter()
        .flat_map(|s| {
            s.tasks
                .iter()
                .filter(|t| {
                    matches!(
                        t.kind,
                        TaskKind::ClosedLoopOrientation | TaskKind::ClosedLoopTranslation
                    )
                })
                .map(|t| names(&s.name, &t.name))
        })
        .collect();
    let listed =
        |p: &crate::spec::PhaseSpec, n: &[String; 2]| p.tasks.iter().any(|t| n.contains(t));
    spec.phases
        .iter()
        .map(|p| {
            loops
                .iter()
                .all(|n| listed(p, n) || spec.phases.iter().all(|q| !listed(q, n)))
        })
        .collect()
}
