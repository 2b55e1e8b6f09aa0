//! Motion measures of the joint command a run sends, so a run that
//! commands what no robot could execute says so: each joint's largest
//! acceleration, its reversals and the share of ticks it spends at its
//! velocity bound, kept by a running [`MotionMeter`] (one `push` a tick)
//! and written as `summary.json`'s `motion` ([`Motion`]).
//!
//! The definitions (a contract): the acceleration of joint `i` at tick `k ≥ 1`
//! is `|q̇_i(k) − q̇_i(k−1)| / Δt`; the first command's jump from rest,
//! `|q̇_i(0)| / Δt`, is the *start* acceleration, kept apart (a step
//! every velocity-resolved controller takes when it starts with an error,
//! not motion the controller makes along the run); a reversal is a tick where `q̇_i(k) · q̇_i(k−1) < 0` with a jump
//! `|q̇_i(k) − q̇_i(k−1)| > 0.1` ([`REVERSAL_JUMP`]); a joint is at its
//! velocity bound when `|q̇_i| ≥ (1 − 10⁻³) · v_max,i` ([`AT_BOUND`]), a
//! joint without a finite bound never. Tick `k` is at time `k Δt`.

use qpstack_core::numeric::nan_max;
use serde::Serialize;
use std::collections::BTreeMap;

/// The smallest jump of a sign change that counts as a reversal (rad/s or m/s).
pub const REVERSAL_JUMP: f64 = 0.1;

/// How close to its bound a joint's speed is at it: `|q̇| ≥ (1 − AT_BOUND) v_max`.
pub const AT_BOUND: f64 = 1e-3;

/// Why a command could not be taken in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// The command is not one number per joint.
    #[error("a command of {got} joint velocities for {expected} joints")]
    Length {
        /// The joints measured.
        expected: usize,
        /// The command's length.
        got: usize,
    },
}

/// A joint the meter measures.
#[derive(Debug, Clone, PartialEq)]
pub struct MeteredJoint {
    /// Its name.
    pub name: String,
    /// The hard velocity bound `v_max` in force (`∞` for none).
    pub bound: f64,
    /// Whether it moves linearly (m/s) rather than turning (rad/s).
    pub linear: bool,
}

/// One joint's measures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointMotion {
    /// Its largest acceleration (rad/s² or m/s²).
    pub max_acceleration: f64,
    /// When it was first reached (s).
    pub max_acceleration_time: f64,
    /// Its reversals.
    pub reversals: usize,
    /// The fraction of ticks at its velocity bound (absent without a bound).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at_velocity_bound: Option<f64>,
    /// Whether it moves linearly (m/s), for the printed units.
    #[serde(skip)]
    pub linear: bool,
}

/// `summary.json`'s `motion`: the largest acceleration of any joint, where
/// and when; the reversals of every joint together and how many joints
/// reverse; the fraction of ticks where some joint is at its velocity bound
/// (absent when no joint has one); and each joint's own.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Motion {
    /// The largest acceleration of any joint (rad/s² or m/s²).
    pub max_acceleration: f64,
    /// The joint it was reached by.
    pub max_acceleration_joint: String,
    /// When it was first reached (s).
    pub max_acceleration_time: f64,
    /// Reversals, every joint's together.
    pub reversals: usize,
    /// The joints with any reversal.
    pub reversal_joints: usize,
    /// The fraction of ticks where at least one joint is at its velocity bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at_velocity_bound: Option<f64>,
    /// The first command's largest jump from rest over `Δt` (rad/s² or m/s²).
    pub start_acceleration: f64,
    /// The joint it is the jump of.
    pub start_acceleration_joint: String,
    /// Per joint, by name.
    pub joints: BTreeMap<String, JointMotion>,
}

/// Units of a joint's velocity and acceleration.
fn units(linear: bool) -> (&'static str, &'static str) {
    if linear {
        ("m/s", "m/s²")
    } else {
        ("rad/s", "rad/s²")
    }
}

impl Motion {
    /// The printed line: `motion: largest acceleration …, N reversals, F % of
    /// ticks at a velocity bound`.
    pub fn line(&self) -> String {
        let linear = self
            .joints
            .get(&self.max_acceleration_joint)
            .is_some_and(|j| j.linear);
        let bound = match self.at_velocity_bound {
            Some(f) => format!("{:.1} % of ticks at a velocity bound", 100.0 * f),
            None => "no velocity bound".into(),
        };
        let start_linear = self
            .joints
            .get(&self.start_acceleration_joint)
            .is_some_and(|j| j.linear);
        format!(
            "motion: largest acceleration {:.4e} {} (joint {} at t = {:.3} s), {} reversal{}, {bound}; \
             the first command from rest {:.4e} {} (joint {})",
            self.max_acceleration,
            units(linear).1,
            self.max_acceleration_joint,
            self.max_acceleration_time,
            self.reversals,
            if self.reversals == 1 { "" } else { "s" },
            self.start_acceleration,
            units(start_linear).1,
            self.start_acceleration_joint,
        )
    }

