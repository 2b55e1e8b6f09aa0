//! What `qpstack run` prints when it is done.

use crate::runner::RunOutput;
use std::io::Write;

/// The run's summary in a few lines: the paper's measures only where they
/// apply; the motion measures, with a `warning:` line when the command
/// reverses.
pub(super) fn print_summary(
    out: &mut dyn Write,
    o: &RunOutput,
    dir: &std::path::Path,
) -> std::io::Result<()> {
    let s = &o.summary;
    writeln!(
        out,
        "{}: {} ticks at {} Hz with {}",
        s.spec,
        s.ticks,
        1.0 / s.dt,
        s.solver
    )?;
    if let (Some(d6), Some(d3)) = (
        &s.dual_arm_manipulability,
        &s.dual_arm_manipulability_translational,
    ) {
        writeln!(
            out,
            "  dual-arm manipulability (12): 6-D mean {:.4e} (std {:.2e}), 3-D mean {:.4e} (std {:.2e})",
            d6.mean, d6.std, d3.mean, d3.std
        )?;
    }
    if let Some(c) = &s.closed_loop_error {
        writeln!(
            out,
            "  closed-loop error: {:.2e} m, {:.2e} rad",
            c.translation_max, c.rotation_max
        )?;
    }
    if let Some(d) = &s.base_command_disagreement {
        writeln!(
            out,
            "  base disagreement: mean {:.2e}, max {:.2e}",
            d.mean, d.max
        )?;
    }
    for (name, c) in &s.constraints {
        writeln!(
            out,
            "  task {name}: final value {:.4e} (desired {:.4e}), residual {:.2e} (max {:.2e}){}",
            c.final_value,
            c.desired,
            c.final_residual,
            c.max_residual,
            c.final_score
                .map(|s| format!(", score {s:.2e}"))
                .unwrap_or_default()
        )?;
    }
    if let Some(c) = s.max_command_change {
        writeln!(
            out,
            "  largest command change between ticks: {c:.4e} (over Δt: {:.4e} rad/s²)",
            c / s.dt
        )?;
    }
    if let Some(m) = &s.motion {
        writeln!(out, "  {}", m.line())?;
        if let Some(w) = m.warning() {
            writeln!(out, "{w}")?;
        }
    }
    writeln!(
        out,
        "  soft-limit violations {}; failed ticks {} of {}; degraded ticks {}",
        s.joint_limit_violations, s.failed_ticks, s.ticks, s.degraded_ticks
    )?;
    if let Some(p) = &s.program {
        for t in &p.transitions {
            writeln!(
                out,
                "  t = {:.3} s: {} → {} ({})",
                t.time, t.from, t.to, t.why
            )?;
        }
        let end = match (&p.failure, p.finished) {
            (Some(f), _) => format!("failed: {f}"),
            (None, true) => "finished".to_string(),
            (None, false) => "did not reach a final phase".to_string(),
        };
        writeln!(out, "  program: ended in phase `{}`, {end}", p.final_phase)?;
    }
    if let Some(f) = &s.first_failure {
        writeln!(out, "  first failure at {f}")?;
    }
    if let Some(d) = &s.first_degradation {
        writeln!(out, "  first degraded tick at {d}")?;
    }
    match &s.tick_time_us {
        Some(p) => writeln!(out, "  tick time: p50 {:.0} µs, p99 {:.0} µs", p.p50, p.p99)?,
        None => writeln!(out, "  tick time: no tick solved")?,
    }
    if !s.complete {
        writeln!(
            out,
            "  stopped by Ctrl-C after {} ticks: the outputs hold what ran",
            s.ticks
        )?;
    }
    writeln!(
        out,
        "wrote {0}/timeseries.csv, {0}/summary.json and figures {1} (.png, .svg)",
        dir.display(),
        o.figures.join(", ")
    )
}
