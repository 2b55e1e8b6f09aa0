//! The figures every run gets: the tasks (values against desired values,
//! residuals, scores) and the joints (positions and velocities against their
//! limits), and the paper's figures where the spec has a grasp.

use super::*;

/// The figures of one run, into `dir`; returns the stems written. Every
/// run: `tasks` (each task's value against its desired value, its residual
/// and score) and `joints` (positions and velocities within their limits,
/// normalised to [-1, 1]). With a grasp, the paper's: `fig3_velocity_norms`
/// (`‖J_i q̇_i‖`), `fig4_manipulability` ((9) and (12)) and
/// `fig5_constraints` (velocities, scores, obstacle distance and heights,
/// with the obstacle's radius and the height limits).
///
/// `limits` are the robot's joints, `(name, soft lower, soft upper,
/// velocity limit)`, a limit a joint does not have infinite (a continuous
/// joint's velocity is drawn, its position not); `grasp` says whether the
/// spec has one. A run whose
/// ticks all failed gets a `tasks` figure that says so and no other; one
/// where some failed says how many under each title.
pub fn plot_run(
    dir: &Path,
    name: &str,
    s: &Timeseries,
    tasks: &[RecordedTask],
    limits: &[(String, f64, f64, f64)],
    grasp: bool,
    marks: &[(f64, String)],
) -> Result<Vec<&'static str>, String> {
    let t = s.column("t").unwrap_or_default();
    let failed = s
        .column("failed")
        .unwrap_or_default()
        .iter()
        .filter(|f| **f > 0.5)
        .count();
    if failed > 0 && failed == s.rows.len() {
        message_figure(
            &dir.join("tasks"),
            &format!("{name}: tasks"),
            &format!("all {failed} ticks failed: no data (summary.json's first_failure says why)"),
        )?;
        return Ok(vec!["tasks"]);
    }
    let note = (failed > 0).then(|| {
        format!(
            "{failed} of {} ticks failed (the robot was stopped; no task data then)",
            s.rows.len()
        )
    });
    let note = &Notes {
        note: note.as_deref(),
        marks,
    };
    let mut written = Vec::new();
    let mut keep = |stem: &'static str, wrote: bool| {
        if wrote {
            written.push(stem);
        }
    };
    keep("tasks", task_figure(dir, name, note, s, tasks, &t)?);
    keep("joints", joint_figure(dir, name, note, s, limits, &t)?);
    if !grasp {
        return Ok(written);
    }
    let c = |n: &str| s.column(n).unwrap_or_default();
    let series = |pairs: &[(&str, &str)]| {
        pairs
            .iter()
            .map(|(label, col)| (label.to_string(), c(col)))
            .collect()
    };
    let wrote = figure_noted(
        &dir.join("fig3_velocity_norms"),
        &format!("{name}: ‖J₁q̇₁‖ and ‖J₂q̇₂‖ (Fig. 3)"),
        note,
        &t,
        &[
            Panel::new(
                "spatial twists in the torso frame (rigid-body consistent)",
                "‖J q̇‖",
                series(&[
                    ("‖J₁q̇₁‖ (left)", "j1_qdot1_spatial"),
                    ("‖J₂q̇₂‖ (right)", "j2_qdot2_spatial"),
                ]),
            ),
            Panel::new(
                "each gripper origin's own velocity",
                "‖J q̇‖",
                series(&[
                    ("‖J₁q̇₁‖ (left)", "j1_qdot1_origin"),
                    ("‖J₂q̇₂‖ (right)", "j2_qdot2_origin"),
                ]),
            ),
        ],
    )?;
    keep("fig3_velocity_norms", wrote);
    let wrote = figure_noted(
        &dir.join("fig4_manipulability"),
        &format!("{name}: manipulability (Fig. 4)"),
        note,
        &t,
        &[
            Panel::new(
                "per arm, (9) in the torso frame",
                "γₘ",
                series(&[
                    ("left", "manipulability_left"),
                    ("right", "manipulability_right"),
                ]),
            ),
            Panel::new(
                "dual-arm (12), 6-D",
                "vol(E₁∩E₂)",
                series(&[("6-D", "dual_arm_manipulability")]),
            ),
            Panel::new(
                "dual-arm (12), translational",
                "vol(E₁∩E₂)",
                series(&[("3-D", "dual_arm_manipulability_translational")]),
            ),
        ],
    )?;
    keep("fig4_manipulability", wrote);
    let mut obstacles = Panel::new(
        "obstacle distance (world floor plane)",
        "m",
        s.ending_with("/distance"),
    );
    let mut heights = Panel::new(
        "gripper heights (world z)",
        "m",
        series(&[
            ("height left", "height_left"),
            ("height right", "height_right"),
        ]),
    );
    for task in tasks {
        if let Some(y) = task.limit {
            if task.obstacle {
                obstacles = obstacles.limit(&format!("{} radius", task.name), y);
            } else {
                heights = heights.limit(&format!("{} max", task.name), y);
            }
        }
    }
    let wrote = figure_noted(
        &dir.join("fig5_constraints"),
        &format!("{name}: constraints (Fig. 5)"),
        note,
        &t,
        &[
            Panel::new(
                "virtual joint and base velocities",
                "norm",
                series(&[("‖χ̇‖", "chi_dot_norm"), ("base speed", "base_speed")]),
            ),
            Panel::new("constraint scores ‖w ν‖", "score", s.ending_with("/score")),
            obstacles,
            heights,
        ],
    )?;
    keep("fig5_constraints", wrote);
    Ok(written)
}

