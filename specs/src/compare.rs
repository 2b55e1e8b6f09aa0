//! `qpstack compare`: several specs run on the first one's scenario, side
//! by side: `comparison.json`, `comparison.md` and overlay plots. Both
//! files set the specs' motion measures side by side (largest acceleration,
//! reversals, fraction of ticks at a velocity bound).

use crate::load::load_spec;
use crate::plots::{figure, Panel};
use crate::registry::Registry;
use crate::runner::{self, write_atomically, RunOptions, RunOutput, Summary};
use crate::scenario::Scenario;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Runs `specs` (each with the `--set` overrides, all with the first spec's
/// scenario), writes into `dir`, and returns the markdown table and the
/// summaries. Every spec is loaded and built before any runs, so a bad one
/// is reported before anything is written; `stop` ends the runs early.
pub fn compare(
    specs: &[PathBuf],
    set: &[String],
    registry: &Registry,
    dir: &Path,
    progress: bool,
    stop: &AtomicBool,
) -> Result<(String, Vec<Summary>), String> {
    let mut loaded = Vec::new();
    for path in specs {
        loaded.push(load_spec(path, set).map_err(|e| e.to_string())?);
    }
    let first = loaded.first().ok_or("compare needs at least one spec")?;
    let scenario = Some(
        Scenario::spec(first, "compare")
            .map_err(|e| e.to_string())?
            .clone(),
    );
    for (i, l) in loaded.iter().enumerate() {
        let name = &l.spec.name;
        if loaded[..i].iter().any(|o| o.spec.name == *name) {
            return Err(format!(
                "two specs are called `{name}`: give each its own name"
            ));
        }
    }
    for l in &mut loaded {
        l.spec.scenario = scenario.clone();
        crate::controller::Controller::from_spec(l, registry).map_err(|e| e.to_string())?;
        Scenario::new(l, "compare").map_err(|e| e.to_string())?;
    }
    crate::output::claim_folder(dir).map_err(|e| e.to_string())?;
    let mut runs: Vec<(String, RunOutput)> = Vec::new();
    for l in &loaded {
        let name = l.spec.name.clone();
        let out = dir.join(&name);
        let options = RunOptions {
            out: Some(&out),
            progress,
            stop: Some(stop),
            overrides: set.to_vec(),
            ..RunOptions::default()
        };
        let output = runner::run(l, registry, &options).map_err(|e| e.to_string())?;
        runs.push((name, output));
    }
    let summaries: BTreeMap<&str, &runner::Summary> =
        runs.iter().map(|(n, o)| (n.as_str(), &o.summary)).collect();
    let json = serde_json::json!({
        "scenario_from": specs[0].display().to_string(),
        "motion": motion_side_by_side(&runs)?,
        "specs": summaries,
    });
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    write_atomically(&dir.join("comparison.json"), &text).map_err(|e| e.to_string())?;
    let table = markdown(&runs);
    write_atomically(&dir.join("comparison.md"), &table).map_err(|e| e.to_string())?;
    let t = runs[0].1.series.column("t").unwrap_or_default();
    let per = |col: &str| -> Vec<(String, Vec<f64>)> {
        runs.iter()
            .map(|(n, o)| (n.clone(), o.series.column(col).unwrap_or_default()))
            .collect()
    };
    figure(
        &dir.join("comparison_dual_arm_manipulability"),
        "dual-arm manipulability (12)",
        &t,
        &[
            Panel::new("6-D", "vol(E₁∩E₂)", per("dual_arm_manipulability")),
            Panel::new(
                "translational",
                "vol(E₁∩E₂)",
                per("dual_arm_manipulability_translational"),
            ),
        ],
    )?;
    // For any specs: each task (by its name, whatever its stage) every run
    // has, its residual overlaid, and the tick time.
    let residual_of = |o: &RunOutput, task: &str| {
        o.series
            .columns
            .iter()
            .find(|c| {
                c.strip_suffix("/residual")
                    .and_then(|c| c.rsplit_once('/'))
                    .map(|(_, t)| t)
                    == Some(task)
            })
            .and_then(|c| o.series.column(c))
    };
    let mut panels: Vec<Panel> = runs[0]
        .1
        .tasks
        .iter()
        .filter(|task| {
            runs.iter()
                .all(|(_, o)| residual_of(o, &task.name).is_some())
        })
        .map(|task| {
            let series = runs
                .iter()
                .map(|(n, o)| (n.clone(), residual_of(o, &task.name).unwrap_or_default()))
                .collect();
            Panel::new(&format!("{}: residual", task.name), "residual", series)
        })
        .collect();
    panels.push(Panel::new("whole tick", "µs", per("tick_us")));
    figure(
        &dir.join("comparison_tasks"),
        "tasks and tick time",
        &t,
        &panels,
    )?;
    let summaries = runs.iter().map(|(_, o)| o.summary.clone()).collect();
    figure(
        &dir.join("comparison_manipulability"),
        "per-arm manipulability (9)",
        &t,
        &[
            Panel::new("left arm", "γₘ", per("manipulability_left")),
            Panel::new("right arm", "γₘ", per("manipulability_right")),
        ],
    )?;
    Ok((table, summaries))
}

/// Each spec's motion measures without the per-joint ones (those are in
/// its summary), by spec name.
fn motion_side_by_side(
    runs: &[(String, RunOutput)],
) -> Result<BTreeMap<&str, serde_json::Value>, String> {
    let mut side = BTreeMap::new();
    for (name, o) in runs {
        if let Some(m) = &o.summary.motion {
            let mut v = serde_json::to_value(m).map_err(|e| e.to_string())?;
            if let Some(fields) = v.as_object_mut() {
                fields.remove("joints");
            }
            side.insert(name.as_str(), v);
        }
    }
    Ok(side)
}

/// `v` formatted by `f`, or `—` where the measure does not apply.
fn or_dash<T>(v: Option<T>, f: impl Fn(T) -> String) -> String {
    v.map_or_else(|| "—".into(), f)
}

/// The comparison table (markdown); `—` where a measure does not apply.
pub fn markdown(runs: &[(String, RunOutput)]) -> String {
    let mut s = String::from(
        "| spec | (12) 6-D mean | (12) 6-D std | (12) 3-D mean | (12) 3-D std | (9) left mean | (9) right mean | closed loop max (m, rad) | base disagreement mean | largest acceleration (joint) | reversals | ticks at a velocity bound | soft-limit violations | failed ticks | tick p50 (µs) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (name, o) in runs {
        let m = &o.summary;
        let d6 = m.dual_arm_manipulability;
        let d3 = m.dual_arm_manipulability_translational;
        let arms = m.manipulability;
        let motion = m.motion.as_ref();
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            or_dash(d6, |x| format!("{:.4e}", x.mean)),
            or_dash(d6, |x| format!("{:.2e}", x.std)),
            or_dash(d3, |x| format!("{:.4e}", x.mean)),
            or_dash(d3, |x| format!("{:.2e}", x.std)),
            or_dash(arms, |x| format!("{:.4}", x.left.mean)),
            or_dash(arms, |x| format!("{:.4}", x.right.mean)),
            or_dash(m.closed_loop_error, |c| format!(
                "{:.1e}, {:.1e}",
                c.translation_max, c.rotation_max
            )),
            or_dash(m.base_command_disagreement, |d| format!("{:.2e}", d.mean)),
            or_dash(motion, |x| format!(
                "{:.3e} ({})",
                x.max_acceleration, x.max_acceleration_joint
            )),
            or_dash(motion, |x| x.reversals.to_string()),
            or_dash(motion.and_then(|x| x.at_velocity_bound), |f| format!(
                "{:.1} %",
                100.0 * f
            )),
            m.joint_limit_violations,
            m.failed_ticks,
            or_dash(m.tick_time_us, |p| format!("{:.0}", p.p50))
        );
    }
    s
}
