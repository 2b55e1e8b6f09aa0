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
pub mod topics;

use crate::controller::{Controller, Tick};
use crate::load::{LoadedSpec, SpecError};
use crate::summary::{Percentiles, TickTimes};
use bridge::{JointMap, Watchdog};
use messages::{Float64MultiArray, Named, StringMessage};
use qpstack_core::spatial::{Twist, Wrench};
use ros2_client::{Context, NodeName, NodeOptions, Publisher, Subscription};
use serde::Serialize;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};
use thiserror::Error;
use topics::{ros_name, Topics};

/// Where the controller's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Clock {
    /// Seconds since the first tick on this machine's monotonic clock.
    #[default]
    Wall,
    /// The joint states' stamps, from the first one (simulated time): a
    /// tick runs only when a state with a later stamp has arrived.
    Stamps,
}

/// The node's settings: the `qpstack ros2` flags, and the DDS domain.
#[derive(Debug, Clone, clap::Args)]
pub struct Ros2Options {
    /// The node's name (default: the spec's name).
    #[arg(long)]
    pub node_name: Option<String>,
    /// The DDS domain, from ROS_DOMAIN_ID (default 0).
    #[arg(skip)]
    pub domain_id: u16,
    /// The joint states' topic (sensor_msgs/JointState, best effort).
    #[arg(long, default_value = "/joint_states")]
    pub joint_states: String,
    /// The command's topic (std_msgs/Float64MultiArray, reliable).
    #[arg(long, default_value = "/forward_velocity_controller/commands")]
    pub command_topic: String,
    /// The command's joint order, comma-separated: every joint the spec
    /// drives, once (default: the spec's order; give the controller's
    /// `joints` parameter).
    #[arg(long, value_delimiter = ',')]
    pub command_joints: Option<Vec<String>>,
    /// The controller's time.
    #[arg(long, value_enum, default_value_t = Clock::Wall)]
    pub clock: Clock,
    /// Joint states (and a wrench) this many ticks old give the stop command.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub stale_ticks: u32,
    /// Diagnostics per second.
    #[arg(long, default_value_t = 10.0, value_parser = rate)]
    pub diagnostics_rate: f64,
}

/// A positive, finite rate (Hz).
fn rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
        _ => Err(format!("a rate is a finite number of Hz > 0, got {text}")),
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

/// Why the tick's command is what it is (the node's diagnostic message).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Condition {
    Waiting,
    Stale,
    Failed,
    Running,
}

impl Condition {
    fn text(self) -> &'static str {
        match self {
            Condition::Waiting => "waiting for joint states",
            Condition::Stale => "joint states stale",
            Condition::Failed => "failed tick",
            Condition::Running => "running",
        }
    }
}

/// The node between ticks.
struct Running<'a> {
    loaded: &'a LoadedSpec,
    controller: Controller,
    options: &'a Ros2Options,
    topics: Topics,
    log: Log<'a>,
    me: String,
    order: Vec<usize>,
    state: JointMap,
    watchdog: Watchdog,
    /// The last wrench and the ticks since it came.
    wrench: Option<(Wrench, u32)>,
    tick: Tick,
    command: Float64MultiArray,
    latency: TickTimes,
    state_age: TickTimes,
    report: Ros2Report,
    condition: Condition,
    phase_sent: Option<String>,
    start: Instant,
    first_stamp: Option<f64>,
    last_stamp: Option<f64>,
}

