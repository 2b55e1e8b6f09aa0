//! `qpstack ros2 SPEC`: the spec's controller as a ROS 2 node that drives a
//! robot through ros2_control's `forward_velocity_controller`.
//!
//! Each tick, at the spec's rate, the node takes the latest
//! `sensor_msgs/JointState`, solves the stack and publishes the joint
//! velocities as `std_msgs/Float64MultiArray`. It never waits on the
//! network: subscriptions are drained without blocking, and a command that
//! cannot be sent at once is dropped (the next tick sends a newer one).
//! Joint states older than the stated number of ticks, a failed tick and
//! Ctrl-C all give the stop command (zero velocities), never the last one.
//!
//! Topics (`~` is the node's name):
//! - `/joint_states` in (best effort, as sensor data);
//! - `/forward_velocity_controller/commands` out (reliable, depth 1);
//! - `~/<stage>/<task>/target` in, a `geometry_msgs/PoseStamped` per `Track` task (reliable);
//! - `~/wrench` in, a `geometry_msgs/WrenchStamped` where a task uses the wrench (best effort);
//! - `/diagnostics` out, a `diagnostic_msgs/DiagnosticArray`: each stage's status and each task's residual;
//! - `~/phase` out, a `std_msgs/String` (transient local) when the spec has a program.

pub mod bridge;
pub mod messages;

use crate::controller::{Controller, TaskHandle, Tick};
use crate::load::{LoadedSpec, SpecError};
use crate::spec::{FrameSpec, PartSpec, TaskKind};
use crate::summary::{Percentiles, TickTimes};
use bridge::{JointMap, TargetFrame, Watchdog};
use messages::{
    DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue, Named,
    PoseStamped, StringMessage, Time, WrenchStamped,
};
use qpstack_core::spatial::{Twist, Wrench};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{
    Context, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};
use serde::Serialize;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};
use thiserror::Error;

/// Where the controller's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// Seconds since the first tick on this machine's monotonic clock.
    #[default]
    Wall,
    /// The joint states' stamps, from the first one (simulated time): a
    /// tick runs only when a state with a later stamp has arrived.
    Stamps,
}

/// The node's settings (the `qpstack ros2` flags).
#[derive(Debug, Clone)]
pub struct Ros2Options {
    /// The node's name (default: the spec's, made a valid ROS name).
    pub node_name: Option<String>,
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// The joint states' topic.
    pub joint_states: String,
    /// The command's topic.
    pub command_topic: String,
    /// The command's joint order (default: the spec's).
    pub command_joints: Option<Vec<String>>,
    /// The controller's time.
    pub clock: Clock,
    /// Joint states this many ticks old (or a wrench) give the stop command.
    pub stale_ticks: u32,
    /// Diagnostics per second.
    pub diagnostics_rate: f64,
}

impl Default for Ros2Options {
    fn default() -> Self {
        Self {
            node_name: None,
            domain_id: 0,
            joint_states: "/joint_states".into(),
            command_topic: "/forward_velocity_controller/commands".into(),
            command_joints: None,
            clock: Clock::Wall,
            stale_ticks: 5,
            diagnostics_rate: 10.0,
        }
    }
}

/// Why the node could not start.
#[derive(Debug, Error)]
pub enum Ros2Error {
    /// The spec is wrong.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A name or setting is wrong.
    #[error("{0}")]
    Setting(String),
    /// DDS refused to create the node or one of its topics.
    #[error("DDS: {0}")]
    Dds(String),
}

/// What the node did, written when it stops (`--report`).
#[derive(Debug, Clone, Serialize)]
pub struct Ros2Report {
    /// The node's name.
    pub node: String,
    /// Ticks run.
    pub ticks: u64,
    /// Commands published from a solved tick.
    pub commands: u64,
    /// Stop commands published (stale or missing joint states, a failed tick, the end).
    pub stop_commands: u64,
    /// Ticks whose solve failed.
    pub failed_ticks: u64,
    /// Messages refused.
    pub refused_messages: u64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// From the start of a tick (the state taken) to its command published (µs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_us: Option<Percentiles>,
    /// From a joint state's arrival at this node to the command computed from it, published (µs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state_to_command_us: Option<Percentiles>,
}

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
struct TargetInput {
    handle: TaskHandle,
    name: String,
    frame: TargetFrame,
    subscription: Subscription<PoseStamped>,
}

/// The node's topics.
struct Topics {
    joint_states: Subscription<JointState>,
    command: Publisher<Float64MultiArray>,
    targets: Vec<TargetInput>,
    wrench: Option<(String, Subscription<WrenchStamped>)>,
    diagnostics: Publisher<DiagnosticArray>,
    phase: Option<Publisher<StringMessage>>,
}

/// One log line per event; the same line within a second is counted, not repeated.
struct Log<'a> {
    out: &'a mut dyn Write,
    last: Option<(String, Instant)>,
    repeated: u64,
}

