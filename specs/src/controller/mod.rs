//! The controller, as a library API for a real robot: every tick, hand it
//! the measured joint positions, the time and (where a task uses one) the
//! measured wrench; get the joint-velocity command `q̇`, the virtual chains'
//! `χ̇` and every task's report back. Build it from a spec
//! ([`Controller::from_spec`]) or from code ([`Controller::new`]: a world
//! and a stack); no simulator, plot or command line is involved.
//!
//! A robot loop that moves a target each tick, through a handle obtained
//! once from the task's name:
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use nalgebra::{Rotation3, Vector3};
//! use qpstack_core::{Pose, Twist};
//! use qpstack_specs::{controller::Controller, load::load_spec, registry::Registry};
//! # fn read_joint_positions() -> Vec<f64> { vec![0.0; 6] }
//! # fn send(_: &[f64]) {}
//! let spec = load_spec("specs/ur5e_circle.ron".as_ref(), &[])?;
//! let mut controller = Controller::from_spec(&spec, &Registry::new())?;
//! let tool = controller.target("tool")?; // "stage/task", or the task alone when unique
//! let dt = 0.002;
//! for k in 0..1000 {
//!     let t = k as f64 * dt;
//!     // A target 10 cm in front of the base, moving along y at 5 cm/s.
//!     let pose = Pose::new(Rotation3::identity(), Vector3::new(0.4, 0.05 * t, 0.3));
//!     let twist = Twist::new(0.0, 0.05, 0.0, 0.0, 0.0, 0.0);
//!     controller.set_target(tool, &pose, &twist)?;
//!     let q = read_joint_positions();
//!     match controller.step(&q, t, None) {
//!         Ok(tick) => send(tick.joint_velocities().as_slice()),
//!         Err(_) => send(controller.stop_command().as_slice()), // NaN input, failed solve
//!     }
//! }
//! # Ok(()) }
//! ```
//!
//! The virtual chains' states are the controller's own: it integrates them
//! with their velocities between ticks and, for chains that follow a grasp,
//! re-synchronises them with `F_v` by the closed-form inverse kinematics,
//! so the VKC never drifts from the grippers' midpoint.
//!
//! On any error (NaN in the input, a failing solver) `step` returns it and
//! the safe command is to stop: [`Controller::stop_command`].

mod handles;
mod tick;

pub use tick::{ControllerError, TaskHandle, Tick};

use crate::build::build;
use crate::load::{LoadedSpec, SpecError};
use crate::program::{Program, ProgramError, Transition};
use crate::registry::Registry;
use nalgebra::{DVector, Rotation3};
use qpstack_core::spatial::{Pose, Twist, Wrench};
use qpstack_core::stage::{Held, StageError};
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{ChainId, Context, Grasp, Inputs, PlaceId, QpProblem, Stack, World};
use qpstack_solvers::Backend;
use qpstack_tasks::Trajectory;
use std::time::Instant;

/// A controller; see the module docs.
pub struct Controller {
    world: World,
    stack: Stack,
    following: Vec<(ChainId, Grasp)>,
    halves: Vec<Option<Rotation3<f64>>>,
    /// The last successful tick's time and velocities `[q̇; χ̇]`, from which
    /// the virtual chains are integrated.
    last: Option<f64>,
    /// The time of the last tick that reached its solve, failed or not:
    /// time only goes forward, whatever the solves did.
    last_time: Option<f64>,
    last_velocities: DVector<f64>,
    /// Whether the last call to `step_into` succeeded: its velocities were
    /// the command sent (else the robot was stopped, and the acceleration
    /// limits count from zero).
    commanded: bool,
    /// A chain's next `χ`, kept from tick to tick.
    chi: Vec<f64>,
    inputs: Inputs,
    initial: DVector<f64>,
    program: Option<Program>,
    /// The world's places that move: each on its trajectory, a constant
    /// twist from the tick after a `set_body_pose`.
    motions: Vec<(PlaceId, Trajectory)>,
    /// Poses set since the last tick, taken up at the next.
    moved: Vec<(PlaceId, Pose, Twist)>,
}