impl Running<'_> {
    /// Takes the joint states that arrived, without waiting: whether one
    /// was taken, and when the last arrived.
    fn take_joint_states(&mut self) -> (bool, Option<SystemTime>) {
        let (mut fresh, mut arrived) = (false, None);
        loop {
            match self.topics.joint_states.take() {
                Ok(Some((msg, info))) => match self.state.take(&msg) {
                    Ok(note) => {
                        fresh = true;
                        arrived = info.received_timestamp().and_then(|t| {
                            let ns = u64::try_from(t.to_nanos()).ok()?;
                            Some(SystemTime::UNIX_EPOCH + Duration::from_nanos(ns))
                        });
                        if let Some(note) = note {
                            self.log.line(&note);
                        }
                    }
                    Err(why) => self.refuse(&why),
                },
                Ok(None) => return (fresh, arrived),
                Err(e) => self.refuse(&format!("joint state refused: {e:?}")),
            }
        }
    }

    /// Applies the targets and the wrench that arrived, each checked first.
    fn take_inputs(&mut self) {
        for i in 0..self.topics.targets.len() {
            while let Some(msg) = take(
                &self.topics.targets[i].subscription,
                &mut self.report,
                &mut self.log,
            ) {
                let input = &self.topics.targets[i];
                let set = bridge::target_pose(&msg, &input.frame).and_then(|pose| {
                    self.controller
                        .set_target(input.handle, &pose, &Twist::zeros())
                        .map_err(|e| e.to_string())
                });
                let name = input.name.clone();
                match set {
                    Ok(()) => self.log.line(&format!("target of {name} set")),
                    Err(why) => self.refuse(&format!("target of {name} refused: {why}")),
                }
            }
        }
        if let Some((frame, subscription)) = &self.topics.wrench {
            while let Some(msg) = take(subscription, &mut self.report, &mut self.log) {
                match bridge::wrench(&msg, frame) {
                    Ok(h) => self.wrench = Some((h, 0)),
                    Err(why) => {
                        self.report.refused_messages += 1;
                        self.log.line(&format!("wrench refused: {why}"));
                    }
                }
            }
        }
    }

    fn refuse(&mut self, why: &str) {
        self.report.refused_messages += 1;
        self.log.line(why);
    }

    /// The wrench for this tick: the last one while it is fresh, else none (zero).
    fn tick_wrench(&mut self) -> Option<Wrench> {
        match &mut self.wrench {
            Some((h, age)) if *age < self.options.stale_ticks => {
                *age += 1;
                Some(*h)
            }
            _ => None,
        }
    }

    /// One tick begun at `began`; `false` when simulated time has not
    /// advanced (nothing is sent: the robot holds the last command).
    fn tick(&mut self, began: Instant) -> bool {
        self.report.ticks += 1;
        let (mut fresh, arrived) = self.take_joint_states();
        self.take_inputs();
        if let Some(note) = self.state.missing_note() {
            self.log.line(&note);
        }
        let stamp = self.state.stamp();
        let time = match self.options.clock {
            Clock::Wall => began.duration_since(self.start).as_secs_f64(),
            Clock::Stamps => {
                // Only a later stamp is a new state in simulated time.
                fresh &= stamp.is_some_and(|s| self.last_stamp.is_none_or(|l| s > l));
                stamp.map_or(0.0, |s| s - *self.first_stamp.get_or_insert(s))
            }
        };
        let usable = self.watchdog.tick(fresh) && self.state.complete();
        let h = self.tick_wrench();
        let solved = if usable && (fresh || self.options.clock == Clock::Wall) {
            self.last_stamp = stamp;
            self.solve(time, h.as_ref())
        } else if usable {
            return false;
        } else {
            if self.condition == Condition::Running {
                self.log.line(&format!(
                    "no joint state for {} ticks: the stop command until one arrives",
                    self.options.stale_ticks
                ));
            }
            self.condition = if self.state.complete() {
                Condition::Stale
            } else {
                Condition::Waiting
            };
            false
        };
        if !solved {
            self.command.data.fill(0.0);
            self.controller.stopped();
        }
        publish(&self.topics.command, self.command.clone(), &mut self.log);
        if solved {
            self.report.commands += 1;
            self.latency.push(began.elapsed());
            if let Some(at) = arrived {
                self.state_age
                    .push(SystemTime::now().duration_since(at).unwrap_or_default());
            }
        } else {
            self.report.stop_commands += 1;
        }
        true
    }

    /// Solves the stack into the command; `false` (and a log line) on a failed tick.
    fn solve(&mut self, time: f64, wrench: Option<&Wrench>) -> bool {
        let positions = self.state.positions();
        match self
            .controller
            .step_into(positions, time, wrench, &mut self.tick)
        {
            Ok(()) => {
                let v = self.tick.joint_command();
                for (out, &i) in self.command.data.iter_mut().zip(&self.order) {
                    *out = v[i];
                }
                self.condition = Condition::Running;
                true
            }
            Err(e) => {
                self.report.failed_ticks += 1;
                self.log.line(&format!("tick failed, stop command: {e}"));
                self.condition = Condition::Failed;
                false
            }
        }
    }

    /// The diagnostics (when due) and the phase (when it changed).
    fn publish_status(&mut self, every: u64) {
        if self.report.ticks.is_multiple_of(every) {
            let running = self.condition == Condition::Running;
            let level = match self.condition {
                Condition::Running => messages::DiagnosticStatus::OK,
                Condition::Failed => messages::DiagnosticStatus::ERROR,
                Condition::Waiting | Condition::Stale => messages::DiagnosticStatus::STALE,
            };
            let d = topics::diagnostics(
                &self.me,
                &self.loaded.spec.name,
                running.then_some(&self.tick),
                (level, self.condition.text()),
                &self.report,
            );
            publish(&self.topics.diagnostics, d, &mut self.log);
        }
        if let (Some(p), Some(phase)) = (&self.topics.phase, self.controller.phase()) {
            if self.phase_sent.as_deref() != Some(phase) {
                self.phase_sent = Some(phase.to_string());
                let data = phase.to_string();
                self.log.line(&format!("phase {data}"));
                publish(p, StringMessage { data }, &mut self.log);
            }
        }
    }
}

