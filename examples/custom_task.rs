//! A task written from scratch end to end — the distance between two frames,
//! which the library now also has (`Distance`, with bounds): the point here
//! is how a task of your own is written, checked
//! against finite differences, used in a stage and solved, then registered
//! under a name and used in a RON spec like a library task. The name is the
//! spec's (`squeeze`): reports, CSV columns and the summary all use it.
//!
//! Run it with `cargo run -p qpstack-specs --example custom_task`; it writes
//! the spec run's outputs into `out/custom_task/`.

use nalgebra::{DMatrix, DVector};
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::fd::{check_task, FdSettings};
use qpstack_core::{
    Constraint, Context, Frame, Inputs, JointGroup, KinematicState, LinkId, Stage, Task, TaskError,
    Variables, World,
};
use qpstack_solvers::Backend;
use qpstack_specs::load::load_spec;
use qpstack_specs::registry::Registry;
use qpstack_specs::runner::{run as run_spec, RunOptions, Summary};
use qpstack_tasks::Regularisation;
use std::error::Error;
use std::path::Path;
use std::sync::Arc;

/// `γ = ‖p_a − p_b‖`, the distance between two frames' origins, with
/// `∂γ/∂x = dᵀ(J_a − J_b)/‖d‖` (`d = p_a − p_b`, linear rows of the
/// origin-aligned Jacobians in the world).
pub struct FrameDistance {
    a: LinkId,
    b: LinkId,
}

impl FrameDistance {
    fn offset(&self, ctx: &Context) -> Result<nalgebra::Vector3<f64>, TaskError> {
        let root = ctx.world.state.tree().root();
        let pa = ctx.world.pose(&Frame::link(self.a), root)?.translation;
        let pb = ctx.world.pose(&Frame::link(self.b), root)?.translation;
        Ok(pa - pb)
    }
}

impl Task for FrameDistance {
    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = self.offset(ctx)?.norm();
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let d = self.offset(ctx)?;
        let root = ctx.world.state.tree().root();
        let ja = ctx.world.jacobian(&Frame::link(self.a), root)?;
        let jb = ctx.world.jacobian(&Frame::link(self.b), root)?;
        let g = (d / d.norm()).transpose() * (ja.fixed_rows::<3>(0) - jb.fixed_rows::<3>(0));
        out.row_mut(0).copy_from(&g);
        Ok(())
    }
}

/// The spec's parameters of a `frame_distance` task.
#[derive(serde::Deserialize)]
struct Params {
    a: String,
    b: String,
}

/// What the example measured.
pub struct Report {
    /// The largest scaled error of the gradient against central differences.
    pub fd_worst: f64,
    /// In the stage: the distance, the joint speed solved, the status.
    pub stage: (f64, f64, &'static str),
    /// The spec run's summary (also in `summary.json`).
    pub summary: Summary,
    /// The distance at the spec run's first tick.
    pub first_distance: f64,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "finite-difference check: largest scaled error {:.1e}",
            self.fd_worst
        )?;
        let (d, speed, status) = self.stage;
        writeln!(
            f,
            "stage: distance {d:.4} m, joint speed {speed:.4} rad/s, status {status}"
        )?;
        match self.summary.constraints.get("squeeze") {
            Some(c) => writeln!(
                f,
                "spec: gripper distance {:.4} m → {:.4} m over {} ticks (desired {:.2} m)",
                self.first_distance, c.final_value, self.summary.ticks, c.desired
            ),
            None => writeln!(f, "spec: no report of `squeeze`"),
        }
    }
}

/// Everything the example shows, the spec run's outputs written into `out`.
pub fn run(out: &Path) -> Result<Report, Box<dyn Error>> {
    let tree = Arc::new(qpstack_robots::pr2()?);
    let mut q = vec![0.0; tree.dof()];
    for (joint, value) in [
        ("l_shoulder_lift_joint", 1.0),
        ("r_shoulder_lift_joint", 1.0),
        ("l_elbow_flex_joint", -0.5),
        ("r_elbow_flex_joint", -0.5),
    ] {
        q[tree.variable(joint)?] = value;
    }
    let world = World::new(KinematicState::new(tree.clone(), &q)?, vec![])?;
    let (a, b) = (
        tree.link("l_gripper_tool_frame")?,
        tree.link("r_gripper_tool_frame")?,
    );

    // 1. Its gradient against central differences.
    let mut task = FrameDistance { a, b };
    let fd_worst = check_task(&mut task, &world, &Inputs::at(0.0), FdSettings::default())?;

    // 2. In a stage: move the arms so the grippers close in by 5 cm at rate 1/s.
    let names = tree.variable_names();
    let arms = JointGroup::new(&tree, "arms", &names[4..18])?;
    let columns = arms.variables().to_vec();
    let mut stage = Stage::new("arms", &world, &[Variables::Joints(arms)])?;
    let ctx = Context {
        world: &world,
        inputs: &Inputs::at(0.0),
    };
    let mut d0 = DVector::zeros(1);
    task.value(&ctx, &mut d0)?;
    let rule = ConstraintRule::new(Relation::Equal, 1.0, 0.0, None)?;
    stage.add_constraint(
        Constraint::new("distance", Box::new(task), rule)
            .with_desired(DVector::from_element(1, d0[0] - 0.05))?,
    )?;
    stage.add_objective(Box::new(Regularisation::new(
        "regularisation",
        columns,
        1.0,
    )?));
    let mut solver = Backend::Clarabel.solver()?;
    let result = stage.solve(&ctx, &DVector::zeros(world.width()), solver.as_mut())?;
    let stage = (
        d0[0],
        result.velocities.norm(),
        result.solutions[0].status.as_str(),
    );

    // 3. Registered under a name, used in a spec.
    let mut registry = Registry::new();
    registry.register("frame_distance", |p: Params, res| {
        let (a, b) = (
            res.link(&p.a).map_err(|e| e.to_string())?,
            res.link(&p.b).map_err(|e| e.to_string())?,
        );
        Ok(Box::new(FrameDistance { a, b }) as Box<dyn Task>)
    });
    let spec = load_spec(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/custom_task.ron").as_ref(),
        &[],
    )?;
    let output = run_spec(
        &spec,
        &registry,
        &RunOptions {
            out: Some(out),
            ..RunOptions::default()
        },
    )?;
    let first_distance = output
        .series
        .column("arms/squeeze/value")
        .and_then(|v| v.first().copied())
        .ok_or("the run recorded no `arms/squeeze/value`")?;
    Ok(Report {
        fd_worst,
        stage,
        summary: output.summary,
        first_distance,
    })
}

fn main() {
    match run(Path::new("out/custom_task")) {
        Ok(report) => print!("{report}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
