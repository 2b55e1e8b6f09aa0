//! Programs: phases of tasks run one after another, each ended by a
//! transition on an event (a task converged, a time, a quantity crossing a
//! value) or on a request, as an mc_rtc state machine or eTaSL's monitors.
//!
//! A phase says which switched tasks are on, their weights, gains and
//! targets. Entering one never makes the command jump:
//! - a task switched on comes in geometrically (the same time per decade)
//!   from [`FLOOR`] to fully on over the phase's `blend`, along a
//!   smoothstep; one switched off goes the same way down to the floor, then
//!   is off ([`Stage::set_activation`]);
//! - weights move geometrically too, gains linearly, along the same smoothstep;
//! - a target moves from where the task's frame is at entry to the phase's
//!   pose along a minimum-jerk path, its velocity fed forward.
//!
//! The controller calls `Program::before` once the tick's kinematics are
//! up to date (a transition fired at the last tick, or requested since,
//! is entered here) and `Program::after` with the tick's reports (the
//! transitions are tested here).
//!
//! [`Stage::set_activation`]: qpstack_core::Stage::set_activation

mod plan;

pub(crate) use plan::plan;

use crate::resolve::Anchor;
use nalgebra::{Rotation3, Vector3};
use qpstack_core::spatial::{Pose, Twist, Wrench};
use qpstack_core::stage::{StackResult, StageError};
use qpstack_core::{Context, Frame, Inputs, LinkId, Stack, World};
use thiserror::Error;

/// The fraction of its weight a task is switched on from and off to.
pub const FLOOR: f64 = 1e-8;

/// What a program refused or ran into.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProgramError {
    /// A transition was requested to a phase the program does not have.
    #[error("no phase `{name}` (phases: {phases})")]
    UnknownPhase {
        /// The name asked for.
        name: String,
        /// The program's phases.
        phases: String,
    },
    /// A phase timed out with nowhere to go: the program has failed.
    #[error("phase `{phase}` timed out after {after} s")]
    TimedOut {
        /// The phase.
        phase: String,
        /// Its timeout (s).
        after: f64,
    },
    /// A frame of a target or a quantity could not be evaluated.
    #[error("phase `{phase}`: {reason}")]
    Evaluation {
        /// The phase.
        phase: String,
        /// Why.
        reason: String,
    },
    /// A stage refused a weight or gain.
    #[error(transparent)]
    Stage(Box<StageError>),
}

impl From<StageError> for ProgramError {
    fn from(e: StageError) -> Self {
        Self::Stage(Box::new(e))
    }
}

/// One transition taken.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Transition {
    /// The time of the first tick of the new phase (s).
    pub time: f64,
    /// The phase left.
    pub from: String,
    /// The phase entered.
    pub to: String,
    /// Why: the condition that held, a timeout, or a request.
    pub why: String,
}

/// A constraint of the stack: `(stage, index)`.
pub(crate) type At = (usize, usize);

/// A task some phase switches, weighs or tunes.
#[derive(Debug, Clone)]
struct Tuned {
    at: At,
    /// The task's own weight (none: a hard task, whose gain alone a phase changes).
    weight: Option<f64>,
    /// The task's own gain.
    gain: f64,
}

/// A tuned task's state: activation, weight, gain.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Setting {
    on: f64,
    weight: Option<f64>,
    gain: f64,
}

/// A target a phase sets, resolved.
#[derive(Debug, Clone)]
struct PhaseTarget {
    at: At,
    frame: Frame,
    reference: LinkId,
    position: Option<Vector3<f64>>,
    rotation: Option<Rotation3<f64>>,
    relative_to: Option<Anchor>,
    duration: f64,
}

/// A quantity a condition watches.
#[derive(Debug, Clone)]
enum Quantity {
    Distance(Box<[Anchor; 2]>, String),
    Residual(At, String),
    Force,
    Torque,
    Elapsed,
}