impl<'a> Running<'a> {
    /// The node before its first tick.
    fn new(
        loaded: &'a LoadedSpec,
        controller: Controller,
        options: &'a Ros2Options,
        topics: Topics,
        log: Log<'a>,
        me: String,
        order: Vec<usize>,
    ) -> Self {
        let world = controller.world();
        let joints: Vec<String> = world
            .robot_columns()
            .map(|i| world.column_name(i))
            .collect();
        Running {
            loaded,
            controller,
            options,
            topics,
            log,
            me: me.clone(),
            order,
            state: JointMap::new(joints.clone()),
            watchdog: Watchdog::new(options.stale_ticks),
            wrench: None,
            tick: Tick::default(),
            command: Float64MultiArray {
                data: vec![0.0; joints.len()],
                ..Default::default()
            },
            latency: TickTimes::new(),
            state_age: TickTimes::new(),
            report: Ros2Report {
                node: me,
                ticks: 0,
                commands: 0,
                stop_commands: 0,
                failed_ticks: 0,
                refused_messages: 0,
                overruns: 0,
                latency_us: None,
                state_to_command_us: None,
            },
            condition: Condition::Waiting,
            phase_sent: None,
            start: Instant::now(),
            first_stamp: None,
            last_stamp: None,
        }
    }

    /// After Ctrl-C: the stop command, and what the node did.
    fn finish(mut self, period: Duration) -> Ros2Report {
        // Ctrl-C: the stop command, twice a tick apart in case one is lost.
        for _ in 0..2 {
            self.command.data.fill(0.0);
            publish(&self.topics.command, self.command.clone(), &mut self.log);
            self.report.stop_commands += 1;
            std::thread::sleep(period.max(Duration::from_millis(20)));
        }
        let mut report = self.report;
        report.latency_us = self.latency.percentiles();
        report.state_to_command_us = self.state_age.percentiles();
        self.log.line(&format!(
            "stopped after {} ticks: {} commands, {} stop commands, {} failed ticks, {} messages refused",
            report.ticks, report.commands, report.stop_commands, report.failed_ticks, report.refused_messages
        ));
        report
    }
}

/// Runs the node until `stop` is set; log lines go to `log`.
pub fn run<'a>(
    loaded: &'a LoadedSpec,
    controller: Controller,
    options: &'a Ros2Options,
    stop: &AtomicBool,
    log: &'a mut dyn Write,
) -> Result<Ros2Report, Ros2Error> {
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
    .map_err(topics::dds("context"))?;
    let node_name = NodeName::new("/", &me)
        .map_err(|e| Ros2Error::Setting(format!("node name `{me}`: {e:?}")))?;
    let mut node = context
        .new_node(node_name, NodeOptions::new())
        .map_err(topics::dds("node"))?;
    let topics = topics::topics(&mut node, loaded, &controller, options, &me)?;
    let mut log = Log {
        out: log,
        last: None,
        repeated: 0,
    };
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
    let mut running = Running::new(loaded, controller, options, topics, log, me, order);
    let every = ((rate / options.diagnostics_rate).round() as u64).max(1);
    let mut next = running.start;
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        let began = Instant::now();
        next += period;
        if began > next {
            // More than a period late: start again from now, without a burst of catch-up ticks.
            running.report.overruns += 1;
            next = began + period;
        }
        if running.tick(began) {
            running.publish_status(every);
        }
    }
    Ok(running.finish(period))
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