    /// The warning a run with any reversal prints, naming the joint with the
    /// most (the first by name of those with as many); `None` without one.
    pub fn warning(&self) -> Option<String> {
        let (name, worst) = self.joints.iter().filter(|(_, j)| j.reversals > 0).fold(
            None,
            |best: Option<(&String, &JointMotion)>, (n, j)| match best {
                Some((_, b)) if b.reversals >= j.reversals => best,
                _ => Some((n, j)),
            },
        )?;
        let times = match worst.reversals {
            1 => "once".to_string(),
            n => format!("{n} times"),
        };
        let others = match self.reversal_joints.saturating_sub(1) {
            0 => String::new(),
            1 => ", and 1 other joint reverses too".into(),
            n => format!(", and {n} other joints reverse too"),
        };
        Some(format!(
            "warning: {name} reverses {times} (the command flips sign with a jump above {REVERSAL_JUMP} {}){others}; the motion is not executable on a robot",
            units(worst.linear).0
        ))
    }
}

/// The running measures: [`push`](Self::push) each tick's command, then
/// [`finish`](Self::finish). It allocates only when made.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionMeter {
    joints: Vec<MeteredJoint>,
    /// The command of the tick before (zero: the robot starts at rest).
    previous: Vec<f64>,
    /// The first command's largest jump from rest over `Δt`, and its joint.
    start: Option<(f64, usize)>,
    /// Per joint, the largest acceleration and the time it was first reached.
    max: Vec<Option<(f64, f64)>>,
    reversals: Vec<usize>,
    at_bound: Vec<usize>,
    /// Ticks where some joint was at its bound.
    any_at_bound: usize,
    /// The largest acceleration of any joint: its value, joint and time.
    overall: Option<(f64, usize, f64)>,
    /// The largest `|q̇_i(k) − q̇_i(k−1)|` of any joint and tick, the first
    /// from rest included (NaN once a jump is NaN).
    largest_change: Option<f64>,
    ticks: usize,
}

impl MotionMeter {
    /// A meter of `joints`, at rest.
    pub fn new(joints: Vec<MeteredJoint>) -> Self {
        let n = joints.len();
        Self {
            joints,
            previous: vec![0.0; n],
            start: None,
            max: vec![None; n],
            reversals: vec![0; n],
            at_bound: vec![0; n],
            any_at_bound: 0,
            overall: None,
            largest_change: None,
            ticks: 0,
        }
    }

    /// Takes in one tick's command (one velocity per joint, in the order
    /// given to [`new`](Self::new)), `dt` after the one before; ties keep
    /// the earlier tick, then the earlier joint. A non-finite acceleration
    /// is never the largest.
    pub fn push(&mut self, command: &[f64], dt: f64) -> Result<(), MotionError> {
        if command.len() != self.joints.len() {
            return Err(MotionError::Length {
                expected: self.joints.len(),
                got: command.len(),
            });
        }
        let t = self.ticks as f64 * dt;
        let mut any = false;
        for (i, (&now, joint)) in command.iter().zip(&self.joints).enumerate() {
            let before = self.previous[i];
            let jump = (now - before).abs();
            self.largest_change = Some(nan_max(self.largest_change.unwrap_or(0.0), jump));
            let a = jump / dt;
            if self.ticks == 0 {
                if a.is_finite() && !matches!(self.start, Some((m, _)) if m >= a) {
                    self.start = Some((a, i));
                }
            } else if a.is_finite() {
                if !matches!(self.max[i], Some((m, _)) if m >= a) {
                    self.max[i] = Some((a, t));
                }
                if !matches!(self.overall, Some((m, _, _)) if m >= a) {
                    self.overall = Some((a, i, t));
                }
            }
            if now * before < 0.0 && jump > REVERSAL_JUMP {
                self.reversals[i] += 1;
            }
            if joint.bound.is_finite() && now.abs() >= (1.0 - AT_BOUND) * joint.bound {
                self.at_bound[i] += 1;
                any = true;
            }
        }
        if any {
            self.any_at_bound += 1;
        }
        self.previous.copy_from_slice(command);
        self.ticks += 1;
        Ok(())
    }

