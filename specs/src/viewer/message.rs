//! What crosses the live page's WebSocket. To the page: the scene once
//! ([`Hello`]), then the latest [`Frame`], as often as the page takes them.
//! From the page: a [`Request`], parsed and checked here ([`Check::parse`])
//! before anything reaches the controller; a message that fails is refused
//! with its reason.

use crate::scene::Solid;
use crate::scene::{HeightLimit, Obstacle};
use serde::{Deserialize, Serialize};

/// The most bytes a message from a page may have.
pub const MAX_MESSAGE: usize = 4096;

/// The largest coordinate a dragged target may have (m).
pub const MAX_REACH: f64 = 100.0;

/// The slowest and fastest speeds a page may ask for.
pub const SPEEDS: (f64, f64) = (0.05, 20.0);

/// A page's request, checked: every number finite and in range, every task
/// and phase one the viewer knows.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// Hold task `task`'s target at `position` (world, m) from the next tick.
    Target {
        /// `stage/task`.
        task: String,
        /// The dropped position.
        position: [f64; 3],
    },
    /// Return task `task`'s target to its trajectory.
    Release {
        /// `stage/task`.
        task: String,
    },
    /// Set task `task`'s weight.
    Weight {
        /// `stage/task`.
        task: String,
        /// The new weight (> 0).
        value: f64,
    },
    /// Set task `task`'s gain.
    Gain {
        /// `stage/task`.
        task: String,
        /// The new gain (≥ 0).
        value: f64,
    },
    /// Ask the program for the transition to phase `to`.
    Phase {
        /// The phase.
        to: String,
    },
    /// Stop the clock (the robot holds still).
    Pause {},
    /// Start the clock again.
    Resume {},
    /// Start the run again from the spec's initial state.
    Reset {},
    /// Run at `value` times real time.
    Speed {
        /// The factor, within [`SPEEDS`].
        value: f64,
    },
}

/// A task as the page lists it, with its weight (none: hard) and gain.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskInfo {
    /// `stage/task`.
    pub name: String,
    /// Its weight; none for a hard task.
    pub weight: Option<f64>,
    /// Its gain.
    pub gain: f64,
    /// Whether it has a target the page can drag.
    pub target: bool,
}

/// The scene, sent once to each page as it connects.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hello {
    /// Always `"scene"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The page's title.
    pub title: String,
    /// Drawn link names.
    pub links: Vec<String>,
    /// Each drawn link's parent among `links`.
    pub parents: Vec<Option<usize>>,
    /// The grasp's grippers, indices into `links`.
    pub grasp: Option<[usize; 2]>,
    /// Frames whose paths are drawn: `(label, index into links)`.
    pub tools: Vec<(String, usize)>,
    /// Obstacles (`frame` indexes `links`).
    pub obstacles: Vec<Obstacle>,
    /// Height limits (`frame` indexes `links`).
    pub heights: Vec<HeightLimit>,
    /// The robot and world as shaded solids.
    pub solids: Vec<Solid>,
    /// Every task.
    pub tasks: Vec<TaskInfo>,
    /// The tasks whose targets each frame carries, in `Frame::targets` order.
    pub targets: Vec<String>,
    /// The names of `Frame::series`.
    pub series: Vec<String>,
    /// A program's phases (empty without one).
    pub phases: Vec<String>,
    /// Whether the page may pause, reset and change the speed (a live run;
    /// a user's own loop keeps its clock).
    pub clock: bool,
}

/// One state of the robot, as the page draws it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Always `"frame"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The controller's time (s).
    pub t: f64,
    /// Ticks so far.
    pub tick: u64,
    /// Every drawn link's world position, `[x, y, z, …]` in 0.1 mm.
    pub positions: Vec<i64>,
    /// Every solid carrier's world pose (7 integers each, see [`Solid::pose`]).
    pub poses: Vec<i64>,
    /// Each of `Hello::targets`' world position in 0.1 mm (none: unknown).
    pub targets: Vec<Option<[i64; 3]>>,
    /// Which targets are held where they were dropped.
    pub held: Vec<bool>,
    /// Each series' value (none: not finite, or no tick yet).
    pub series: Vec<Option<f64>>,
    /// Every task's weight and gain now, in `Hello::tasks` order.
    pub weights: Vec<Option<f64>>,
    /// Every task's gain now.
    pub gains: Vec<f64>,
    /// The program's phase now.
    pub phase: Option<String>,
    /// Whether the last tick failed (the robot was stopped).
    pub failed: bool,
    /// Whether the clock is stopped.
    pub paused: bool,
    /// The speed (× real time).
    pub speed: f64,
    /// Pages connected.
    pub clients: usize,
    /// The last thing the run refused or reported.
    pub notice: Option<String>,
}

/// What a page is told of a message it sent that was refused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Refused<'a> {
    /// Always `"refused"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Why.
    pub reason: &'a str,
}