impl Controller {
    /// A controller of `world` (at its initial configuration) solving `stack`.
    pub fn new(world: World, stack: Stack) -> Self {
        let initial = world.state.q().clone();
        let halves = vec![None; world.chains().len()];
        Self {
            world,
            stack,
            following: Vec::new(),
            halves,
            last: None,
            last_time: None,
            last_velocities: DVector::zeros(0),
            commanded: false,
            chi: Vec::new(),
            inputs: Inputs::at(0.0),
            initial,
            program: None,
            motions: Vec::new(),
            moved: Vec::new(),
        }
    }

    /// Runs `program` over the stack: its phases switch the stack's tasks.
    pub fn with_program(mut self, program: Program) -> Self {
        self.program = Some(program);
        self
    }

    /// Keeps virtual chain `chain` on the grasp's `F_v`: each tick its `χ`
    /// is re-synchronised by the chain's closed-form inverse kinematics.
    pub fn follow_grasp(mut self, chain: ChainId, grasp: Grasp) -> Self {
        self.following.push((chain, grasp));
        self
    }

    /// The controller of `spec`, custom tasks from `registry`, every stage
    /// solved by the spec's backend.
    pub fn from_spec(spec: &LoadedSpec, registry: &Registry) -> Result<Self, SpecError> {
        let built = build(spec, registry)?;
        let backend = spec.spec.solver.backend;
        let mut stack = Stack::new();
        for stage in built.stages {
            let solver = backend
                .solver()
                .map_err(|e| spec.error("backend", e.to_string(), None))?;
            stack.push(stage, solver);
        }
        let mut controller = Self::new(built.world, stack);
        controller.motions = built.motions;
        if let Some(program) = built.program {
            controller = controller.with_program(program);
        }
        if let Some(grasp) = built.grasp {
            for chain in built.following {
                controller = controller.follow_grasp(chain, grasp);
            }
        }
        Ok(controller)
    }

    /// The program, if the controller runs one.
    pub fn program(&self) -> Option<&Program> {
        self.program.as_ref()
    }

    /// The name of the program's current phase (none without a program).
    pub fn phase(&self) -> Option<&str> {
        Some(self.program.as_ref()?.phase_name())
    }

    /// The program's transitions so far (none without a program).
    pub fn transitions(&self) -> &[Transition] {
        self.program.as_ref().map_or(&[], |p| p.transitions())
    }

    /// Enters phase `to` at the next tick, whatever the current phase's
    /// transitions say; refused without a program or for an unknown phase.
    pub fn request_transition(&mut self, to: &str) -> Result<(), ControllerError> {
        let program = self
            .program
            .as_mut()
            .ok_or_else(|| ProgramError::UnknownPhase {
                name: to.to_string(),
                phases: "none: the controller runs no program".into(),
            })?;
        Ok(program.request(to)?)
    }

    /// The virtual chains kept on a grasp's `F_v`, with their grasps.
    pub fn followed(&self) -> &[(ChainId, Grasp)] {
        &self.following
    }

    /// Solves every stage with `backend` from the next tick on (cold).
    pub fn set_backend(&mut self, backend: Backend) -> Result<(), ControllerError> {
        Ok(self.stack.set_solvers(|| backend.solver())?)
    }

    /// The initial joint positions.
    pub fn initial_positions(&self) -> DVector<f64> {
        self.initial.clone()
    }

    /// The world as of the last tick.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The last tick's time (s; 0 before the first).
    pub fn time(&self) -> f64 {
        self.inputs.time
    }

    /// The stack.
    pub fn stack(&self) -> &Stack {
        &self.stack
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &'static str {
        self.stack.solver_name().unwrap_or("none")
    }

    /// Zero velocity for every joint: what to send when a tick fails.
    pub fn stop_command(&self) -> DVector<f64> {
        DVector::zeros(self.world.robot_columns().len())
    }