    /// The largest change of one joint's command from one tick to the next,
    /// the first from rest included (`summary.json`'s
    /// `max_command_change`); `None` before the first tick.
    pub fn largest_change(&self) -> Option<f64> {
        self.largest_change
    }

    /// The measures so far; `None` before two ticks with finite commands.
    pub fn finish(&self) -> Option<Motion> {
        let (max_acceleration, at, max_acceleration_time) = self.overall?;
        let (start_acceleration, started) = self.start?;
        let ticks = self.ticks as f64;
        let bounded = self.joints.iter().any(|j| j.bound.is_finite());
        let mut joints = BTreeMap::new();
        for (i, joint) in self.joints.iter().enumerate() {
            let Some((max_acceleration, max_acceleration_time)) = self.max[i] else {
                continue;
            };
            joints.insert(
                joint.name.clone(),
                JointMotion {
                    max_acceleration,
                    max_acceleration_time,
                    reversals: self.reversals[i],
                    at_velocity_bound: joint
                        .bound
                        .is_finite()
                        .then(|| self.at_bound[i] as f64 / ticks),
                    linear: joint.linear,
                },
            );
        }
        Some(Motion {
            max_acceleration,
            max_acceleration_joint: self.joints[at].name.clone(),
            max_acceleration_time,
            reversals: self.reversals.iter().sum(),
            reversal_joints: self.reversals.iter().filter(|r| **r > 0).count(),
            at_velocity_bound: bounded.then(|| self.any_at_bound as f64 / ticks),
            start_acceleration,
            start_acceleration_joint: self.joints[started].name.clone(),
            joints,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail by panicking
    use super::*;

    fn joint(name: &str, bound: f64) -> MeteredJoint {
        MeteredJoint {
            name: name.into(),
            bound,
            linear: false,
        }
    }

    fn measure(joints: Vec<MeteredJoint>, series: &[&[f64]], dt: f64) -> Motion {
        let mut m = MotionMeter::new(joints);
        for c in series {
            m.push(c, dt).unwrap();
        }
        m.finish().unwrap()
    }

    #[test]
    fn reversals_count_sign_changes_with_a_jump_above_a_tenth() {
        let m = measure(
            vec![joint("a", f64::INFINITY), joint("b", f64::INFINITY)],
            &[
                &[0.5, 0.3],
                &[-0.5, 0.9],  // a reverses; b jumps without a sign change
                &[0.5, -0.04], // a reverses; b changes sign by 0.94: reverses
                &[0.5, 0.04],  // b changes sign by 0.08: not a reversal
                &[-0.5, 0.0],  // a reverses; b reaches 0: no sign change
                &[-0.5, -1.0], // b from 0: no sign change
            ],
            0.01,
        );
        assert_eq!(m.joints["a"].reversals, 3);
        assert_eq!(m.joints["b"].reversals, 1);
        assert_eq!((m.reversals, m.reversal_joints), (4, 2));
        // No bound: no fraction, overall or per joint.
        assert_eq!(m.at_velocity_bound, None);
        assert_eq!(m.joints["a"].at_velocity_bound, None);
        let json = serde_json::to_value(&m).unwrap();
        assert!(json.get("at_velocity_bound").is_none());
        assert!(json["joints"]["a"].get("at_velocity_bound").is_none());
        assert!(json["joints"]["a"].get("linear").is_none());
    }

    #[test]
    fn the_largest_acceleration_its_joint_and_time() {
        let dt = 0.5;
        let m = measure(
            vec![joint("a", f64::INFINITY), joint("b", f64::INFINITY)],
            &[
                &[4.0, 0.0],  // a from rest: 8, the start, not counted below
                &[1.0, -2.0], // a: 6, b: 4
                &[0.0, -0.5], // a: 2, b: 3
                &[3.0, 1.5],  // a: 6 (its first 6 stays), b: 4 (its first 4 stays)
            ],
            dt,
        );
        assert_eq!(m.start_acceleration, 8.0);
        assert_eq!(m.start_acceleration_joint, "a");
        assert_eq!(m.max_acceleration, 6.0);
        assert_eq!(m.max_acceleration_joint, "a");
        assert_eq!(m.max_acceleration_time, 0.5);
        assert_eq!(m.joints["a"].max_acceleration, 6.0);
        assert_eq!(m.joints["b"].max_acceleration, 4.0);
        assert_eq!(m.joints["b"].max_acceleration_time, 0.5);
        // -2.0 → -0.5 → 1.5: the second is a sign change with a jump of 2.
        assert_eq!(m.joints["b"].reversals, 1);
    }

    #[test]
    fn the_first_tick_from_rest_is_the_start_and_one_tick_measures_nothing() {
        let m = measure(vec![joint("a", f64::INFINITY)], &[&[-0.3], &[-0.3]], 0.1);
        assert!((m.start_acceleration - 3.0).abs() < 1e-12);
        assert_eq!(m.start_acceleration_joint, "a");
        assert_eq!((m.max_acceleration, m.max_acceleration_time), (0.0, 0.1));
        assert_eq!(m.reversals, 0);
        let mut one = MotionMeter::new(vec![joint("a", 1.0)]);
        one.push(&[0.5], 0.1).unwrap();
        assert_eq!(one.finish(), None, "no acceleration between two ticks yet");
    }

    #[test]
    fn the_fraction_of_ticks_at_a_velocity_bound() {
        let m = measure(
            vec![
                joint("a", 1.0),
                joint("b", 2.0),
                joint("free", f64::INFINITY),
            ],
            &[
                &[1.0, 0.0, 100.0],   // a at its bound
                &[-0.9995, 0.0, 0.0], // a within 1e-3 of it
                &[0.998, -2.0, 0.0],  // b at its bound, a not
                &[0.0, 1.9, 0.0],     // none
                &[-1.0, 2.0, 0.0],    // both: one tick
            ],
            0.01,
        );
        assert_eq!(m.joints["a"].at_velocity_bound, Some(3.0 / 5.0));
        assert_eq!(m.joints["b"].at_velocity_bound, Some(2.0 / 5.0));
        assert_eq!(m.joints["free"].at_velocity_bound, None);
        assert_eq!(m.at_velocity_bound, Some(4.0 / 5.0));
    }

    #[test]
    fn a_command_of_the_wrong_length_is_refused_and_no_tick_is_nothing() {
        let mut m = MotionMeter::new(vec![joint("a", 1.0)]);
        assert_eq!(m.finish(), None);
        assert_eq!(
            m.push(&[0.0, 1.0], 0.01),
            Err(MotionError::Length {
                expected: 1,
                got: 2
            })
        );
        // The refused command was not taken in.
        assert_eq!(m.largest_change(), None);
    }

    #[test]
    fn the_largest_change_counts_the_start_from_rest() {
        let mut m = MotionMeter::new(vec![joint("a", 1.0), joint("b", 1.0)]);
        m.push(&[0.3, -0.5], 0.01).unwrap();
        assert_eq!(m.largest_change(), Some(0.5));
        m.push(&[0.2, 0.1], 0.01).unwrap();
        assert_eq!(m.largest_change(), Some(0.6));
        m.push(&[0.2, f64::NAN], 0.01).unwrap();
        assert!(m.largest_change().unwrap().is_nan(), "NaN is never skipped");
    }

    #[test]
    fn the_printed_line_and_the_warning() {
        let mut joints = vec![joint("elbow", 1.0), joint("wrist", 1.0)];
        joints.push(MeteredJoint {
            name: "base_x".into(),
            bound: f64::INFINITY,
            linear: true,
        });
        let m = measure(
            joints,
            &[
                &[1.0, 0.5, 0.0],   // elbow at its bound
                &[-1.0, -0.5, 0.0], // both reverse, elbow at its bound
                &[1.0, -0.5, 0.0],  // elbow reverses, at its bound
                &[0.5, 0.0, 40.0],  // the base: 4000 m/s²
            ],
            0.01,
        );
        assert_eq!(
            m.line(),
            "motion: largest acceleration 4.0000e3 m/s² (joint base_x at t = 0.030 s), \
             3 reversals, 75.0 % of ticks at a velocity bound; \
             the first command from rest 1.0000e2 rad/s² (joint elbow)"
        );
        assert_eq!(
            m.warning().unwrap(),
            "warning: elbow reverses 2 times (the command flips sign with a jump above 0.1 rad/s), \
             and 1 other joint reverses too; the motion is not executable on a robot"
        );
        let calm = measure(vec![joint("a", f64::INFINITY)], &[&[0.2], &[0.25]], 0.01);
        assert_eq!(calm.warning(), None);
        assert_eq!(
            calm.line(),
            "motion: largest acceleration 5.0000e0 rad/s² (joint a at t = 0.010 s), \
             0 reversals, no velocity bound; the first command from rest 2.0000e1 rad/s² (joint a)"
        );
        let once = measure(vec![joint("a", 1.0)], &[&[0.2], &[-0.2]], 0.01);
        assert_eq!(
            once.warning().unwrap(),
            "warning: a reverses once (the command flips sign with a jump above 0.1 rad/s); \
             the motion is not executable on a robot"
        );
        assert!(once.line().contains("1 reversal, 0.0 % of ticks"));
    }
}
