//! The node's topics, their QoS, and the diagnostics it publishes.

use super::bridge::{self, TargetFrame};
use super::messages::{
    DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue, Named,
    PoseStamped, StringMessage, Time, WrenchStamped,
};
use super::{Ros2Error, Ros2Options, Ros2Report};
use crate::controller::{Controller, TaskHandle, Tick};
use crate::load::LoadedSpec;
use crate::spec::{FrameSpec, PartSpec, TaskKind};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{Name, Node, Publisher, QosProfile, Subscription};

/// QoS of sensor data (ROS 2's `qos_profile_sensor_data`).
fn sensor_qos() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 5 })
}

/// Reliable, depth 1, and a full send window drops the sample instead of waiting.
fn reliable_qos() -> QosProfile {
    QosProfile::subscription_default().reliability(Reliability::Reliable {
        when_full: WhenFull::Fail,
    })
}

/// A valid ROS name from a spec's name: letters, digits and single underscores.
pub fn ros_name(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        let c = if c.is_ascii_alphanumeric() { c } else { '_' };
        if !(c == '_' && out.ends_with('_')) {
            out.push(c);
        }
    }
    if !out.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        out.insert(0, '_');
    }
    out
}

/// A `Track` task's target subscription.
pub struct TargetInput {
    /// The task.
    pub handle: TaskHandle,
    /// The task, as `stage/task`.
    pub name: String,
    /// What its targets are checked against.
    pub frame: TargetFrame,
    /// The topic.
    pub subscription: Subscription<PoseStamped>,
}

/// The node's topics.
pub struct Topics {
    /// `sensor_msgs/JointState` in.
    pub joint_states: Subscription<JointState>,
    /// The command out.
    pub command: Publisher<Float64MultiArray>,
    /// One per `Track` task.
    pub targets: Vec<TargetInput>,
    /// The world frame's name and the wrench in, where a task uses it.
    pub wrench: Option<(String, Subscription<WrenchStamped>)>,
    /// `/diagnostics` out.
    pub diagnostics: Publisher<DiagnosticArray>,
    /// `~/phase` out, with a program.
    pub phase: Option<Publisher<StringMessage>>,
}

/// A DDS error, with what it was creating.
pub fn dds<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Ros2Error + '_ {
    move |e| Ros2Error::Dds(format!("{what}: {e:?}"))
}

/// A topic name from the command line.
fn name(full: &str) -> Result<Name, Ros2Error> {
    Name::parse(full)
        .map_err(|e| Ros2Error::Setting(format!("`{full}` is not a ROS 2 topic name: {e:?}")))
}

/// The target checks of each `Track` task of the spec's stages.
fn track_tasks(
    loaded: &LoadedSpec,
    c: &Controller,
) -> Result<Vec<(String, TargetFrame)>, Ros2Error> {
    let tree = c.world().state.tree();
    let link = |n: &str| {
        let n = loaded.spec.frames.get(n).map_or(n, String::as_str);
        tree.link(n).ok()
    };
    let root = tree.link_name(tree.root()).to_string();
    let mut out = Vec::new();
    for stage in &loaded.spec.stages {
        for task in &stage.tasks {
            let TaskKind::Track {
                frame,
                part,
                reference,
                ..
            } = &task.kind
            else {
                continue;
            };
            let frame_reach = match frame {
                FrameSpec::Link(n) => link(n).and_then(|l| bridge::reach(tree, l)),
                FrameSpec::VirtualTip(_) | FrameSpec::Carried(_) => None,
            };
            let reach = match reference {
                None => frame_reach,
                Some(r) => frame_reach
                    .zip(link(r).and_then(|l| bridge::reach(tree, l)))
                    .map(|(a, b)| a + b),
            };
            out.push((
                format!("{}/{}", stage.name, task.name),
                TargetFrame {
                    frame: reference.clone().unwrap_or_else(|| root.clone()),
                    reach,
                    position: *part != PartSpec::Orientation,
                },
            ));
        }
    }
    Ok(out)
}

