//! What the node makes of each message before the controller sees it,
//! apart from DDS: joints matched by name, a watchdog on the measured
//! state, and targets and wrenches checked (frame, finite numbers, a unit
//! quaternion, within the robot's reach). A refusal is a sentence for the
//! log and changes nothing.

use super::messages::{JointState, PoseStamped, WrenchStamped};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use qpstack_core::spatial::{Pose, Wrench};
use qpstack_core::tree::{JointKind, KinematicTree, LinkId};
use std::collections::{BTreeSet, HashMap};

/// How far a quaternion's norm may be from 1 before the target is refused
/// (a rounding error is normalised away; a made-up quaternion is not).
const UNIT_TOLERANCE: f64 = 1e-3;

/// The controller's joints, filled by name from `sensor_msgs/JointState`
/// messages: a message may carry some of them (a robot and its gripper
/// published apart) and joints the controller does not drive.
#[derive(Debug, Clone)]
pub struct JointMap {
    names: Vec<String>,
    index: HashMap<String, usize>,
    positions: Vec<f64>,
    seen: Vec<bool>,
    reported_unknown: BTreeSet<String>,
    reported_missing: Option<Vec<String>>,
    stamp: Option<f64>,
}

impl JointMap {
    /// A map of the controller's joints, in `q` order.
    pub fn new(names: Vec<String>) -> Self {
        let index = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i))
            .collect();
        let n = names.len();
        Self {
            names,
            index,
            positions: vec![0.0; n],
            seen: vec![false; n],
            reported_unknown: BTreeSet::new(),
            reported_missing: None,
            stamp: None,
        }
    }

    /// Takes one message. `Ok` holds a note for the log the first time a
    /// joint the controller does not drive appears; `Err` says why the
    /// message was refused (it then changes nothing).
    pub fn take(&mut self, msg: &JointState) -> Result<Option<String>, String> {
        let n = msg.name.len();
        if msg.position.len() != n {
            return Err(format!(
                "joint state refused: {n} names but {} positions",
                msg.position.len()
            ));
        }
        for (what, v) in [("velocities", &msg.velocity), ("efforts", &msg.effort)] {
            if !v.is_empty() && v.len() != n {
                return Err(format!(
                    "joint state refused: {n} names but {} {what}",
                    v.len()
                ));
            }
        }
        let mut unique = BTreeSet::new();
        if let Some(twice) = msg.name.iter().find(|name| !unique.insert(name.as_str())) {
            return Err(format!(
                "joint state refused: joint `{twice}` appears twice"
            ));
        }
        let mut unknown = Vec::new();
        for (name, &p) in msg.name.iter().zip(&msg.position) {
            match self.index.get(name) {
                Some(_) if !p.is_finite() => {
                    return Err(format!("joint state refused: `{name}` is {p}"));
                }
                Some(_) => {}
                None if self.reported_unknown.insert(name.clone()) => unknown.push(name.as_str()),
                None => {}
            }
        }
        for (name, &p) in msg.name.iter().zip(&msg.position) {
            if let Some(&i) = self.index.get(name) {
                self.positions[i] = p;
                self.seen[i] = true;
            }
        }
        self.stamp = Some(msg.header.stamp.seconds());
        Ok((!unknown.is_empty()).then(|| {
            format!(
                "joint states carry joints the spec does not drive, ignored: {}",
                unknown.join(", ")
            )
        }))
    }

    /// The controller's joints no message has given yet.
    pub fn missing(&self) -> Vec<String> {
        self.names
            .iter()
            .zip(&self.seen)
            .filter(|(_, &s)| !s)
            .map(|(n, _)| n.clone())
            .collect()
    }

    /// A note for the log when the joints still missing differ from those
    /// last reported (once per set, not once per tick).
    /// Nothing is said before the first message.
    pub fn missing_note(&mut self) -> Option<String> {
        self.stamp?;
        let missing = self.missing();
        if self.reported_missing.as_ref() == Some(&missing) {
            return None;
        }
        let note = (!missing.is_empty()).then(|| {
            format!(
                "joint states lack {}: the stop command until they arrive",
                missing.join(", ")
            )
        });
        self.reported_missing = Some(missing);
        note
    }

    /// Whether every joint has a position.
    pub fn complete(&self) -> bool {
        self.seen.iter().all(|&s| s)
    }

    /// The positions in `q` order.
    pub fn positions(&self) -> &[f64] {
        &self.positions
    }

    /// The stamp of the last message taken (s).
    pub fn stamp(&self) -> Option<f64> {
        self.stamp
    }
}

