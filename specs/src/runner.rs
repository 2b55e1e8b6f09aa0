//! A spec's scenario run to its end ([`run`], a [`Simulation`] stepped
//! tick by tick), what a run produced ([`RunOutput`]) and its outputs:
//! `timeseries.csv` (written as the run goes), `summary.json`, the figures
//! and `replay.html`. A stop request (Ctrl-C in the program) ends the run
//! at the end of a tick, and what was run is written, marked
//! `"complete": false`.

use crate::load::LoadedSpec;
use crate::output::output_error;
pub use crate::output::{write_atomically, RunError};
pub use crate::record::Timeseries;
use crate::registry::Registry;
pub use crate::scenario::States;
use crate::simulation::Simulation;
pub use crate::simulation::{RunOptions, RunOutput};
pub use crate::summary::*;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::sync::atomic::Ordering;

/// Runs `loaded`'s scenario as `options` say: a [`Simulation`] stepped to
/// its end, or until `options.stop` turns true.
pub fn run(
    loaded: &LoadedSpec,
    registry: &Registry,
    options: &RunOptions,
) -> Result<RunOutput, RunError> {
    let mut simulation = Simulation::new(loaded, registry, options)?;
    let bar = if options.progress {
        let b = ProgressBar::new(simulation.ticks().unwrap_or(0) as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks ({eta})")
        {
            b.set_style(style);
        }
        b.set_message(loaded.spec.name.clone());
        b
    } else {
        ProgressBar::hidden()
    };
    while !simulation.done() {
        if options.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        simulation.step()?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    conclude(simulation)
}

/// Ends `simulation` and writes its outputs where it was asked to.
pub fn conclude(simulation: Simulation) -> Result<RunOutput, RunError> {
    let replay = simulation.replay();
    let (mut output, folder) = simulation.finish()?;
    if let Some(f) = folder {
        output.figures = write_outputs(f.path(), &output, replay)?;
        output.folder = Some(f.commit()?);
    }
    Ok(output)
}

/// Writes `summary.json` (via a temporary file and a rename, so it is never
/// half-written), the figures and, if `replay`, `replay.html` into `dir`;
/// returns the figures' stems. `timeseries.csv` is already there, written
/// as the run went.
pub fn write_outputs(
    dir: &Path,
    output: &RunOutput,
    replay: bool,
) -> Result<Vec<&'static str>, RunError> {
    let figures = crate::plots::plot_run(
        dir,
        &output.summary.spec,
        &output.series,
        &output.tasks,
        &output.limits,
        output.grasp,
        &output
            .summary
            .program
            .iter()
            .flat_map(|p| &p.transitions)
            .map(|t| (t.time, t.to.clone()))
            .collect::<Vec<_>>(),
    )
    .map_err(|e| output_error(dir, e))?;
    if replay {
        crate::replay::write(dir, output)?;
    }
    let summary = dir.join("summary.json");
    write_atomically(
        &summary,
        &serde_json::to_string_pretty(&output.summary).map_err(|e| output_error(&summary, e))?,
    )?;
    Ok(figures)
}
