//! `replay.html`: one self-contained page that replays a run in 3-D. The
//! robot is drawn from its link frames, computed every shown tick from the
//! recorded `q/<joint>` columns with the robot's tree; with it the grasped
//! table between the grippers, the tool frames' paths, obstacles (the
//! `Obstacle` tasks' position and radius) and height limits (`Height`
//! tasks). Under the scene a small plot of a chosen series (residuals,
//! scores, manipulability, …) has a cursor at the current time.
//!
//! The page's code is the project's own (`specs/replay/replay.js`, a small
//! canvas renderer: perspective projection, depth-sorted segments, points
//! and polygons, orbit, pan and zoom with the mouse), embedded by the
//! binary with the page template and the data as JSON: no network request,
//! no external script. At most [`MAX_FRAMES`] ticks are shown (every k-th
//! tick and the last; the page says so when it decimates); positions are
//! kept to 0.1 mm.

use crate::output::{write_atomically, RunError};
pub use crate::scene::Scene;
use crate::scene::Solid;
use crate::scene::{html_escape, scaled, Skeleton};
use crate::simulation::RunOutput;
use qpstack_core::KinematicState;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The most frames a page holds: a 20 s run at 200 Hz is shown at 50 Hz.
pub const MAX_FRAMES: usize = 1000;

const TEMPLATE: &str = include_str!("../replay/replay.html");
const SCRIPT: &str = include_str!("../replay/replay.js");
const SCENE: &str = include_str!("../replay/scene.js");

pub use crate::scene::{HeightLimit, Obstacle, POSITION_SCALE};

/// The data a page embeds (`<script type="application/json" id="replay-data">`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayData {
    /// The spec's name.
    pub spec: String,
    /// Ticks in the run.
    pub ticks: usize,
    /// The run's tick period (s).
    pub dt: f64,
    /// Every `step`-th tick is shown (1: all).
    pub step: usize,
    /// The tick each frame shows.
    pub tick: Vec<usize>,
    /// Each frame's time (s).
    pub t: Vec<f64>,
    /// Link names, one per drawn frame.
    pub links: Vec<String>,
    /// Each drawn link's parent among `links` (`None` for the root).
    pub parents: Vec<Option<usize>>,
    /// Per frame, every drawn link's world position `[x, y, z, x, y, z, …]`
    /// in units of 1 / [`POSITION_SCALE`] m.
    pub positions: Vec<Vec<i64>>,
    /// The grasp's grippers, indices into `links`.
    pub grasp: Option<[usize; 2]>,
    /// Frames whose paths are drawn: `(label, index into links)`.
    pub tools: Vec<(String, usize)>,
    /// Obstacles (`frame` indexes `links`).
    pub obstacles: Vec<Obstacle>,
    /// Height limits (`frame` indexes `links`).
    pub heights: Vec<HeightLimit>,
    /// Series for the plot under the scene, one value per frame (`null`
    /// where not finite), with the name of the column.
    pub series: Vec<(String, Vec<Option<f64>>)>,
    /// Which ticks failed (the robot was stopped), one flag per frame.
    pub failed: Vec<bool>,
    /// Tracking tasks' targets: the task and, per frame, its target's world
    /// position in units of 1 / [`POSITION_SCALE`] m (`None` on a failed tick).
    pub targets: Vec<(String, Vec<Option<[i64; 3]>>)>,
    /// The robot and world as shaded solids (empty: a stick figure only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub solids: Vec<Solid>,
    /// The URDF's visuals left out of `solids`, and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_drawn: Vec<String>,
    /// Per frame, the world pose of every solid's carrier (7 integers each,
    /// see [`Solid::pose`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub poses: Vec<Vec<i64>>,
    /// A program's phases (empty without one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<String>,
    /// Per frame, the index into `phases` of the phase it ran in.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phase: Vec<usize>,
}

/// `x` to four significant digits (the plot needs no more).
fn round4(x: f64) -> Option<f64> {
    if !x.is_finite() {
        return None;
    }
    format!("{x:.3e}").parse().ok()
}

/// Why a replay could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The time series lacks a joint's column.
    #[error("the time series has no column `{0}`")]
    MissingColumn(String),
    /// The recorded positions are not a configuration of the tree.
    #[error("tick {tick}: {reason}")]
    Kinematics {
        /// The tick.
        tick: usize,
        /// Why.
        reason: String,
    },
}