/// When a transition fires.
#[derive(Debug, Clone)]
enum Condition {
    Converged {
        tasks: Vec<(At, String)>,
        tolerance: f64,
        hold: f64,
    },
    After(f64),
    Crosses {
        quantity: Quantity,
        value: f64,
        below: bool,
    },
}

#[derive(Debug, Clone)]
struct Rule {
    to: usize,
    when: Condition,
}

#[derive(Debug, Clone)]
struct Phase {
    name: String,
    /// Per tuned task: on (1) or off (0), its weight and gain here.
    settings: Vec<Setting>,
    targets: Vec<PhaseTarget>,
    blend: f64,
    rules: Vec<Rule>,
    timeout: Option<(f64, Option<usize>)>,
}

/// A target on its way.
#[derive(Debug, Clone)]
struct Move {
    at: At,
    start: Pose,
    end: Pose,
    /// `θu` of `R_startᵀ R_end`.
    turn: Vector3<f64>,
    from: f64,
    duration: f64,
}

impl Move {
    /// The pose and twist at `t`: minimum jerk `s = 10τ³ − 15τ⁴ + 6τ⁵`.
    fn at(&self, t: f64) -> (Pose, Twist) {
        let tau = ((t - self.from) / self.duration).clamp(0.0, 1.0);
        let s = tau.powi(3) * (10.0 + tau * (-15.0 + 6.0 * tau));
        let ds = 30.0 * tau * tau * (1.0 - tau).powi(2) / self.duration;
        let dp = self.end.translation - self.start.translation;
        let rotation = self.start.rotation * Rotation3::from_scaled_axis(self.turn * s);
        let pose = Pose::new(rotation, self.start.translation + dp * s);
        // R(s) = R₀ exp(s S(θu)): ω = ṡ R₀ θu in the reference axes.
        let w = self.start.rotation * self.turn * ds;
        (
            pose,
            Twist::new(dp.x * ds, dp.y * ds, dp.z * ds, w.x, w.y, w.z),
        )
    }
}

/// A program; see the module docs. Built from a spec's `phases`.
#[derive(Debug, Clone)]
pub struct Program {
    phases: Vec<Phase>,
    tuned: Vec<Tuned>,
    current: usize,
    entered: f64,
    /// Per tuned task, its setting at entry and now.
    from: Vec<Setting>,
    now: Vec<Setting>,
    moves: Vec<Move>,
    /// Per rule of the current phase: since when it has been converged.
    since: Vec<Option<f64>>,
    /// A transition to enter at the next tick, and why.
    next: Option<(usize, String)>,
    started: bool,
    failed: Option<ProgramError>,
    log: Vec<Transition>,
}

impl Program {
    fn new(phases: Vec<Phase>, tuned: Vec<Tuned>) -> Self {
        let now: Vec<Setting> = tuned
            .iter()
            .map(|t| Setting {
                on: 1.0,
                weight: t.weight,
                gain: t.gain,
            })
            .collect();
        Self {
            phases,
            tuned,
            current: 0,
            entered: 0.0,
            from: now.clone(),
            now,
            moves: Vec::new(),
            since: Vec::new(),
            next: None,
            started: false,
            failed: None,
            log: Vec::new(),
        }
    }

    /// The phases' names, in the spec's order (the `phase` column's indices).
    pub fn phases(&self) -> impl Iterator<Item = &str> {
        self.phases.iter().map(|p| p.name.as_str())
    }

    /// The current phase's index.
    pub fn phase(&self) -> usize {
        self.current
    }

    /// The current phase's name.
    pub fn phase_name(&self) -> &str {
        &self.phases[self.current].name
    }

    /// Whether the current phase is final: no transition or timeout leads out.
    pub fn finished(&self) -> bool {
        let p = &self.phases[self.current];
        p.rules.is_empty() && p.timeout.is_none()
    }

    /// The transitions taken so far, in order.
    pub fn transitions(&self) -> &[Transition] {
        &self.log
    }