impl Log<'_> {
    fn line(&mut self, text: &str) {
        if let Some((last, at)) = &self.last {
            if last == text && at.elapsed() < Duration::from_secs(1) {
                self.repeated += 1;
                return;
            }
        }
        let again = std::mem::take(&mut self.repeated);
        let _ = if again > 0 {
            writeln!(
                self.out,
                "qpstack ros2: {text} (and {again} times the line before)"
            )
        } else {
            writeln!(self.out, "qpstack ros2: {text}")
        };
        self.last = Some((text.to_string(), Instant::now()));
    }
}

fn dds<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Ros2Error + '_ {
    move |e| Ros2Error::Dds(format!("{what}: {e:?}"))
}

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

fn topics(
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
fn diagnostics(
    me: &str,
    spec: &str,
    tick: Option<&Tick>,
    state: &str,
    report: &Ros2Report,
) -> DiagnosticArray {
    let mut status = vec![DiagnosticStatus {
        level: match state {
            "running" => DiagnosticStatus::OK,
            "failed tick" => DiagnosticStatus::ERROR,
            _ => DiagnosticStatus::STALE,
        },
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

/// Runs the node until `stop` is set; log lines go to `log`.
pub fn run(
    loaded: &LoadedSpec,
    mut controller: Controller,
    options: &Ros2Options,
    stop: &AtomicBool,
    log: &mut dyn Write,
) -> Result<Ros2Report, Ros2Error> {
    let mut log = Log {
        out: log,
        last: None,
        repeated: 0,
    };
    let me = ros_name(options.node_name.as_deref().unwrap_or(&loaded.spec.name));
    let world = controller.world();
    let joints: Vec<String> = world
        .robot_columns()
        .map(|i| world.column_name(i))
        .collect();
    let order = bridge::command_order(&joints, options.command_joints.as_deref())
        .map_err(Ros2Error::Setting)?;
    let rate = loaded.spec.scenario.as_ref().map_or(100.0, |s| s.rate);
    let period = Duration::from_secs_f64(1.0 / rate);
    let context = Context::with_options(
        ros2_client::context::ContextOptions::new().domain_id(options.domain_id),
    )
    .map_err(dds("context"))?;
    let node_name = NodeName::new("/", &me)
        .map_err(|e| Ros2Error::Setting(format!("node name `{me}`: {e:?}")))?;
    let mut node = context
        .new_node(node_name, NodeOptions::new())
        .map_err(dds("node"))?;
    let topics = topics(&mut node, loaded, &controller, options, &me)?;
    log.line(&format!(
        "node /{me} on domain {} at {rate} Hz: joint states on {}, commands on {} ({})",
        options.domain_id,
        options.joint_states,
        options.command_topic,
        order
            .iter()
            .map(|&i| joints[i].as_str())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let mut report = Ros2Report {
        node: me.clone(),
        ticks: 0,
        commands: 0,
        stop_commands: 0,
        failed_ticks: 0,
        refused_messages: 0,
        overruns: 0,
        latency_us: None,
        state_to_command_us: None,
    };
    let mut state = JointMap::new(joints.clone());
    let mut watchdog = Watchdog::new(options.stale_ticks);
    let mut wrench: Option<(Wrench, u32)> = None;
    let mut tick = Tick::default();
    let mut command = Float64MultiArray {
        data: vec![0.0; joints.len()],
        ..Default::default()
    };
    let mut latency = TickTimes::new();
    let mut state_age = TickTimes::new();
    let diagnostics_every = ((rate / options.diagnostics_rate.max(1e-3)).round() as u64).max(1);
    let mut phase_sent: Option<String> = None;
    let mut last_stamp: Option<f64> = None;
    let mut first_stamp: Option<f64> = None;
    let start = Instant::now();
    let mut next = start;
    let mut condition = "waiting for joint states";
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        let began = Instant::now();
        next += period;
        if began > next {
            report.overruns += 1;
            next = began + period;
        }
        report.ticks += 1;
        // The newest joint state, taken without waiting.
        let mut fresh = false;
        let mut arrived: Option<SystemTime> = None;
        loop {
            match topics.joint_states.take() {
                Ok(Some((msg, info))) => match state.take(&msg) {
                    Ok(note) => {
                        fresh = true;
                        arrived = info.received_timestamp().and_then(|t| {
                            let ns = u64::try_from(t.to_nanos()).ok()?;
                            Some(SystemTime::UNIX_EPOCH + Duration::from_nanos(ns))
                        });
                        if let Some(note) = note {
                            log.line(&note);
                        }
                    }
                    Err(why) => {
                        report.refused_messages += 1;
                        log.line(&why);
                    }
                },
                Ok(None) => break,
                Err(e) => {
                    report.refused_messages += 1;
                    log.line(&format!("joint state refused: {e:?}"));
                }
            }
        }
        for input in &topics.targets {
            while let Some(msg) = take(&input.subscription, &mut report, &mut log) {
                let set = bridge::target_pose(&msg, &input.frame).and_then(|pose| {
                    controller
                        .set_target(input.handle, &pose, &Twist::zeros())
                        .map_err(|e| e.to_string())
                });
                match set {
                    Ok(()) => log.line(&format!("target of {} set", input.name)),
                    Err(why) => {
                        report.refused_messages += 1;
                        log.line(&format!("target of {} refused: {why}", input.name));
                    }
                }
            }
        }
        if let Some((frame, subscription)) = &topics.wrench {
            while let Some(msg) = take(subscription, &mut report, &mut log) {
                match bridge::wrench(&msg, frame) {
                    Ok(h) => wrench = Some((h, 0)),
                    Err(why) => {
                        report.refused_messages += 1;
                        log.line(&format!("wrench refused: {why}"));
                    }
                }
            }
        }
        if let Some(note) = state.missing_note() {
            log.line(&note);
        }
        if options.clock == Clock::Stamps && fresh {
            // Only a later stamp is a new state in simulated time.
            fresh = state
                .stamp()
                .is_some_and(|s| last_stamp.is_none_or(|l| s > l));
        }
        let usable = watchdog.tick(fresh) && state.complete();
        // A wrench counts while it is as fresh as a usable state.
        let h = match &mut wrench {
            Some((h, age)) if *age < options.stale_ticks => {
                *age += 1;
                Some(*h)
            }
            _ => None,
        };
        let time = match options.clock {
            Clock::Wall => Some(began.duration_since(start).as_secs_f64()),
            Clock::Stamps => state.stamp().map(|s| s - *first_stamp.get_or_insert(s)),
        };
        let stamps_ok = options.clock == Clock::Wall || fresh;
        let mut solved = false;
        if usable && stamps_ok {
            last_stamp = state.stamp();
            match controller.step_into(
                state.positions(),
                time.unwrap_or(0.0),
                h.as_ref(),
                &mut tick,
            ) {
                Ok(()) => {
                    let v = tick.joint_command();
                    for (out, &i) in command.data.iter_mut().zip(&order) {
                        *out = v[i];
                    }
                    solved = true;
                    condition = "running";
                }
                Err(e) => {
                    report.failed_ticks += 1;
                    log.line(&format!("tick failed, stop command: {e}"));
                    condition = "failed tick";
                }
            }
        } else if !usable {
            if condition == "running" {
                log.line(&format!(
                    "no joint state for {} ticks: the stop command until one arrives",
                    options.stale_ticks
                ));
            }
            condition = if state.complete() {
                "joint states stale"
            } else {
                "waiting for joint states"
            };
        } else {
            // Simulated time has not advanced: the robot holds the last command.
            continue;
        }
        if !solved {
            command.data.fill(0.0);
            controller.stopped();
        }
        publish(&topics.command, command.clone(), &mut log);
        if solved {
            report.commands += 1;
            latency.push(began.elapsed());
            if let Some(at) = arrived {
                state_age.push(SystemTime::now().duration_since(at).unwrap_or_default());
            }
        } else {
            report.stop_commands += 1;
        }
        if report.ticks % diagnostics_every == 0 {
            let d = diagnostics(
                &me,
                &loaded.spec.name,
                solved.then_some(&tick),
                condition,
                &report,
            );
            publish(&topics.diagnostics, d, &mut log);
        }
        if let (Some(p), Some(phase)) = (&topics.phase, controller.phase()) {
            if phase_sent.as_deref() != Some(phase) {
                phase_sent = Some(phase.to_string());
                publish(
                    p,
                    StringMessage {
                        data: phase.to_string(),
                    },
                    &mut log,
                );
                log.line(&format!("phase {phase}"));
            }
        }
    }
    // Ctrl-C: the stop command, twice a tick apart in case one is lost.
    for _ in 0..2 {
        command.data.fill(0.0);
        publish(&topics.command, command.clone(), &mut log);
        report.stop_commands += 1;
        std::thread::sleep(period.max(Duration::from_millis(20)));
    }
    report.latency_us = latency.percentiles();
    report.state_to_command_us = state_age.percentiles();
    log.line(&format!(
        "stopped after {} ticks: {} commands, {} stop commands, {} failed ticks, {} messages refused",
        report.ticks, report.commands, report.stop_commands, report.failed_ticks, report.refused_messages
    ));
    Ok(report)
}

/// The next message of `s`, if one has arrived; a sample that does not
/// deserialise is counted and logged.
fn take<M: Named + 'static>(
    s: &Subscription<M>,
    report: &mut Ros2Report,
    log: &mut Log,
) -> Option<M> {
    loop {
        match s.take() {
            Ok(Some((m, _))) => return Some(m),
            Ok(None) => return None,
            Err(e) => {
                report.refused_messages += 1;
                log.line(&format!("{} refused: {e:?}", M::NAME.1));
            }
        }
    }
}

/// Publishes without waiting: a full send window drops the sample.
fn publish<M: Named>(p: &Publisher<M>, m: M, log: &mut Log) {
    if let Err(e) = p.publish(m) {
        log.line(&format!("{} not sent: {e:?}", M::NAME.1));
    }
}
