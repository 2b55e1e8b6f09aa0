//! The live viewer: a page on localhost that draws the robot as a robot
//! program runs its controller, and hands back what is done in it — targets
//! dragged, weights and gains set, phases asked for.
//!
//! A program makes one with [`Viewer::serve`], calls
//! [`update`](Viewer::update) after each tick (it publishes at most
//! [`ViewerOptions::rate`] frames a second and never waits for a page) and
//! [`apply_requests`](Viewer::apply_requests) between ticks:
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use qpstack_specs::{controller::Controller, load::load_spec, registry::Registry};
//! use qpstack_specs::viewer::{Viewer, ViewerOptions};
//! let spec = load_spec("specs/ur5e_circle.ron".as_ref(), &[])?;
//! let mut controller = Controller::from_spec(&spec, &Registry::new())?;
//! let mut viewer = Viewer::serve(&controller, ViewerOptions::default())?;
//! println!("open {}", viewer.url());
//! let mut q = controller.initial_positions();
//! for k in 0..100_000 {
//!     viewer.apply_requests(&mut controller); // the targets dragged since
//!     let tick = controller.step(q.as_slice(), k as f64 * 0.002, None)?;
//!     q += tick.joint_velocities() * 0.002;
//!     viewer.update(&controller, q.as_slice(), Some(&tick))?;
//! }
//! # Ok(()) }
//! ```
//!
//! It binds to `127.0.0.1` unless told otherwise; another address is
//! reported by [`Viewer::warning`], since the page steers the robot.

mod message;
mod server;

pub use message::{Frame, Hello, Request, TaskInfo, MAX_MESSAGE, MAX_REACH, SPEEDS};

use crate::controller::{Controller, ControllerError, TaskHandle, Tick};
use crate::scene::Solids;
use crate::scene::{html_escape, scaled, Geometry, Skeleton};
use message::Check;
use qpstack_core::KinematicState;
use server::Shared;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{oneshot, watch};

const PAGE: &str = include_str!("../../replay/live.html");
const SCENE_SCRIPT: &str = include_str!("../../replay/scene.js");
const LIVE_SCRIPT: &str = include_str!("../../replay/live.js");

/// Why a viewer could not start or draw.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The address could not be bound, or the server not started.
    #[error("cannot serve the viewer on {address}: {source}")]
    Bind {
        /// Where.
        address: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The positions are not a configuration of the robot.
    #[error("cannot draw the robot: {0}")]
    Positions(#[from] qpstack_core::KinematicsError),
    /// The scene could not be written as JSON.
    #[error("cannot write the scene: {0}")]
    Json(#[from] serde_json::Error),
}

/// Where and how a viewer serves.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// The address to bind (default `127.0.0.1`).
    pub host: IpAddr,
    /// The port (0, the default: a free one).
    pub port: u16,
    /// The page's title.
    pub title: String,
    /// Whether the page may pause, resume, reset and change the speed: a
    /// loop that keeps its clock by the viewer (`qpstack live`).
    pub clock: bool,
    /// What to draw besides the robot.
    pub geometry: Geometry,
    /// The most frames a second sent to the pages.
    pub rate: f64,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 0,
            title: "qpstack".into(),
            clock: false,
            geometry: Geometry::default(),
            rate: 60.0,
        }
    }
}

/// What the loop's clock is doing, shown on the page.
#[derive(Debug, Clone, PartialEq)]
pub struct ClockState {
    /// Whether the clock is stopped.
    pub paused: bool,
    /// The speed (× real time).
    pub speed: f64,
}