/// Each task's value (a scalar, else the norm) against its desired value,
/// its residual, and the soft tasks' scores.
fn task_figure(
    dir: &Path,
    name: &str,
    note: &Notes,
    s: &Timeseries,
    tasks: &[RecordedTask],
    t: &[f64],
) -> Result<bool, String> {
    let c = |n: &str| s.column(n).unwrap_or_default();
    let mut panels: Vec<Panel> = tasks
        .iter()
        .filter(|task| task.comparable)
        .map(|task| {
            Panel::new(
                &format!("{}: value γ and desired value γ_d", task.column),
                "γ (a norm for several rows)",
                vec![
                    ("γ".into(), c(&format!("{}/value", task.column))),
                    ("γ_d".into(), c(&format!("{}/desired", task.column))),
                ],
            )
        })
        .collect();
    panels.push(Panel::new(
        "residuals: how far each task is from holding γ ⋈ γ_d",
        "residual",
        s.ending_with("/residual"),
    ));
    let scores = s
        .ending_with("/score")
        .into_iter()
        .filter(|(_, v)| v.iter().any(|x| x.abs() > 1e-9))
        .collect();
    panels.push(Panel::new(
        "scores ‖w ν‖ of the soft tasks",
        "score",
        scores,
    ));
    let title = format!("{name}: tasks");
    figure_noted(&dir.join("tasks"), &title, note, t, &panels)
}

/// Joint positions within their soft limits (the joints with both finite)
/// and velocities within their limits (every joint with a finite one,
/// continuous joints included), both normalised to [-1, 1], with the
/// limits drawn.
pub(super) fn joint_figure(
    dir: &Path,
    name: &str,
    note: &Notes,
    s: &Timeseries,
    limits: &[(String, f64, f64, f64)],
    t: &[f64],
) -> Result<bool, String> {
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    for (joint, lo, hi, vmax) in limits {
        let bounded = lo.is_finite() && hi.is_finite() && hi > lo;
        if let Some(q) = bounded.then(|| s.column(&format!("q/{joint}"))).flatten() {
            let mid = 0.5 * (lo + hi);
            let half = 0.5 * (hi - lo);
            positions.push((joint.clone(), q.iter().map(|x| (x - mid) / half).collect()));
        }
        let limited = vmax.is_finite() && *vmax > 0.0;
        if let Some(v) = limited.then(|| s.column(&format!("qd/{joint}"))).flatten() {
            velocities.push((joint.clone(), v.iter().map(|x| x / vmax).collect()));
        }
    }
    let title = format!("{name}: joints");
    figure_noted(
        &dir.join("joints"),
        &title,
        note,
        t,
        &[
            Panel::new(
                "positions in their soft limits (−1 lower, 1 upper)",
                "normalised q",
                positions,
            )
            .limit("soft limit", 1.0)
            .limit("soft limit", -1.0),
            Panel::new(
                "velocities in their limits (±1 at the limit)",
                "q̇ / q̇_max",
                velocities,
            )
            .limit("velocity limit", 1.0)
            .limit("velocity limit", -1.0),
        ],
    )
}
