//! `qpstack live`: a spec's scenario run in real time (or `speed` times
//! it) with a [`Viewer`] attached. Between ticks it takes the page's
//! requests: targets dropped or released, weights, gains and phases go to
//! the controller (checked by the viewer, then by the controller); pause,
//! resume, speed and reset are the clock's. Reset starts the run again from
//! the spec's initial state; the outputs are those of the run since. It runs
//! until `stop` (Ctrl-C) or `duration`, then writes the outputs as `run`
//! does, with the targets as they were set.

use crate::load::LoadedSpec;
use crate::output::RunError;
use crate::registry::Registry;
use crate::simulation::Simulation;
use crate::simulation::{RunOptions, RunOutput};
use crate::viewer::{ClockState, Request, Viewer, ViewerError, ViewerOptions};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How a live run goes.
pub struct LiveOptions<'a> {
    /// The run's backend, outputs and overrides (`progress` and `states` do
    /// not apply).
    pub run: RunOptions<'a>,
    /// Where the page is served.
    pub viewer: ViewerOptions,
    /// The starting speed (× real time).
    pub speed: f64,
    /// Stop when the controller's time reaches this (s); none: at `stop`.
    pub duration: Option<f64>,
    /// Turns true to end the run (Ctrl-C).
    pub stop: &'a AtomicBool,
}

/// Why a live run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The viewer failed.
    #[error(transparent)]
    Viewer(#[from] ViewerError),
}

/// The wall clock a live run keeps: the controller's time `sim` was at
/// wall time `wall`, and goes on at `speed` unless paused.
struct Pacer {
    wall: Instant,
    sim: f64,
    clock: ClockState,
}

impl Pacer {
    /// Counts from now, at controller time `sim`.
    fn anchor(&mut self, sim: f64) {
        self.wall = Instant::now();
        self.sim = sim;
    }

    /// How long until controller time `t` is due (zero: now or late).
    fn wait(&self, t: f64) -> Duration {
        let due = (t - self.sim) / self.clock.speed;
        Duration::from_secs_f64(due.max(0.0)).saturating_sub(self.wall.elapsed())
    }

    /// How far behind the clock controller time `t` is (s of controller time).
    fn late(&self, t: f64) -> f64 {
        self.wall.elapsed().as_secs_f64() * self.clock.speed - (t - self.sim)
    }
}

/// The longest the loop sleeps before it looks at the page's requests again.
const POLL: Duration = Duration::from_millis(5);

/// Runs `loaded` live as `options` say; `announce` is told the page's
/// address (and a warning when it is reachable from other machines) once
/// it serves; refusals are logged to `log`.
pub fn run(
    loaded: &LoadedSpec,
    registry: &Registry,
    options: LiveOptions,
    announce: impl FnOnce(&Viewer),
    log: &mut dyn Write,
) -> Result<RunOutput, LiveError> {
    let fresh = || Simulation::new(loaded, registry, &options.run).map(Simulation::until_stopped);
    let mut simulation = fresh()?;
    let viewer_options = ViewerOptions {
        clock: true,
        title: loaded.spec.name.clone(),
        geometry: simulation.scene().geometry(),
        ..options.viewer.clone()
    };
    let mut viewer = Viewer::serve(simulation.controller(), viewer_options)?;
    announce(&viewer);
    let mut pacer = Pacer {
        wall: Instant::now(),
        sim: 0.0,
        clock: ClockState {
            paused: false,
            speed: options.speed,
        },
    };
    viewer.set_clock(pacer.clock.clone());
    while !options.stop.load(Ordering::Relaxed) {
        if options.duration.is_some_and(|d| simulation.time() >= d) {
            break;
        }
        for report in viewer.reports() {
            // The log is the terminal: a failed write loses only the line.
            let _ = writeln!(log, "live: {report}");
        }
        for (request, outcome) in viewer.apply_requests(simulation.controller_mut()) {
            if let Err(e) = outcome {
                let _ = writeln!(log, "live: refused {request:?}: {e}");
                continue;
            }
            match request {
                Request::Pause {} => pacer.clock.paused = true,
                Request::Resume {} => pacer.clock.paused = false,
                Request::Speed { value } => pacer.clock.speed = value,
                Request::Reset {} => {
                    // The old run's folder goes before the new one takes its place.
                    drop(simulation);
                    simulation = fresh()?;
                    viewer.release_all();
                    viewer.notify("reset: the run started again");
                }
                _ => {}
            }
            pacer.anchor(simulation.time());
            viewer.set_clock(pacer.clock.clone());
        }
        let wait = pacer.wait(simulation.time());
        if pacer.clock.paused || !wait.is_zero() {
            std::thread::sleep(if pacer.clock.paused {
                POLL
            } else {
                wait.min(POLL)
            });
            if pacer.clock.paused {
                let c = simulation.controller();
                viewer.update(c, c.world().state.q().as_slice(), simulation.last_tick())?;
            }
            continue;
        }
        if pacer.late(simulation.time()) > 0.1 {
            // More than 0.1 s behind: the machine is slower than the clock
            // asks; keep pace from here rather than rush to catch up.
            pacer.anchor(simulation.time());
        }
        simulation.step()?;
        let c = simulation.controller();
        viewer.update(c, c.world().state.q().as_slice(), simulation.last_tick())?;
    }
    Ok(crate::runner::conclude(simulation)?)
}