    /// The virtual chain `chain`'s velocities `χ̇` in `tick`.
    pub fn chain_velocities(
        &self,
        tick: &Tick,
        chain: ChainId,
    ) -> Result<DVector<f64>, ControllerError> {
        let cols = self
            .world
            .chain_columns(chain)
            .map_err(ControllerError::Positions)?;
        Ok(tick
            .stack
            .velocities
            .rows(cols.start, cols.len())
            .into_owned())
    }

    /// Moves the world body (the place) called `name`: `pose` in the
    /// world at the next tick, moving on with `twist = [v; ω]` (world
    /// axes), which the collision dampers feed forward. It replaces the
    /// body's own `motion`. A NaN, a non-rotation or an unknown name is
    /// refused and changes nothing.
    pub fn set_body_pose(
        &mut self,
        name: &str,
        pose: &Pose,
        twist: &Twist,
    ) -> Result<(), ControllerError> {
        let places = self.world.places();
        let id = self.world.place_id(name).ok_or_else(|| {
            let names = places.iter().map(|p| p.name.as_str());
            let closest = qpstack_core::error::closest_names(name, names.clone());
            ControllerError::UnknownBody(format!(
                "no named world body `{name}`{}",
                match closest.first() {
                    Some(c) => format!(": did you mean `{c}`?"),
                    None => format!(" (bodies: {})", names.collect::<Vec<_>>().join(", ")),
                }
            ))
        })?;
        qpstack_tasks::Trajectory::validate_pose(pose)
            .map_err(|e| ControllerError::UnknownBody(format!("body `{name}`: {e}")))?;
        // Checked here as the next tick will, so a refusal changes nothing.
        qpstack_core::world::check_place(name, pose, twist).map_err(ControllerError::Positions)?;
        self.moved.retain(|m| m.0 != id);
        self.moved.push((id, *pose, *twist));
        Ok(())
    }

    /// Each stage's first-level QP at the state and inputs of the last
    /// tick, with the velocities `tick` solved as the known ones: to inspect
    /// a stage, dump it, or hand it to another backend.
    pub fn stage_problems(
        &mut self,
        tick: &Tick,
    ) -> Result<Vec<(String, QpProblem)>, ControllerError> {
        let ctx = Context {
            world: &self.world,
            inputs: &self.inputs,
        };
        let mut out = Vec::new();
        for stage in self.stack.stages_mut() {
            let built = stage.build(&ctx, &tick.stack.velocities)?;
            let held = Held::none(built.constraints.len());
            let level = built
                .qp(0, &held, &DVector::zeros(built.n()))
                .map_err(|source| StageError::Qp {
                    stage: stage.name().to_string(),
                    source,
                })?;
            out.push((stage.name().to_string(), level.problem));
        }
        Ok(out)
    }

    /// Records that the robot was sent [`stop_command`](Self::stop_command)
    /// instead of a tick's command (its measured state was stale, say): the
    /// next tick's acceleration limits count from zero, and the virtual
    /// chains do not advance over the stop.
    pub fn stopped(&mut self) {
        self.commanded = false;
        self.last = None;
    }

    /// One control tick at `time` (s) with the measured positions `q` and,
    /// where a task uses it, the measured wrench (none: zero), as a fresh
    /// [`Tick`] ([`step_into`](Self::step_into) reuses one instead).
    pub fn step(
        &mut self,
        q: &[f64],
        time: f64,
        wrench: Option<&Wrench>,
    ) -> Result<Tick, ControllerError> {
        let mut tick = Tick::default();
        self.step_into(q, time, wrench, &mut tick)?;
        Ok(tick)
    }

    /// [`step`](Self::step) into `tick`, reusing its storage: with the dense
    /// backend and the library's tasks, a steady-state tick allocates
    /// nothing (`specs/tests/allocations.rs` asserts it for every shipped
    /// spec). On an error `tick` is partly written and the command to send
    /// is [`stop_command`](Self::stop_command).
    ///
    /// Acceleration limits count from the command of the previous call when
    /// it succeeded, and from zero on the first tick and after a failed one
    /// (whose command was the stop).
    pub fn step_into(
        &mut self,
        q: &[f64],
        time: f64,
        wrench: Option<&Wrench>,
        tick: &mut Tick,
    ) -> Result<(), ControllerError> {
        let commanded = std::mem::replace(&mut self.commanded, false);
        self.tick_into(q, time, wrench, tick, commanded)?;
        self.commanded = true;
        Ok(())
    }