    /// Why the program failed, if it has.
    pub fn failure(&self) -> Option<&ProgramError> {
        self.failed.as_ref()
    }

    /// Asks for phase `name` from the next tick on, whatever the current
    /// phase's transitions say.
    pub fn request(&mut self, name: &str) -> Result<(), ProgramError> {
        let to = self
            .phases
            .iter()
            .position(|p| p.name == name)
            .ok_or_else(|| ProgramError::UnknownPhase {
                name: name.to_string(),
                phases: self.phases().collect::<Vec<_>>().join(", "),
            })?;
        self.next = Some((to, "requested".to_string()));
        Ok(())
    }

    /// Enters a pending phase, then sets every tuned task's weight and gain
    /// and every moving target for time `t`.
    pub(crate) fn before(
        &mut self,
        t: f64,
        world: &World,
        stack: &mut Stack,
    ) -> Result<(), ProgramError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if !self.started {
            self.started = true;
            self.enter(0, t, world, stack)?;
            // The first phase holds from the first tick: nothing to blend from.
            self.from.clone_from(&self.phases[0].settings);
        } else if let Some((to, why)) = self.next.take() {
            self.log.push(Transition {
                time: t,
                from: self.phases[self.current].name.clone(),
                to: self.phases[to].name.clone(),
                why,
            });
            self.enter(to, t, world, stack)?;
        }
        let phase = &self.phases[self.current];
        let s = if phase.blend > 0.0 {
            smoothstep((t - self.entered) / phase.blend)
        } else {
            1.0
        };
        for (i, tuned) in self.tuned.iter().enumerate() {
            let (a, b) = (self.from[i], phase.settings[i]);
            let now = Setting {
                on: geometric(a.on, b.on, s),
                weight: a.weight.zip(b.weight).map(|(a, b)| geometric(a, b, s)),
                gain: a.gain + s * (b.gain - a.gain),
            };
            if now != self.now[i] {
                let stage = &mut stack.stages_mut()[tuned.at.0];
                if let Some(w) = now.weight {
                    stage.set_activation(tuned.at.1, now.on)?;
                    stage.set_weight(tuned.at.1, w)?;
                }
                stage.set_gain(tuned.at.1, now.gain)?;
                self.now[i] = now;
            }
        }
        for m in &self.moves {
            let (pose, twist) = m.at(t);
            let stage = &mut stack.stages_mut()[m.at.0];
            if let Some(task) = stage.task_mut(m.at.1) {
                task.set_target(&pose, &twist)
                    .map_err(|e| self.evaluation(e.to_string()))?;
            }
        }
        self.moves.retain(|m| t < m.from + m.duration);
        Ok(())
    }

    /// Tests the current phase's transitions and timeout on the tick solved
    /// at `t` (its reports, the world, the wrench).
    pub(crate) fn after(
        &mut self,
        t: f64,
        result: &StackResult,
        world: &World,
        wrench: &Wrench,
    ) -> Result<(), ProgramError> {
        if self.next.is_some() || self.failed.is_some() {
            return Ok(());
        }
        let elapsed = t - self.entered;
        let phase = &self.phases[self.current];
        let residual = |at: At| {
            result
                .stages
                .get(at.0)
                .and_then(|s| s.tasks.get(at.1))
                .map_or(f64::NAN, |r| r.residual)
        };
        for (i, rule) in phase.rules.iter().enumerate() {
            let why = match &rule.when {
                Condition::Converged {
                    tasks,
                    tolerance,
                    hold,
                } => {
                    // A task whose target is still on its way has not converged.
                    let all = tasks.iter().all(|(at, _)| {
                        residual(*at) <= *tolerance && self.moves.iter().all(|m| m.at != *at)
                    });
                    let since = if all {
                        *self.since[i].get_or_insert(t)
                    } else {
                        self.since[i] = None;
                        continue;
                    };
                    // A hold of k ticks is met at the k-th tick after the first.
                    (t - since >= hold - 1e-9).then(|| {
                        let names: Vec<&str> = tasks.iter().map(|(_, n)| n.as_str()).collect();
                        format!(
                            "{} converged (residual ≤ {tolerance}) for {hold} s",
                            names.join(", ")
                        )
                    })
                }
                Condition::After(d) => (elapsed >= d - 1e-9).then(|| format!("after {d} s")),
                Condition::Crosses {
                    quantity,
                    value,
                    below,
                } => {
                    let (x, name) = match quantity {
                        Quantity::Distance(frames, name) => {
                            let [a, b] = &**frames;
                            let root = world.state.tree().root();
                            let pose = |f: &Anchor| {
                                f.pose(world, root)
                                    .map_err(|e| self.evaluation(e.to_string()))
                            };
                            let d = (pose(a)?.translation - pose(b)?.translation).norm();
                            (d, name.clone())
                        }
                        Quantity::Residual(at, name) => {
                            (residual(*at), format!("residual of {name}"))
                        }
                        Quantity::Force => (wrench.fixed_rows::<3>(0).norm(), "force".into()),
                        Quantity::Torque => (wrench.fixed_rows::<3>(3).norm(), "torque".into()),
                        Quantity::Elapsed => (elapsed, "elapsed time".into()),
                    };
                    let holds = if *below { x < *value } else { x > *value };
                    holds.then(|| {
                        format!("{name} {x:.4} {} {value}", if *below { "<" } else { ">" })
                    })
                }
            };
            if let Some(why) = why {
                self.next = Some((rule.to, why));
                return Ok(());
            }
        }
        if let Some((after, to)) = phase.timeout {
            if elapsed >= after - 1e-9 {
                match to {
                    Some(to) => self.next = Some((to, format!("timeout after {after} s"))),
                    None => {
                        self.failed = Some(ProgramError::TimedOut {
                            phase: phase.name.clone(),
                            after,
                        })
                    }
                }
            }
        }
        Ok(())
    }

    /// Enters phase `to` at `t`: blends start from the values now, targets
    /// from where their frames are.
    fn enter(
        &mut self,
        to: usize,
        t: f64,
        world: &World,
        stack: &mut Stack,
    ) -> Result<(), ProgramError> {
        self.current = to;
        self.entered = t;
        self.from.clone_from(&self.now);
        self.since = vec![None; self.phases[to].rules.len()];
        let phase = &self.phases[to];
        // A task switched on takes its relation as it is now (a grasp closes).
        let inputs = Inputs::at(t);
        let ctx = Context {
            world,
            inputs: &inputs,
        };
        for (i, tuned) in self.tuned.iter().enumerate() {
            if self.now[i].on == 0.0 && phase.settings[i].on > 0.0 {
                if let Some(task) = stack.stages_mut()[tuned.at.0].task_mut(tuned.at.1) {
                    task.restart(&ctx)
                        .map_err(|e| self.evaluation(e.to_string()))?;
                }
            }
        }
        let mut moves = Vec::new();
        for target in &phase.targets {
            let pose = |f: &Frame| {
                world
                    .pose(f, target.reference)
                    .map_err(|e| self.evaluation(e.to_string()))
            };
            let start = pose(&target.frame)?;
            let frame = match &target.relative_to {
                Some(a) => a
                    .pose(world, target.reference)
                    .map_err(|e| self.evaluation(e.to_string()))?,
                None => Pose::identity(),
            };
            let end = Pose::new(
                target
                    .rotation
                    .map_or(start.rotation, |r| frame.rotation * r),
                target
                    .position
                    .map_or(start.translation, |p| frame.transform_point(&p)),
            );
            let turn = (start.rotation.inverse() * end.rotation).scaled_axis();
            moves.push(Move {
                at: target.at,
                start,
                end,
                turn,
                from: t,
                duration: target.duration,
            });
        }
        // A task a new phase moves again starts over from where it is.
        self.moves.retain(|m| moves.iter().all(|n| n.at != m.at));
        self.moves.extend(moves);
        Ok(())
    }

    fn evaluation(&self, reason: String) -> ProgramError {
        ProgramError::Evaluation {
            phase: self.phases[self.current].name.clone(),
            reason,
        }
    }
}

