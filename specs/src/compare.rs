//! `qpstack compare`: several specs run on the first one's scenario, side
//! by side: `comparison.json`, `comparison.md` and overlay plots.

use crate::load::load_spec;
use crate::plots::{figure, Panel};
use crate::registry::Registry;
use crate::runner::{self, write_atomically, RunOutput};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Runs `specs` (each with the `--set` overrides, all with the first spec's
/// scenario), writes into `dir`, and returns the markdown table.
pub fn compare(
    specs: &[PathBuf],
    set: &[String],
    registry: &Registry,
    dir: &Path,
    progress: bool,
) -> Result<String, String> {
    let mut loaded = Vec::new();
    for path in specs {
        loaded.push(load_spec(path, set).map_err(|e| e.to_string())?);
    }
    let scenario = loaded[0].spec.scenario.clone();
    let mut runs: Vec<(String, RunOutput)> = Vec::new();
    for l in &mut loaded {
        l.spec.scenario = scenario.clone();
        let name = l.spec.name.clone();
        if runs.iter().any(|(n, _)| *n == name) {
            return Err(format!(
                "two specs are called `{name}`: give each its own name"
            ));
        }
        let output = runner::run(l, registry, Some(&dir.join(&name)), progress)
            .map_err(|e| e.to_string())?;
        runs.push((name, output));
    }
    let summaries: BTreeMap<&str, &runner::Summary> =
        runs.iter().map(|(n, o)| (n.as_str(), &o.summary)).collect();
    let json = serde_json::json!({
        "scenario_from": specs[0].display().to_string(),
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
            Panel {
                title: "6-D".into(),
                y_label: "vol(E₁∩E₂)".into(),
                series: per("dual_arm_manipulability"),
            },
            Panel {
                title: "translational".into(),
                y_label: "vol(E₁∩E₂)".into(),
                series: per("dual_arm_manipulability_translational"),
            },
        ],
    )?;
    figure(
        &dir.join("comparison_manipulability"),
        "per-arm manipulability (9)",
        &t,
        &[
            Panel {
                title: "left arm".into(),
                y_label: "γ_m".into(),
                series: per("manipulability_left"),
            },
            Panel {
                title: "right arm".into(),
                y_label: "γ_m".into(),
                series: per("manipulability_right"),
            },
        ],
    )?;
    Ok(table)
}

/// The comparison table (markdown).
pub fn markdown(runs: &[(String, RunOutput)]) -> String {
    let mut s = String::from(
        "| spec | (12) 6-D mean | (12) 6-D std | (12) 3-D mean | (12) 3-D std | (9) left mean | (9) right mean | closed loop max (m, rad) | base disagreement mean | soft-limit violations | failed ticks | tick p50 (µs) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (name, o) in runs {
        let m = &o.summary;
        let _ = writeln!(
            s,
            "| {name} | {:.4e} | {:.2e} | {:.4e} | {:.2e} | {:.4} | {:.4} | {:.1e}, {:.1e} | {:.2e} | {} | {} | {:.0} |",
            m.dual_arm_manipulability.mean,
            m.dual_arm_manipulability.std,
            m.dual_arm_manipulability_translational.mean,
            m.dual_arm_manipulability_translational.std,
            m.manipulability.left.mean,
            m.manipulability.right.mean,
            m.closed_loop_error.translation_max,
            m.closed_loop_error.rotation_max,
            m.base_command_disagreement.mean,
            m.joint_limit_violations,
            m.failed_ticks,
            m.tick_time_us.p50
        );
    }
    s
}
