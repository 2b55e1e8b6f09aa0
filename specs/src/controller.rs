//! The controller a spec describes, as a library API for a real robot:
//! every tick, hand it the measured joint positions, the wrench and the
//! time; get the joint-velocity commands and the diagnostics back.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use qpstack_specs::{controller::Controller, load::load_spec, registry::Registry};
//! let spec = load_spec("specs/pr2_vkc.ron".as_ref(), &[])?;
//! let mut controller = Controller::new(&spec, &Registry::new())?;
//! let mut q = controller.initial_positions();
//! let wrench = nalgebra::Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
//! let tick = controller.step(q.as_slice(), &wrench, 0.0)?;
//! // Send tick.joint_velocities() to the robot; here, integrate them.
//! q += tick.joint_velocities() * 0.005;
//! # Ok(()) }
//! ```
//!
//! The virtual chains' states are the controller's own: it integrates them
//! with their velocities between ticks and, for chains that follow the
//! grasp, re-synchronises them with `F_v` by the closed-form inverse
//! kinematics, so the VKC never drifts from the grippers' midpoint.
//!
//! On any error (NaN in the input, a failing solver) `step` returns it and
//! the safe command is to stop: [`Controller::stop_command`].

use crate::build::{build, Grasp};
use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use nalgebra::{DVector, Rotation3};
use qpstack_core::spatial::Wrench;
use qpstack_core::stage::{StackResult, StageError};
use qpstack_core::vkc::virtual_end_effector;
use qpstack_core::{Context, Inputs, KinematicsError, QpProblem, Stack, World};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a tick failed. The command to send is then [`Controller::stop_command`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    /// The measured positions are NaN or of the wrong length.
    #[error("bad joint positions: {0}")]
    Positions(KinematicsError),
    /// The wrench is NaN or infinite.
    #[error("the measured wrench is not finite")]
    Wrench,
    /// The time is NaN or goes backwards.
    #[error("time {time} s is not after the previous tick's {previous} s")]
    Time {
        /// This tick's time.
        time: f64,
        /// The previous tick's.
        previous: f64,
    },
    /// A stage failed (its solver, or a task).
    #[error(transparent)]
    Stage(#[from] StageError),
}

/// One tick's result.
#[derive(Debug, Clone)]
pub struct Tick {
    /// The stack's solution (per-stage velocities and task reports).
    pub stack: StackResult,
    /// Time to update kinematics and virtual chains.
    pub kinematics_time: Duration,
    /// Time of the whole tick.
    pub tick_time: Duration,
    dof: usize,
}

impl Tick {
    /// The joint-velocity command `q̇` (robot variables, in `q` order).
    pub fn joint_velocities(&self) -> DVector<f64> {
        self.stack.velocities.rows(0, self.dof).into_owned()
    }
}

/// A spec's controller; see the module docs.
pub struct Controller {
    world: World,
    stack: Stack,
    grasp: Option<Grasp>,
    following: Vec<usize>,
    halves: Vec<Option<Rotation3<f64>>>,
    last: Option<(f64, DVector<f64>)>,
    inputs: Inputs,
    initial: DVector<f64>,
}

impl Controller {
    /// The controller of `spec`, custom tasks from `registry`.
    pub fn new(spec: &LoadedSpec, registry: &Registry) -> Result<Self, SpecError> {
        let built = build(spec, registry)?;
        let initial = built.world.state.q().clone();
        let halves = vec![None; built.world.chains().len()];
        Ok(Self {
            world: built.world,
            stack: Stack::new(built.stages),
            grasp: built.grasp,
            following: built.following,
            halves,
            last: None,
            inputs: Inputs::at(0.0),
            initial,
        })
    }

    /// The spec's initial joint positions.
    pub fn initial_positions(&self) -> DVector<f64> {
        self.initial.clone()
    }

    /// The world as of the last tick.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The grasp, if the spec has one.
    pub fn grasp(&self) -> Option<Grasp> {
        self.grasp
    }

    /// The stack.
    pub fn stack(&self) -> &Stack {
        &self.stack
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &'static str {
        self.stack
            .stages()
            .first()
            .map_or("none", |s| s.solver_name())
    }

    /// Zero velocity for every joint: what to send when a tick fails.
    pub fn stop_command(&self) -> DVector<f64> {
        DVector::zeros(self.world.state.tree().dof())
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
            let held = vec![None; built.constraints.len()];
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

    /// One control tick at `time` with measured positions `q` and wrench.
    pub fn step(&mut self, q: &[f64], wrench: &Wrench, time: f64) -> Result<Tick, ControllerError> {
        let start = Instant::now();
        if wrench.iter().any(|v| !v.is_finite()) {
            return Err(ControllerError::Wrench);
        }
        if let Some((previous, _)) = &self.last {
            if time.is_nan() || time <= *previous {
                return Err(ControllerError::Time {
                    time,
                    previous: *previous,
                });
            }
        }
        self.world
            .state
            .update(q)
            .map_err(ControllerError::Positions)?;
        // Virtual joints: integrate from the last tick, then re-synchronise.
        if let Some((previous, v)) = self.last.take() {
            for k in 0..self.world.chains().len() {
                let at = self.world.chain_offset(k);
                let chi = &self.world.chains()[k].chi;
                let next: Vec<f64> = (0..chi.len())
                    .map(|i| chi[i] + (time - previous) * v[at + i])
                    .collect();
                // Finite velocities times a finite step stay finite.
                self.world
                    .set_chi(k, &next)
                    .map_err(ControllerError::Positions)?;
            }
        }
        if let Some(g) = self.grasp {
            for &k in &self.following {
                let c = &self.world.chains()[k];
                let s = &self.world.state;
                let (fv, half) = virtual_end_effector(
                    &s.relative_pose(c.attach, g.e1),
                    &s.relative_pose(c.attach, g.e2),
                    self.halves[k].as_ref(),
                );
                self.halves[k] = Some(half);
                let chi = c
                    .chain
                    .inverse(&fv, Some(c.chi.as_slice()))
                    .map_err(ControllerError::Positions)?;
                self.world
                    .set_chi(k, chi.as_slice())
                    .map_err(ControllerError::Positions)?;
            }
        }
        let kinematics_time = start.elapsed();
        self.inputs = Inputs {
            time,
            wrench: *wrench,
        };
        let ctx = Context {
            world: &self.world,
            inputs: &self.inputs,
        };
        let stack = self.stack.solve(&ctx)?;
        self.last = Some((time, stack.velocities.clone()));
        Ok(Tick {
            stack,
            kinematics_time,
            tick_time: start.elapsed(),
            dof: self.world.state.tree().dof(),
        })
    }
}