    fn tick_into(
        &mut self,
        q: &[f64],
        time: f64,
        wrench: Option<&Wrench>,
        tick: &mut Tick,
        commanded: bool,
    ) -> Result<(), ControllerError> {
        let start = Instant::now();
        let wrench = wrench.copied().unwrap_or_else(Wrench::zeros);
        if wrench.iter().any(|v| !v.is_finite()) {
            return Err(ControllerError::Wrench);
        }
        if !time.is_finite() {
            return Err(ControllerError::NonFiniteTime(time));
        }
        if let Some(previous) = self.last_time {
            if time <= previous {
                return Err(ControllerError::Time { time, previous });
            }
        }
        self.world
            .state
            .update(q)
            .map_err(ControllerError::Positions)?;
        for (id, start, velocity) in self.moved.drain(..) {
            self.motions.retain(|m| m.0 != id);
            let from = time;
            self.motions.push((
                id,
                Trajectory::Constant {
                    start,
                    velocity,
                    from,
                },
            ));
        }
        for (id, motion) in &self.motions {
            let (pose, twist) = motion.at(time);
            self.world
                .set_place(*id, &pose, &twist)
                .map_err(ControllerError::Positions)?;
        }
        // Virtual joints: integrate from the last tick, then re-synchronise.
        if let Some(previous) = self.last.take() {
            for i in 0..self.world.chains().len() {
                let Some(id) = self.world.chain_ids().nth(i) else {
                    break;
                };
                let cols = self
                    .world
                    .chain_columns(id)
                    .map_err(ControllerError::Positions)?;
                let chi = &self
                    .world
                    .chain(id)
                    .map_err(ControllerError::Positions)?
                    .chi;
                let v = &self.last_velocities;
                self.chi.clear();
                self.chi.extend(
                    cols.enumerate()
                        .map(|(i, c)| chi[i] + (time - previous) * v[c]),
                );
                self.world
                    .set_chi(id, &self.chi)
                    .map_err(ControllerError::Positions)?;
            }
        }
        for &(id, g) in &self.following {
            let c = self.world.chain(id).map_err(ControllerError::Positions)?;
            let s = &self.world.state;
            let (fv, half) = virtual_end_effector(
                &s.relative_pose(c.attach, g.e1),
                &s.relative_pose(c.attach, g.e2),
                self.halves[id.index()].as_ref(),
            );
            self.halves[id.index()] = Some(half);
            self.chi.clear();
            self.chi.resize(c.chi.len(), 0.0);
            c.chain
                .inverse_into(&fv, Some(c.chi.as_slice()), &mut self.chi)
                .map_err(ControllerError::Positions)?;
            self.world
                .set_chi(id, &self.chi)
                .map_err(ControllerError::Positions)?;
        }
        let kinematics_time = start.elapsed();
        // From here the tick counts, whether its program or its solve fails.
        self.last_time = Some(time);
        if let Some(program) = &mut self.program {
            program.before(time, &self.world, &mut self.stack)?;
            tick.phase = Some(program.phase());
        }
        self.inputs = Inputs { time, wrench };
        let ctx = Context {
            world: &self.world,
            inputs: &self.inputs,
        };
        self.stack
            .set_previous_command(commanded.then_some(&self.last_velocities));
        self.stack.solve_into(&ctx, &mut tick.stack)?;
        let v = &tick.stack.velocities;
        if self.last_velocities.len() != v.len() {
            self.last_velocities = v.clone();
        } else {
            self.last_velocities.copy_from(v);
        }
        self.last = Some(time);
        if let Some(program) = &mut self.program {
            program.after(time, &tick.stack, &self.world, &wrench)?;
        }
        tick.kinematics_time = kinematics_time;
        tick.tick_time = start.elapsed();
        tick.robot = self.world.robot_columns();
        Ok(())
    }
}
