//! The `qpstack kinematics` report: every movable joint, and per frame its
//! world pose and frame-origin, world-aligned Jacobian.

use qpstack_core::{JacobianKind, JointGroup, KinematicState, KinematicTree};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use thiserror::Error;

/// Why a kinematics report could not be made.
#[derive(Debug, Error)]
pub enum ReportError {
    /// The configuration names a joint the robot does not have as a variable.
    #[error("configuration: {0}")]
    Config(qpstack_core::KinematicsError),
    /// A frame that does not exist.
    #[error("--frames: {0}")]
    Frame(qpstack_core::KinematicsError),
}

/// One frame of the report.
#[derive(Debug, Serialize)]
pub struct FrameReport {
    /// Origin in the world frame (m).
    pub position: [f64; 3],
    /// Rows of `R_world_frame`.
    pub rotation: [[f64; 3]; 3],
    /// 6 rows `[v_x, v_y, v_z, ω_x, ω_y, ω_z]`, one column per joint.
    pub jacobian: Vec<Vec<f64>>,
}

/// The whole report, serialised as the command's JSON output.
#[derive(Debug, Serialize)]
pub struct KinematicsReport {
    /// Every movable joint, in Jacobian column order.
    pub joints: Vec<String>,
    /// Per frame name.
    pub frames: BTreeMap<String, FrameReport>,
}

/// Builds the report of `tree` at `config` (joints not named are 0) for
/// `frames` (every link when `None`).
pub fn report(
    tree: KinematicTree,
    config: &HashMap<String, f64>,
    frames: Option<&[String]>,
) -> Result<KinematicsReport, ReportError> {
    let mut q = vec![0.0; tree.dof()];
    for (name, value) in config {
        let i = tree.variable(name).map_err(ReportError::Config)?;
        q[i] = *value;
    }
    let tree = Arc::new(tree);
    let state = KinematicState::new(tree.clone(), &q).map_err(ReportError::Config)?;
    let all = JointGroup::all(&tree);
    let names: Vec<String> = match frames {
        Some(f) => f.to_vec(),
        None => tree.links().iter().map(|l| l.name.clone()).collect(),
    };
    let mut out = BTreeMap::new();
    for name in names {
        let id = tree.link(&name).map_err(ReportError::Frame)?;
        let pose = state.world_from(id);
        let j = state.jacobian(id, tree.root(), JacobianKind::OriginAligned, &all);
        let r = pose.rotation.matrix();
        out.insert(
            name,
            FrameReport {
                position: pose.translation.into(),
                rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
                jacobian: (0..6)
                    .map(|row| j.row(row).iter().copied().collect())
                    .collect(),
            },
        );
    }
    Ok(KinematicsReport {
        joints: tree
            .variable_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        frames: out,
    })
}