/// The names a request may use.
#[derive(Debug, Clone, Default)]
pub struct Check {
    /// Every task.
    pub tasks: Vec<String>,
    /// The tasks with a target.
    pub targets: Vec<String>,
    /// The program's phases.
    pub phases: Vec<String>,
    /// Whether pause, resume, reset and speed apply.
    pub clock: bool,
}

impl Check {
    /// The request in `text`, or why it is refused.
    pub fn parse(&self, text: &str) -> Result<Request, String> {
        if text.len() > MAX_MESSAGE {
            return Err(format!(
                "a message of {} bytes (at most {MAX_MESSAGE})",
                text.len()
            ));
        }
        let request: Request =
            serde_json::from_str(text).map_err(|e| format!("not a request: {e}"))?;
        let known = |task: &str, among: &[String], what: &str| {
            if among.iter().any(|t| t == task) {
                Ok(())
            } else {
                Err(format!("no {what} `{task}` (known: {})", among.join(", ")))
            }
        };
        match &request {
            Request::Target { task, position } => {
                known(task, &self.targets, "task with a target")?;
                if position
                    .iter()
                    .any(|x| !x.is_finite() || x.abs() > MAX_REACH)
                {
                    return Err(format!(
                        "target position {position:?}: each coordinate must be finite and within {MAX_REACH} m"
                    ));
                }
            }
            Request::Release { task } => known(task, &self.targets, "task with a target")?,
            Request::Weight { task, value } => {
                known(task, &self.tasks, "task")?;
                if !(value.is_finite() && *value > 0.0) {
                    return Err(format!("weight {value}: must be finite and > 0"));
                }
            }
            Request::Gain { task, value } => {
                known(task, &self.tasks, "task")?;
                if !(value.is_finite() && *value >= 0.0) {
                    return Err(format!("gain {value}: must be finite and ≥ 0"));
                }
            }
            Request::Phase { to } => known(to, &self.phases, "phase")?,
            Request::Speed { value } if !(SPEEDS.0..=SPEEDS.1).contains(value) => {
                return Err(format!(
                    "speed {value}: must be within {}–{}",
                    SPEEDS.0, SPEEDS.1
                ));
            }
            Request::Pause {} | Request::Resume {} | Request::Reset {} | Request::Speed { .. }
                if !self.clock =>
            {
                return Err("this viewer's loop keeps its own clock".into());
            }
            _ => {}
        }
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check() -> Check {
        Check {
            tasks: vec!["arm/tool".into(), "arm/posture".into()],
            targets: vec!["arm/tool".into()],
            phases: vec!["reach".into()],
            clock: true,
        }
    }

    #[test]
    fn good_requests_pass() {
        let c = check();
        assert_eq!(
            c.parse(r#"{"type":"target","task":"arm/tool","position":[0.4,0.1,0.3]}"#),
            Ok(Request::Target {
                task: "arm/tool".into(),
                position: [0.4, 0.1, 0.3]
            })
        );
        assert_eq!(c.parse(r#"{"type":"pause"}"#), Ok(Request::Pause {}));
        assert_eq!(
            c.parse(r#"{"type":"weight","task":"arm/posture","value":0.5}"#),
            Ok(Request::Weight {
                task: "arm/posture".into(),
                value: 0.5
            })
        );
    }

    #[test]
    fn bad_requests_are_refused_with_a_reason() {
        let c = check();
        let refused = |text: &str, says: &str| {
            let why = c.parse(text).expect_err(text);
            assert!(why.contains(says), "{text}: {why}");
        };
        refused("{nope", "not a request");
        refused(r#"{"type":"fly"}"#, "not a request");
        refused(r#"{"type":"pause","extra":1}"#, "not a request");
        // JSON has no NaN: a NaN pose arrives as null or a string.
        refused(
            r#"{"type":"target","task":"arm/tool","position":[null,0,0]}"#,
            "not a request",
        );
        refused(
            r#"{"type":"target","task":"arm/tool","position":[1e300,0,0]}"#,
            "within",
        );
        refused(
            r#"{"type":"target","task":"arm/posture","position":[0,0,0]}"#,
            "no task with a target",
        );
        refused(r#"{"type":"weight","task":"arm/x","value":1}"#, "no task");
        refused(r#"{"type":"weight","task":"arm/tool","value":-1}"#, "> 0");
        refused(r#"{"type":"gain","task":"arm/tool","value":-1}"#, "≥ 0");
        refused(r#"{"type":"speed","value":1000}"#, "speed");
        refused(r#"{"type":"phase","to":"fly"}"#, "no phase");
        refused(
            &format!(r#"{{"type":"pause","pad":"{}"}}"#, "x".repeat(5000)),
            "bytes",
        );
        let own = Check {
            clock: false,
            ..check()
        };
        assert!(own.parse(r#"{"type":"reset"}"#).is_err());
    }
}