/// A live viewer; see the module docs.
pub struct Viewer {
    url: String,
    warning: Option<String>,
    frames: watch::Sender<Option<Arc<Frame>>>,
    inbox: Receiver<Request>,
    reports: Receiver<String>,
    shared: Arc<Shared>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    skeleton: Skeleton,
    solids: Solids,
    state: KinematicState,
    tasks: Vec<TaskHandle>,
    targets: Vec<TaskHandle>,
    held: Vec<bool>,
    /// Each robot joint's velocity limit, for the speed ratio.
    limits: Vec<f64>,
    /// The last command and its time, for the acceleration.
    last: Option<(f64, Vec<f64>)>,
    /// `[speed ratio, acceleration]` at the last tick.
    motion: [Option<f64>; 2],
    ticks: u64,
    period: Duration,
    published: Option<Instant>,
    clock: ClockState,
    /// The last notice and when it was given: shown for [`NOTICE`].
    notice: Option<(String, Instant)>,
}

/// How long a notice stays on the page.
const NOTICE: Duration = Duration::from_secs(6);

impl Viewer {
    /// Starts serving the page for `controller`'s robot and tasks.
    pub fn serve(controller: &Controller, options: ViewerOptions) -> Result<Self, ViewerError> {
        let address = SocketAddr::new(options.host, options.port);
        let bind = |source| ViewerError::Bind { address, source };
        let listener = std::net::TcpListener::bind(address).map_err(bind)?;
        listener.set_nonblocking(true).map_err(bind)?;
        let local = listener.local_addr().map_err(bind)?;
        let world = controller.world();
        let state = world.state.clone();
        let skeleton = Skeleton::new(&state, &options.geometry.named());
        let tasks = controller.tasks();
        let targets: Vec<TaskHandle> = tasks
            .iter()
            .copied()
            .filter(|&h| controller.target_pose(h).is_some())
            .collect();
        let names = |hs: &[TaskHandle]| hs.iter().map(|&h| controller.task_name(h)).collect();
        let check = Check {
            tasks: names(&tasks),
            targets: names(&targets),
            phases: controller
                .program()
                .map(|p| p.phases().map(String::from).collect())
                .unwrap_or_default(),
            clock: options.clock,
        };
        let hello = hello(controller, &options, &skeleton, &check, &tasks, &targets);
        let (frames, receiver) = watch::channel(None);
        let (inbox_tx, inbox) = sync_channel(server::INBOX);
        let (reports_tx, reports) = sync_channel(server::INBOX);
        let page = PAGE
            .replace("{{title}}", &html_escape(&options.title))
            .replace("/*{{scene}}*/", SCENE_SCRIPT)
            .replace("/*{{live}}*/", LIVE_SCRIPT);
        let shared = Arc::new(Shared {
            page,
            hello: serde_json::to_string(&hello)?,
            frames: receiver,
            inbox: inbox_tx,
            reports: reports_tx,
            check,
            clients: Default::default(),
        });
        let (stop, thread) = server::start(listener, shared.clone()).map_err(bind)?;
        let warning = (!options.host.is_loopback()).then(|| {
            format!(
                "the viewer listens on {local}, reachable from other machines: anyone who opens it can move the robot's targets"
            )
        });
        let limits = world
            .robot_columns()
            .map(|c| world.limits(c).velocity)
            .collect();
        let held = vec![false; targets.len()];
        Ok(Self {
            url: format!("http://{local}/"),
            warning,
            frames,
            inbox,
            reports,
            shared,
            stop: Some(stop),
            thread: Some(thread),
            skeleton,
            solids: options.geometry.solids.clone(),
            state,
            tasks,
            targets,
            held,
            limits,
            last: None,
            motion: [None, None],
            ticks: 0,
            period: Duration::from_secs_f64(1.0 / options.rate.clamp(1.0, 1000.0)),
            published: None,
            clock: ClockState {
                paused: false,
                speed: 1.0,
            },
            notice: None,
        })
    }

    /// The page's address.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// A warning to show the user: the viewer listens beyond this machine.
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// Pages connected now.
    pub fn clients(&self) -> usize {
        self.shared.clients.load(Ordering::Relaxed)
    }

    /// Shows the loop's clock on the page.
    pub fn set_clock(&mut self, clock: ClockState) {
        self.clock = clock;
    }

