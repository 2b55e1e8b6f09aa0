//! The phases of a program: which switched tasks each runs, their weights,
//! gains and targets there, and the transitions that end it
//! (`specs/README.md`, "Phases").

use super::{unique, Xyz};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One phase. The first listed runs from the start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseSpec {
    /// Its name (unique), in `summary.json` and the figures.
    pub name: String,
    /// The switched tasks on in this phase (`stage/task`, or the task alone
    /// when its name is unique). A task some phase lists is a switched
    /// task: on in the phases that list it, off in the others. A task no
    /// phase lists is always on. Only soft tasks (with a weight) switch.
    #[serde(default)]
    pub tasks: Vec<String>,
    /// Weights in this phase, by task (others: the task's own).
    #[serde(default, deserialize_with = "unique::map")]
    pub weights: BTreeMap<String, f64>,
    /// Gains in this phase, by task (others: the task's own).
    #[serde(default, deserialize_with = "unique::map")]
    pub gains: BTreeMap<String, f64>,
    /// Targets set on entering the phase, by `Track` task; kept after it.
    #[serde(default, deserialize_with = "unique::map")]
    pub targets: BTreeMap<String, PhaseTargetSpec>,
    /// Seconds over which switched tasks, weights and gains are blended
    /// from the phase before (default 0.5; 0 switches at once).
    #[serde(default = "half")]
    pub blend: f64,
    /// The transitions out, tried in order each tick; the first that holds fires.
    #[serde(default)]
    pub transitions: Vec<TransitionSpec>,
    /// Where to go when no transition has fired this long after entry; a
    /// timeout without `to` fails the program (the robot is stopped).
    #[serde(default)]
    pub timeout: Option<TimeoutSpec>,
}

/// A target a phase sets: the task's frame moves from where it is at entry
/// to this pose, along a minimum-jerk path of `duration` seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseTargetSpec {
    /// Position (default: the frame's at entry).
    #[serde(default)]
    pub position: Option<Xyz>,
    /// Orientation, roll-pitch-yaw (default: the frame's at entry).
    #[serde(default)]
    pub rpy: Option<Xyz>,
    /// The frame `position` and `rpy` are given in, a named collision body
    /// or a frame, taken where it is at the phase's entry (default: the
    /// task's reference frame).
    #[serde(default)]
    pub relative_to: Option<String>,
    /// How long the move takes (s, default the phase's `blend`).
    #[serde(default)]
    pub duration: Option<f64>,
}

/// A transition out of a phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionSpec {
    /// The phase it goes to.
    pub to: String,
    /// When it fires.
    pub when: ConditionSpec,
}

/// When a transition fires.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ConditionSpec {
    /// Every named task's residual at or below `tolerance` for `hold`
    /// seconds, once the phase's move of its target (if any) has arrived.
    Converged {
        /// The tasks (`stage/task` or a unique task name).
        tasks: Vec<String>,
        /// The largest residual that counts as converged.
        tolerance: f64,
        /// How long it must hold (s, default 0: at once).
        #[serde(default)]
        hold: f64,
    },
    /// This long after the phase's entry (s).
    After(f64),
    /// A quantity below a value.
    Below {
        /// The quantity.
        quantity: QuantitySpec,
        /// The value.
        value: f64,
    },
    /// A quantity above a value.
    Above {
        /// The quantity.
        quantity: QuantitySpec,
        /// The value.
        value: f64,
    },
}

/// A quantity a condition watches, evaluated after each tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum QuantitySpec {
    /// The distance between two frames' origins (named collision bodies or
    /// frames; m).
    Distance(String, String),
    /// A task's residual.
    Residual(String),
    /// The norm of the measured wrench's force (N).
    Force,
    /// The norm of the measured wrench's torque (N·m).
    Torque,
    /// The time since the phase's entry (s).
    Elapsed,
}

/// A phase's timeout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeoutSpec {
    /// Seconds after entry.
    pub after: f64,
    /// The phase to go to (none: the program fails).
    #[serde(default)]
    pub to: Option<String>,
}

fn half() -> f64 {
    0.5
}