/// For each entry of the published command, the controller's joint it
/// carries: `given` must name every joint of `joints` once (a joint left
/// out would still move in the controller's plan but never be driven).
pub fn command_order(joints: &[String], given: Option<&[String]>) -> Result<Vec<usize>, String> {
    let Some(given) = given else {
        return Ok((0..joints.len()).collect());
    };
    let mut order = Vec::with_capacity(given.len());
    for name in given {
        let i = joints.iter().position(|j| j == name).ok_or_else(|| {
            format!(
                "--command-joints: `{name}` is not a joint the spec drives ({})",
                joints.join(", ")
            )
        })?;
        if order.contains(&i) {
            return Err(format!("--command-joints: `{name}` is named twice"));
        }
        order.push(i);
    }
    if order.len() != joints.len() {
        let left: Vec<&str> = (0..joints.len())
            .filter(|i| !order.contains(i))
            .map(|i| joints[i].as_str())
            .collect();
        return Err(format!(
            "--command-joints must name every joint the spec drives; missing {}",
            left.join(", ")
        ));
    }
    Ok(order)
}

/// Counts the ticks since the last fresh joint state: at `limit` ticks or
/// more (or before the first) the state is stale and the command is the stop.
#[derive(Debug, Clone, Copy)]
pub struct Watchdog {
    limit: u32,
    age: Option<u32>,
}

impl Watchdog {
    /// A watchdog allowing states up to `limit − 1` ticks old.
    pub fn new(limit: u32) -> Self {
        Self { limit, age: None }
    }

    /// Advances one tick; `fresh` when a state arrived since the last.
    /// Returns whether the state may be used.
    pub fn tick(&mut self, fresh: bool) -> bool {
        self.age = if fresh {
            Some(0)
        } else {
            self.age.map(|a| a.saturating_add(1))
        };
        self.age.is_some_and(|a| a < self.limit)
    }
}

/// What a task's target message is checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetFrame {
    /// The frame targets are expressed in (the task's reference link).
    pub frame: String,
    /// The farthest the task's frame can be from `frame` (m); `None` where
    /// a joint without travel limits (a mobile base) lies between them.
    pub reach: Option<f64>,
    /// Whether the target's position counts (not for an orientation task).
    pub position: bool,
}

/// A `geometry_msgs/PoseStamped` as a target pose, or why it is refused.
pub fn target_pose(msg: &PoseStamped, expected: &TargetFrame) -> Result<Pose, String> {
    check_frame(&msg.header.frame_id, &expected.frame)?;
    let p = msg.pose.position;
    let o = msg.pose.orientation;
    let numbers = [p.x, p.y, p.z, o.x, o.y, o.z, o.w];
    if numbers.iter().any(|v| !v.is_finite()) {
        return Err(format!("the pose must be finite numbers, got {numbers:?}"));
    }
    let q = Quaternion::new(o.w, o.x, o.y, o.z);
    let norm = q.norm();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        return Err(format!(
            "the orientation is not a unit quaternion (norm {norm:.6})"
        ));
    }
    let position = Vector3::new(p.x, p.y, p.z);
    if let (true, Some(reach)) = (expected.position, expected.reach) {
        let distance = position.norm();
        if distance > reach {
            return Err(format!(
                "the target is {distance:.3} m from `{}`, out of the robot's reach ({reach:.3} m at most)",
                expected.frame
            ));
        }
    }
    Ok(Pose::new(
        UnitQuaternion::from_quaternion(q).to_rotation_matrix(),
        position,
    ))
}