/// The page's data for `output` (which holds the run's [`Scene`]).
pub fn data(output: &RunOutput) -> Result<ReplayData, ReplayError> {
    let scene = &output.scene;
    let s = &output.series;
    let tree = &scene.tree;
    let ticks = s.rows.len();
    let step = ticks.div_ceil(MAX_FRAMES).max(1);
    let mut shown: Vec<usize> = (0..ticks).step_by(step).collect();
    if ticks > 0 && shown.last() != Some(&(ticks - 1)) {
        shown.push(ticks - 1);
    }
    let column = |name: &str| {
        s.columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| ReplayError::MissingColumn(name.to_string()))
    };
    let q_index: Vec<usize> = scene
        .q_columns
        .iter()
        .map(|c| column(c))
        .collect::<Result<_, _>>()?;
    let t_index = column("t")?;
    let q_at = |k: usize| -> Vec<f64> { q_index.iter().map(|&i| s.rows[k][i]).collect() };
    let kinematics = |tick: usize, e: qpstack_core::KinematicsError| ReplayError::Kinematics {
        tick,
        reason: e.to_string(),
    };
    // The skeleton as the first shown tick has it.
    let first = shown.first().copied().unwrap_or(0);
    let q0 = if ticks > 0 {
        q_at(first)
    } else {
        vec![0.0; tree.dof()]
    };
    let mut state = KinematicState::new(tree.clone(), &q0).map_err(|e| kinematics(first, e))?;
    let geometry = scene.geometry();
    let skeleton = Skeleton::new(&state, &geometry.named());
    let drawn = geometry.on(&skeleton);
    let mut positions = Vec::with_capacity(shown.len());
    let mut poses = Vec::new();
    for &k in &shown {
        state.update(&q_at(k)).map_err(|e| kinematics(k, e))?;
        let mut frame = Vec::with_capacity(3 * skeleton.names().len());
        skeleton.positions_into(&state, &mut frame);
        positions.push(frame);
        if !scene.solids.solids().is_empty() {
            let mut carried = Vec::new();
            scene.solids.poses_into(&state, &mut carried);
            poses.push(carried);
        }
    }
    let wanted = |c: &str| {
        c.ends_with("/residual")
            || c.ends_with("/score")
            || c.ends_with("/distance")
            || c.starts_with("manipulability")
            || c.starts_with("dual_arm")
            || c.starts_with("height_")
            || c.starts_with("closed_loop")
            || matches!(
                c,
                "joint_limit_margin" | "chi_dot_norm" | "base_speed" | "base_disagreement"
            )
    };
    let series = s
        .columns
        .iter()
        .enumerate()
        .filter(|(_, c)| wanted(c))
        .map(|(i, c)| {
            (
                c.clone(),
                shown.iter().map(|&k| round4(s.rows[k][i])).collect(),
            )
        })
        .collect();
    let targets = s
        .columns
        .iter()
        .enumerate()
        .filter_map(|(i, c)| Some((c.strip_suffix("/target_x")?, i)))
        .map(|(task, i)| {
            let at = |k: usize| -> Option<[i64; 3]> {
                let p = [s.rows[k][i], s.rows[k][i + 1], s.rows[k][i + 2]];
                // Positions of a few metres: the scaled value fits an i64.
                p.iter().all(|x| x.is_finite()).then(|| p.map(scaled))
            };
            (task.to_string(), shown.iter().map(|&k| at(k)).collect())
        })
        .collect();
    let failed = match column("failed") {
        Ok(i) => shown.iter().map(|&k| s.rows[k][i] > 0.5).collect(),
        Err(_) => vec![false; shown.len()],
    };
    let phase = match column("phase") {
        // The column holds phase indices, small whole numbers.
        Ok(i) => shown.iter().map(|&k| s.rows[k][i] as usize).collect(),
        Err(_) => Vec::new(),
    };
    let phases = output
        .summary
        .program
        .as_ref()
        .map_or_else(Vec::new, |p| p.phases.clone());
    Ok(ReplayData {
        solids: scene.solids.solids().to_vec(),
        not_drawn: scene.not_drawn.clone(),
        poses,
        phases,
        phase,
        spec: output.summary.spec.clone(),
        ticks,
        dt: output.summary.dt,
        step,
        t: shown.iter().map(|&k| s.rows[k][t_index]).collect(),
        tick: shown,
        links: skeleton.names().to_vec(),
        parents: skeleton.parents().to_vec(),
        positions,
        grasp: drawn.grasp,
        tools: drawn.tools,
        obstacles: drawn.obstacles,
        heights: drawn.heights,
        series,
        failed,
        targets,
    })
}

/// The page for `data`: the template with the script and the data inlined.
pub fn page(data: &ReplayData) -> Result<String, serde_json::Error> {
    // `</` inside a script element would end it: JSON allows `<\/`.
    let json = serde_json::to_string(data)?.replace("</", "<\\/");
    Ok(TEMPLATE
        .replace("{{title}}", &html_escape(&data.spec))
        .replace("/*{{scene}}*/", SCENE)
        .replace("/*{{script}}*/", SCRIPT)
        .replace("{{data}}", &json))
}

/// The data embedded in a page written by [`page`] (for tests and tools).
pub fn parse_page(html: &str) -> Option<ReplayData> {
    let start = html.find("id=\"replay-data\">")? + "id=\"replay-data\">".len();
    let end = start + html[start..].find("</script>")?;
    serde_json::from_str(&html[start..end].replace("<\\/", "</")).ok()
}

/// Writes `dir/replay.html` for `output`; returns its path.
pub fn write(dir: &Path, output: &RunOutput) -> Result<PathBuf, RunError> {
    let path = dir.join("replay.html");
    let fail = |reason: String| RunError::Output {
        what: path.display().to_string(),
        reason,
    };
    let data = data(output).map_err(|e| fail(e.to_string()))?;
    let html = page(&data).map_err(|e| fail(e.to_string()))?;
    write_atomically(&path, &html)?;
    Ok(path)
}