    /// Shows `text` on the page (a refusal, a failed tick).
    pub fn notify(&mut self, text: impl Into<String>) {
        self.notice = Some((text.into(), Instant::now()));
    }

    /// The requests checked since the last call, in order.
    pub fn requests(&mut self) -> Vec<Request> {
        self.inbox.try_iter().collect()
    }

    /// What the viewer refused (a malformed message, an unknown task, a
    /// number out of range: `refused a message: …`) or saw go wrong (a
    /// page's connection ended uncleanly, a message too long) since the
    /// last call.
    pub fn reports(&mut self) -> Vec<String> {
        let reports: Vec<String> = self.reports.try_iter().collect();
        if let Some(last) = reports.last() {
            self.notify(last.clone());
        }
        reports
    }

    /// Applies every request since the last call that changes the
    /// controller — a target dropped or released, a weight, a gain, a phase
    /// asked for — and returns all of them, with what the controller said
    /// (a clock request is the caller's to carry out: `Ok`).
    pub fn apply_requests(
        &mut self,
        controller: &mut Controller,
    ) -> Vec<(Request, Result<(), ControllerError>)> {
        let requests = self.requests();
        requests
            .into_iter()
            .map(|r| {
                let outcome = self.apply(controller, &r);
                if let Err(e) = &outcome {
                    self.notify(format!("refused: {e}"));
                }
                (r, outcome)
            })
            .collect()
    }

    fn apply(&mut self, controller: &mut Controller, r: &Request) -> Result<(), ControllerError> {
        let target = |task: &str| controller.target(task);
        match r {
            Request::Target { task, position } => {
                let h = target(task)?;
                controller.move_target(h, &nalgebra::Vector3::from(*position))?;
                self.hold(h, true);
            }
            Request::Release { task } => {
                let h = target(task)?;
                controller.release_target(h)?;
                self.hold(h, false);
            }
            Request::Weight { task, value } => controller.set_weight(target(task)?, *value)?,
            Request::Gain { task, value } => controller.set_gain(target(task)?, *value)?,
            Request::Phase { to } => controller.request_transition(to)?,
            Request::Pause {} | Request::Resume {} | Request::Reset {} | Request::Speed { .. } => {}
        }
        Ok(())
    }

    fn hold(&mut self, handle: TaskHandle, held: bool) {
        if let Some(i) = self.targets.iter().position(|&t| t == handle) {
            self.held[i] = held;
        }
    }

    /// Forgets which targets were held (after the loop starts again).
    pub fn release_all(&mut self) {
        self.held.iter_mut().for_each(|h| *h = false);
        self.last = None;
    }

    /// Takes in a tick: the robot at joint positions `q` (the controller's
    /// `q` order) and, when it succeeded, the tick (none: it failed, and the
    /// robot was stopped). A frame goes to the pages when the last is older
    /// than a frame period; it is replaced, never queued, when a page is slow.
    pub fn update(
        &mut self,
        controller: &Controller,
        q: &[f64],
        tick: Option<&Tick>,
    ) -> Result<(), ViewerError> {
        self.ticks += 1;
        let time = controller.time();
        self.motion = match tick {
            Some(tick) => self.measure(time, tick.joint_command()),
            None => {
                self.last = None;
                [Some(0.0), None]
            }
        };
        self.publish(controller, q, tick, tick.is_none())
    }

    /// Shows the robot at joint positions `q` without a tick (none has run
    /// yet): no residuals, no motion, nothing failed.
    pub fn show(&mut self, controller: &Controller, q: &[f64]) -> Result<(), ViewerError> {
        self.motion = [None, None];
        self.publish(controller, q, None, false)
    }