/// A `geometry_msgs/WrenchStamped` as the measured wrench `[f; τ]` in
/// `frame` (the world), or why it is refused.
pub fn wrench(msg: &WrenchStamped, frame: &str) -> Result<Wrench, String> {
    check_frame(&msg.header.frame_id, frame)?;
    let (f, t) = (msg.wrench.force, msg.wrench.torque);
    let h = Wrench::new(f.x, f.y, f.z, t.x, t.y, t.z);
    if h.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "the wrench must be finite numbers, got {:?}",
            h.as_slice()
        ));
    }
    Ok(h)
}

/// An empty `frame_id` means the expected frame; any other must name it
/// (a leading `/`, as ROS 1 wrote frames, is accepted).
fn check_frame(given: &str, expected: &str) -> Result<(), String> {
    let given = given.strip_prefix('/').unwrap_or(given);
    if given.is_empty() || given == expected {
        Ok(())
    } else {
        Err(format!(
            "frame `{given}` is unknown here: give `{expected}` (or leave frame_id empty)"
        ))
    }
}

/// The farthest `link`'s origin can be from the root, whatever the joint
/// values: the sum of the joint offsets on the path (a revolute joint turns
/// an offset, never lengthens it) plus each prismatic joint's travel.
/// `None` when a prismatic joint on the path has no limits.
pub fn reach(tree: &KinematicTree, link: LinkId) -> Option<f64> {
    let mut total = 0.0;
    let mut at = link;
    while let Some(j) = tree.links()[at.0].parent_joint {
        let joint = &tree.joints()[j];
        total += joint.spec.origin.translation.norm();
        if joint.spec.kind == JointKind::Prismatic {
            let travel = joint
                .spec
                .limits
                .lower
                .abs()
                .max(joint.spec.limits.upper.abs());
            if !travel.is_finite() {
                return None;
            }
            total += travel;
        }
        at = joint.parent;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::super::messages::{Header, PoseMessage, Quaternion as Q, Vector3 as V};
    use super::*;

    fn state(names: &[&str], positions: &[f64]) -> JointState {
        JointState {
            name: names.iter().map(|s| s.to_string()).collect(),
            position: positions.to_vec(),
            ..Default::default()
        }
    }

    fn joints() -> JointMap {
        JointMap::new(vec!["a".into(), "b".into()])
    }

    #[test]
    fn joints_are_matched_by_name_and_may_come_in_parts() {
        let mut m = joints();
        assert_eq!(m.take(&state(&["b"], &[2.0])), Ok(None));
        assert!(!m.complete());
        assert_eq!(
            m.missing_note().as_deref(),
            Some("joint states lack a: the stop command until they arrive")
        );
        assert_eq!(m.missing_note(), None, "reported once");
        let note = m.take(&state(&["gripper", "a"], &[9.0, 1.0])).unwrap();
        assert_eq!(
            note.as_deref(),
            Some("joint states carry joints the spec does not drive, ignored: gripper")
        );
        assert_eq!(
            m.take(&state(&["gripper", "a"], &[9.0, 1.5])),
            Ok(None),
            "once"
        );
        assert!(m.complete());
        assert_eq!(m.positions(), &[1.5, 2.0]);
        assert_eq!(m.missing_note(), None, "nothing missing, nothing to say");
    }

    #[test]
    fn a_bad_joint_state_is_refused_and_changes_nothing() {
        let mut m = joints();
        m.take(&state(&["a", "b"], &[1.0, 2.0])).unwrap();
        for bad in [
            state(&["a", "b"], &[f64::NAN, 0.0]),
            state(&["a", "b"], &[0.0]),
            state(&["a", "a"], &[0.0, 0.0]),
            JointState {
                velocity: vec![0.0],
                ..state(&["a", "b"], &[0.0, 0.0])
            },
        ] {
            assert!(m.take(&bad).is_err(), "{bad:?}");
            assert_eq!(m.positions(), &[1.0, 2.0]);
        }
        // A NaN in a joint the controller does not drive is not its business.
        assert!(m.take(&state(&["x"], &[f64::NAN])).is_ok());
    }

    #[test]
    fn the_command_order_names_every_joint_once() {
        let j: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let names = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(command_order(&j, None), Ok(vec![0, 1, 2]));
        assert_eq!(
            command_order(&j, Some(&names(&["c", "a", "b"]))),
            Ok(vec![2, 0, 1])
        );
        assert!(command_order(&j, Some(&names(&["c", "a"])))
            .unwrap_err()
            .contains("missing b"));
        assert!(command_order(&j, Some(&names(&["c", "a", "a"])))
            .unwrap_err()
            .contains("twice"));
        assert!(command_order(&j, Some(&names(&["c", "a", "x"])))
            .unwrap_err()
            .contains("`x`"));
    }

    #[test]
    fn the_watchdog_stops_after_the_stated_ticks() {
        let mut w = Watchdog::new(3);
        assert!(!w.tick(false), "no state yet");
        assert!(w.tick(true));
        assert!(w.tick(false));
        assert!(w.tick(false));
        assert!(!w.tick(false), "3 ticks without a state");
        assert!(w.tick(true));
    }

    fn pose(frame: &str, p: [f64; 3], q: [f64; 4]) -> PoseStamped {
        PoseStamped {
            header: Header {
                frame_id: frame.into(),
                ..Default::default()
            },
            pose: PoseMessage {
                position: V {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                },
                orientation: Q {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                },
            },
        }
    }

    #[test]
    fn targets_are_checked_before_the_controller_sees_them() {
        let frame = TargetFrame {
            frame: "base_link".into(),
            reach: Some(1.0),
            position: true,
        };
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let ok = target_pose(&pose("", [0.3, 0.0, 0.2], [0.0, 0.0, h, h]), &frame).unwrap();
        assert!((ok.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert_eq!(ok.translation, Vector3::new(0.3, 0.0, 0.2));
        assert!(target_pose(
            &pose("/base_link", [0.3, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]),
            &frame
        )
        .is_ok());
        let refused = |m: PoseStamped| target_pose(&m, &frame).unwrap_err();
        assert!(
            refused(pose("tool0", [0.3, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]))
                .contains("`tool0` is unknown")
        );
        assert!(refused(pose("", [f64::NAN, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0])).contains("finite"));
        assert!(
            refused(pose("", [0.3, 0.0, 0.2], [0.0, 0.0, 0.0, 0.0])).contains("unit quaternion")
        );
        assert!(refused(pose("", [1.2, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]))
            .contains("out of the robot's reach"));
        let orientation_only = TargetFrame {
            position: false,
            ..frame
        };
        assert!(target_pose(
            &pose("", [5.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            &orientation_only
        )
        .is_ok());
    }

    #[test]
    fn wrenches_are_checked() {
        let mut m = WrenchStamped::default();
        m.wrench.force.x = 2.0;
        assert_eq!(wrench(&m, "world").unwrap()[0], 2.0);
        m.wrench.torque.z = f64::INFINITY;
        assert!(wrench(&m, "world").is_err());
        m.wrench.torque.z = 0.0;
        m.header.frame_id = "sensor".into();
        assert!(wrench(&m, "world").is_err());
    }

    #[test]
    fn the_reach_bounds_every_configuration_and_is_not_loose() {
        use qpstack_core::state::KinematicState;
        use rand::{Rng, SeedableRng};
        let tree = std::sync::Arc::new(qpstack_robots::by_name("ur5e").unwrap());
        let tool = tree.link("tool0").unwrap();
        let bound = reach(&tree, tool).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut farthest: f64 = 0.0;
        for _ in 0..2000 {
            let q: Vec<f64> = (0..tree.dof()).map(|_| rng.gen_range(-3.1..3.1)).collect();
            let state = KinematicState::new(tree.clone(), &q).unwrap();
            let d = state.relative_pose(tree.root(), tool).translation.norm();
            assert!(d <= bound, "{d} > {bound} at {q:?}");
            farthest = farthest.max(d);
        }
        // UR publishes 850 mm of reach; the offsets' sum stays within 1.5× of what is reached.
        assert!(
            farthest > 0.85 && bound < 1.5 * farthest,
            "bound {bound}, reached {farthest}"
        );
        let pr2 = qpstack_robots::by_name("pr2").unwrap();
        let gripper = pr2.link("l_gripper_tool_frame").unwrap();
        assert_eq!(reach(&pr2, gripper), None, "a mobile base reaches anywhere");
    }
}