/// Creates the node's topics (see the module docs of `ros2`).
pub fn topics(
    node: &mut Node,
    loaded: &LoadedSpec,
    c: &Controller,
    options: &Ros2Options,
    me: &str,
) -> Result<Topics, Ros2Error> {
    let topic = |node: &mut Node, n: &str, ty, qos: &QosProfile| {
        node.create_topic(&name(n)?, ty, qos).map_err(dds(n))
    };
    let qos = sensor_qos();
    let t = topic(node, &options.joint_states, JointState::type_name(), &qos)?;
    let joint_states = node
        .create_subscription(&t, Some(qos))
        .map_err(dds("joint states"))?;
    let qos = reliable_qos();
    let t = topic(
        node,
        &options.command_topic,
        Float64MultiArray::type_name(),
        &qos,
    )?;
    let command = node
        .create_publisher(&t, Some(qos.clone()))
        .map_err(dds("command"))?;
    let mut targets = Vec::new();
    for (task, frame) in track_tasks(loaded, c)? {
        let handle = c
            .target(&task)
            .map_err(|e| Ros2Error::Setting(e.to_string()))?;
        let (stage, t) = task.split_once('/').unwrap_or(("", &task));
        let n = format!("/{me}/{}/{}/target", ros_name(stage), ros_name(t));
        let tp = topic(node, &n, PoseStamped::type_name(), &qos)?;
        let subscription = node
            .create_subscription(&tp, Some(qos.clone()))
            .map_err(dds(&n))?;
        targets.push(TargetInput {
            handle,
            name: task,
            frame,
            subscription,
        });
    }
    let uses_wrench = loaded
        .spec
        .stages
        .iter()
        .flat_map(|s| &s.tasks)
        .any(|t| matches!(t.kind, TaskKind::Admittance { .. }));
    let wrench = if uses_wrench {
        let n = format!("/{me}/wrench");
        let t = topic(node, &n, WrenchStamped::type_name(), &sensor_qos())?;
        let tree = c.world().state.tree();
        let root = tree.link_name(tree.root()).to_string();
        Some((
            root,
            node.create_subscription(&t, Some(sensor_qos()))
                .map_err(dds(&n))?,
        ))
    } else {
        None
    };
    let t = topic(node, "/diagnostics", DiagnosticArray::type_name(), &qos)?;
    let diagnostics = node
        .create_publisher(&t, Some(qos.clone()))
        .map_err(dds("diagnostics"))?;
    let phase = match c.program() {
        Some(_) => {
            let latched = qos.durability(Durability::TransientLocal);
            let n = format!("/{me}/phase");
            let t = topic(node, &n, StringMessage::type_name(), &latched)?;
            Some(node.create_publisher(&t, Some(latched)).map_err(dds(&n))?)
        }
        None => None,
    };
    Ok(Topics {
        joint_states,
        command,
        targets,
        wrench,
        diagnostics,
        phase,
    })
}

/// One status per stage (its solve, each task's residual) and one for the node.
pub fn diagnostics(
    me: &str,
    spec: &str,
    tick: Option<&Tick>,
    (level, state): (u8, &str),
    report: &Ros2Report,
) -> DiagnosticArray {
    let mut status = vec![DiagnosticStatus {
        level,
        name: format!("{me}: node"),
        message: state.to_string(),
        hardware_id: spec.to_string(),
        values: [
            ("ticks", report.ticks),
            ("stop commands", report.stop_commands),
            ("failed ticks", report.failed_ticks),
            ("refused messages", report.refused_messages),
        ]
        .iter()
        .map(|(k, v)| KeyValue {
            key: k.to_string(),
            value: v.to_string(),
        })
        .collect(),
    }];
    for stage in tick.map(|t| t.stack.stages.as_slice()).unwrap_or_default() {
        status.push(DiagnosticStatus {
            level: if stage.degraded.is_some() {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            },
            name: format!("{me}: {}", stage.name),
            message: stage.degraded.clone().unwrap_or_else(|| "solved".into()),
            hardware_id: spec.to_string(),
            values: stage
                .tasks
                .iter()
                .map(|t| KeyValue {
                    key: format!("{} residual", t.name),
                    value: format!("{:e}", t.residual),
                })
                .collect(),
        });
    }
    DiagnosticArray {
        header: Header {
            stamp: Time::now(),
            frame_id: String::new(),
        },
        status,
    }
}