/// `3s² − 2s³` of `s` clamped to `[0, 1]`.
fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// `a^(1−s) b^s`, with 0 standing for [`FLOOR`] times the other end until
/// `s` reaches it.
fn geometric(a: f64, b: f64, s: f64) -> f64 {
    if s <= 0.0 {
        return a;
    }
    if s >= 1.0 || a == b {
        return b;
    }
    let (a, b) = match (a == 0.0, b == 0.0) {
        (true, _) => (b * FLOOR, b),
        (_, true) => (a, a * FLOOR),
        _ => (a, b),
    };
    a.powf(1.0 - s) * b.powf(s)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail by panicking
    use super::*;

    #[test]
    fn a_weight_blends_geometrically_and_a_switch_starts_from_the_floor() {
        assert_eq!(geometric(1.0, 100.0, 0.5), 10.0);
        assert_eq!(geometric(0.0, 2.0, 0.0), 0.0);
        assert!((geometric(0.0, 2.0, 0.5) - 2.0 * FLOOR.sqrt()).abs() < 1e-15);
        assert!((geometric(2.0, 0.0, 0.999_999) - 2.0 * FLOOR.powf(0.999_999)).abs() < 1e-20);
        assert_eq!(geometric(2.0, 0.0, 1.0), 0.0);
        assert_eq!(smoothstep(-1.0), 0.0);
        assert_eq!(smoothstep(0.5), 0.5);
        assert_eq!(smoothstep(2.0), 1.0);
    }

    #[test]
    fn a_move_is_minimum_jerk_with_its_velocity_the_derivative_of_its_pose() {
        let start = Pose::from_xyz_rpy([0.1, 0.2, 0.3], [0.1, -0.2, 0.3]);
        let end = Pose::from_xyz_rpy([0.4, -0.1, 0.5], [-0.3, 0.2, 1.0]);
        let m = Move {
            at: (0, 0),
            start,
            end,
            turn: (start.rotation.inverse() * end.rotation).scaled_axis(),
            from: 1.0,
            duration: 2.0,
        };
        let (p0, v0) = m.at(1.0);
        let (p1, v1) = m.at(3.0);
        assert!((p0.translation - start.translation).norm() < 1e-15);
        assert!((p1.translation - end.translation).norm() < 1e-12);
        assert!((p1.rotation.inverse() * end.rotation).angle() < 1e-12);
        assert_eq!((v0.norm(), v1.norm()), (0.0, 0.0), "at rest at both ends");
        // The twist is the derivative of the pose, by central differences.
        for t in [1.3, 2.0, 2.7] {
            let h = 1e-6;
            let ((a, _), (b, _), (_, v)) = (m.at(t - h), m.at(t + h), m.at(t));
            let dp = (b.translation - a.translation) / (2.0 * h);
            // The skew part of B Aᵀ ≈ I + S(2hω) (an angle from its trace loses digits).
            let d = (b.rotation * a.rotation.inverse()).into_inner();
            let w = nalgebra::Vector3::new(
                d[(2, 1)] - d[(1, 2)],
                d[(0, 2)] - d[(2, 0)],
                d[(1, 0)] - d[(0, 1)],
            ) / (4.0 * h);
            assert!(
                (dp - v.fixed_rows::<3>(0)).norm() < 1e-7,
                "{t}: {dp} {}",
                v.fixed_rows::<3>(0)
            );
            assert!(
                (w - v.fixed_rows::<3>(3)).norm() < 1e-7,
                "{t}: {w} {}",
                v.fixed_rows::<3>(3)
            );
        }
    }
}