    /// Sends a frame of the robot at `q` unless the last is younger than a
    /// frame period.
    fn publish(
        &mut self,
        controller: &Controller,
        q: &[f64],
        tick: Option<&Tick>,
        failed: bool,
    ) -> Result<(), ViewerError> {
        let time = controller.time();
        let now = Instant::now();
        if self
            .published
            .is_some_and(|p| now.duration_since(p) < self.period)
        {
            return Ok(());
        }
        self.published = Some(now);
        self.state.update(q)?;
        let mut positions = Vec::with_capacity(3 * self.skeleton.names().len());
        self.skeleton.positions_into(&self.state, &mut positions);
        let mut poses = Vec::new();
        self.solids.poses_into(&self.state, &mut poses);
        let finite = |x: f64| x.is_finite().then_some(x);
        let mut series: Vec<Option<f64>> = self
            .tasks
            .iter()
            .map(|&h| {
                tick.and_then(|t| t.report(h))
                    .and_then(|r| finite(r.residual))
            })
            .collect();
        series.extend(self.motion);
        let frame = Frame {
            kind: "frame",
            t: time,
            tick: self.ticks,
            positions,
            poses,
            targets: self
                .targets
                .iter()
                .map(|&h| {
                    let p = controller.target_pose(h)?.translation;
                    p.iter()
                        .all(|x| x.is_finite())
                        .then(|| [p.x, p.y, p.z].map(scaled))
                })
                .collect(),
            held: self.held.clone(),
            series,
            weights: self.tasks.iter().map(|&h| controller.weight(h)).collect(),
            gains: self.tasks.iter().map(|&h| controller.gain(h)).collect(),
            phase: controller.phase().map(String::from),
            failed,
            paused: self.clock.paused,
            speed: self.clock.speed,
            clients: self.clients(),
            notice: self
                .notice
                .as_ref()
                .filter(|(_, at)| at.elapsed() < NOTICE)
                .map(|(text, _)| text.clone()),
        };
        self.frames.send_replace(Some(Arc::new(frame)));
        Ok(())
    }

    /// `[max |q̇ᵢ| / limitᵢ, max |q̈ᵢ|]` of the command `command` at `time`.
    fn measure(&mut self, time: f64, command: &[f64]) -> [Option<f64>; 2] {
        let ratio = command
            .iter()
            .zip(&self.limits)
            .map(|(v, l)| v.abs() / l)
            .filter(|r| r.is_finite())
            .fold(0.0, f64::max);
        let acceleration = match &self.last {
            Some((t0, v0)) if time > *t0 => Some(
                command
                    .iter()
                    .zip(v0)
                    .map(|(v, w)| (v - w).abs() / (time - t0))
                    .fold(0.0, f64::max),
            ),
            _ => None,
        };
        match &mut self.last {
            Some((t0, v0)) if v0.len() == command.len() => {
                *t0 = time;
                v0.copy_from_slice(command);
            }
            _ => self.last = Some((time, command.to_vec())),
        }
        [Some(ratio), acceleration]
    }
}

/// The scene a page is sent as it connects.
fn hello(
    controller: &Controller,
    options: &ViewerOptions,
    skeleton: &Skeleton,
    check: &Check,
    tasks: &[TaskHandle],
    targets: &[TaskHandle],
) -> Hello {
    let mut series: Vec<String> = check
        .tasks
        .iter()
        .map(|t| format!("{t}/residual"))
        .collect();
    series.extend(["motion/speed_ratio".into(), "motion/acceleration".into()]);
    let g = &options.geometry;
    let drawn = g.on(skeleton);
    Hello {
        kind: "scene",
        title: options.title.clone(),
        links: skeleton.names().to_vec(),
        parents: skeleton.parents().to_vec(),
        grasp: drawn.grasp,
        tools: drawn.tools,
        obstacles: drawn.obstacles,
        heights: drawn.heights,
        solids: g.solids.solids().to_vec(),
        tasks: tasks
            .iter()
            .map(|&h| TaskInfo {
                name: controller.task_name(h),
                weight: controller.weight(h),
                gain: controller.gain(h),
                target: targets.contains(&h),
            })
            .collect(),
        targets: check.targets.clone(),
        series,
        phases: check.phases.clone(),
        clock: options.clock,
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
